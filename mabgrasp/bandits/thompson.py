"""Thompson sampling and top-two Thompson sampling on the grouped exact index
(:mod:`mabgrasp.bandits.thompson_index`), both fused policies
(:mod:`mabgrasp.bandits.fused_form`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mabgrasp.bandits.fused_form import FusedForm, FusedPolicy
from mabgrasp.bandits.policies import _check_k
from mabgrasp.bandits.thompson_index import (
    index_decide,
    index_start,
    index_update,
    ts_choose,
)
from mabgrasp.bandits.thompson_state import new_state
from mabgrasp.errors import ConfigError, check_int, check_real
from mabgrasp.rng import generator_key


class ThompsonIndex(NamedTuple):
    """The grouped index and its parameters, as one structure for numba loops.

    Attributes
    ----------
    fs, ist, gs, ladder : arrays
        As returned by :func:`~mabgrasp.bandits.thompson_state.new_state` (updated in place).
    delta : float
        Tail mass behind each single arm's bound.
    leader_prob : float
        1 for Thompson sampling; below 1, top-two Thompson's leader probability.
    max_tries : int
        Cap on re-draws for a top-two challenger.
    """

    fs: np.ndarray
    ist: np.ndarray
    gs: np.ndarray
    ladder: np.ndarray
    delta: float
    leader_prob: float
    max_tries: int


class _IndexedThompson(FusedPolicy):
    """Shared machinery: exact Thompson argmaxes from the grouped index of
    :mod:`mabgrasp.bandits.thompson_index` (no Beta draw per arm per decision).

    Fused: the state is the :class:`ThompsonIndex`; a pull's update re-files
    the pulled arm (the Python path's :meth:`select` re-files it by comparing
    the index with the posterior: the same index, arm for arm).
    """

    fused_form = FusedForm(ThompsonIndex, index_start, index_decide, index_update)

    #: Tail mass behind each single arm's skip bound (see the module).
    delta = 1e-3
    #: Leader probability; 1 is plain Thompson sampling.
    leader_prob = 1.0
    max_tries = 1

    # The index steers which draws are made, so a bit-identical resume needs it;
    # the ladder is a pure function of each state, filled lazily, and is left out.
    state_keys = ("_fs", "_ist", "_gs")
    #: The grouped index's counts; None until :meth:`prepare`.
    _fs: np.ndarray | None = None

    def prepare(self, context):
        super().prepare(context)
        self._fs, self._ist, self._gs, self._ladder = new_state(self.n_arms)

    def _state(self, posterior) -> ThompsonIndex:
        """The index of the prepared run; a clear error for an unprepared policy or
        a posterior of another size (never a silent fresh index)."""
        if self._fs is None:
            raise ConfigError(f"{self.name}: prepare() the policy before it decides")
        if self._fs.shape[1] != posterior.n_arms:
            raise ConfigError(
                f"{self.name}: prepared for {self._fs.shape[1]} arms, asked to decide on "
                f"a posterior of {posterior.n_arms}: prepare() it for this problem"
            )
        return ThompsonIndex(
            self._fs,
            self._ist,
            self._gs,
            self._ladder,
            float(self.delta),
            float(self.leader_prob),
            int(self.max_tries),
        )

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        ix = self._state(posterior)
        return ts_choose(
            generator_key(rng),
            posterior.alpha,
            posterior.beta,
            k,
            -1,
            ix.fs,
            ix.ist,
            ix.gs,
            ix.ladder,
            ix.delta,
            ix.leader_prob,
            ix.max_tries,
        )

    def fused_state(self, posterior) -> ThompsonIndex:
        """The index the fused planning loops decide with."""
        return self._state(posterior)


class ThompsonSampling(_IndexedThompson):
    """Thompson sampling (Thompson 1933; Laskey et al., Algorithm 1).

    Draw ``p_k ~ Beta(alpha_k, beta_k)`` for every arm and pull the argmax. With
    ``k > 1`` (batch Thompson), ``k`` independent draws give ``k`` arms. The
    argmax is found without drawing every arm, with exactly the same law (see
    :mod:`mabgrasp.bandits.thompson_index`).
    """

    name = "thompson"


class TopTwoThompson(_IndexedThompson):
    """Top-two Thompson sampling (Russo, "Simple Bayesian algorithms for best-arm
    identification", COLT 2016).

    With probability ``beta`` pull the Thompson leader; otherwise re-draw until
    a different arm leads and pull that challenger. After ``max_tries``
    re-draws the challenger is the argmax of one more draw over the other arms.

    Parameters
    ----------
    beta : float
        Leader probability in (0, 1); 1/2 by default (Russo's recommendation).
    max_tries : int
        Cap on re-draws for the challenger.
    """

    name = "ttts"

    def __init__(self, beta: float = 0.5, max_tries: int = 100) -> None:
        beta = check_real("beta", beta, 0.0, 1.0, low_open=True, high_open=True)
        max_tries = check_int("max_tries", max_tries, 1)
        self.beta = beta
        self.leader_prob = self.beta
        self.max_tries = max_tries
