"""Policies on a correlated Beta-Bernoulli model: rewards of nearby grasps inform
each other through a kernel (Mahler et al., "Dex-Net 1.0 ... a Multi-Armed
Bandit Model with Correlated Rewards", ICRA 2016).

* ``thompson-corr`` (:class:`CorrelatedThompson`): Thompson sampling on the
  smoothed posterior of :mod:`mabgrasp.bandits._correlated`, the angle periodic,
  the neighbours' evidence capped (``cap`` pseudo-counts, default 1000) so the
  arm's own pulls overrule it as they accumulate; recommendation by the smoothed posterior mean
  or by its lower bound (``recommend="mean"`` or ``"lcb"``).
* ``ttts-corr`` (:class:`CorrelatedTopTwo`): top-two Thompson (Russo 2016) on
  the same posterior, its challenger re-sampling capped at one re-draw.
* ``dexnet`` (:class:`DexNetCorrelated`): Dex-Net 1.0's rule as a baseline:
  its update uncapped, the angle a plain coordinate, tolerance 0.01, Thompson
  sampling, and its recommendation, the highest lower bound of its
  ``CorrelatedBetaBernoulliModel.lcb_prediction`` at its default ``p = 0.5``
  (the 25% quantile).

The planner's :class:`~mabgrasp.bandits.posterior.BetaPosterior` stays the
arms' own pulls; the stopping rules' intervals therefore come from the
recommended arm's own samples, not from the smoothed counts, which count
each sample up to ``1 + sum_j k(i, j)`` times (the coverage study is
``experiments/correlated.py``). The smoothed arrays are this policy's state.
"""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.bandits._correlated import (
    EA,
    EB,
    CorrelatedIndex,
    corr_decide,
    corr_fused_update,
    corr_rebuild,
    corr_start,
    corr_update,
    lower_bound_best,
)
from mabgrasp.bandits._correlated import new_state as new_corr_state
from mabgrasp.bandits.fused_form import FusedForm, FusedPolicy
from mabgrasp.bandits.policies import SplitsArms
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.similarity import GraspFeatures, KernelConfig, NeighbourLists, neighbour_lists
from mabgrasp.bandits.thompson import ThompsonIndex
from mabgrasp.bandits.thompson_index import ts_choose
from mabgrasp.bandits.thompson_state import new_state as new_index_state
from mabgrasp.errors import ConfigError, check_int
from mabgrasp.rng import generator_key

#: The default kernel of ``thompson-corr`` and ``ttts-corr``: lines (the axis
#: line's foot, ``KernelConfig.position = "line"``), ``l_c = 0.75`` cells,
#: ``l_psi = 0.15`` rad. How it was chosen, on held-out runs, is in the docs
#: (``docs/correlated.md``, "Why lines, at 0.75 cells and 0.15 rad").
DEFAULT_KERNEL = KernelConfig(center_scale=0.75, angle_scale=0.15, position="line")


def _identity_lists(n: int) -> NeighbourLists:
    return NeighbourLists(
        indptr=np.arange(n + 1, dtype=np.int64),
        indices=np.arange(n, dtype=np.int32),
        weights=np.ones(n, np.float32),
    )


class CorrelatedThompson(FusedPolicy, SplitsArms):
    """Thompson sampling on a kernel-smoothed Beta posterior.

    Parameters
    ----------
    kernel : KernelConfig, optional
        The grasp kernel (default :data:`DEFAULT_KERNEL`: axis lines, 0.75
        cells, 0.15 rad).
    cap : float or None
        Cap on the neighbours' evidence in pseudo-counts (``> 0``; default
        1000); None leaves it uncapped (Dex-Net's model). Under a Gaussian
        reading, neighbours whose mean is off the arm's by ``b`` are worth at
        most ``p (1 - p) / b**2`` pseudo-counts, so the cap is that bound:
        1000 is ``b`` ~ 0.0095 at ``p`` ~ 0.9. The study that chose it is in
        the docs (``docs/correlated.md``, "Why the cap is 1000").
    recommend : {"mean", "lcb"}
        Best arm by the smoothed posterior mean, or by its lower bound at
        ``level`` (equal-tailed).
    level : float
        Level of that lower bound, in (0, 1).
    delta : float
        Tail mass behind the Thompson index's skip bounds (the law does not
        depend on it, only the speed; :mod:`mabgrasp.bandits.thompson_index`).
    features : GraspFeatures, optional
        Grasp centres and angles; otherwise :meth:`prepare` supplies them.
    split : {"angle", "random"}
        How the split scheme divides the arms (:meth:`split_arms`): into arcs
        of the axis angle, so kernel neighbours mostly share a subset, or
        uniformly at random (cross-subset neighbours are then lost).
    """

    name = "thompson-corr"
    fused_form = FusedForm(CorrelatedIndex, corr_start, corr_decide, corr_fused_update)
    leader_prob = 1.0
    max_tries = 1

    def __init__(
        self,
        kernel: KernelConfig | None = None,
        cap: float | None = 1000.0,
        recommend: str = "mean",
        level: float = 0.95,
        delta: float = 1e-3,
        features: GraspFeatures | None = None,
        split: str = "angle",
    ) -> None:
        if split not in ("angle", "random"):
            raise ConfigError(f"split must be 'angle' or 'random', got {split!r}")
        self.split = split
        self.kernel = kernel if kernel is not None else DEFAULT_KERNEL
        if not isinstance(self.kernel, KernelConfig):
            raise ConfigError(f"kernel must be a KernelConfig, got {type(kernel).__name__}")
        if cap is not None and not (
            isinstance(cap, int | float) and cap > 0 and not math.isnan(cap)
        ):
            raise ConfigError(f"cap must be a positive number or None, got {cap!r}")
        if recommend not in ("mean", "lcb"):
            raise ConfigError(f"recommend must be 'mean' or 'lcb', got {recommend!r}")
        if not 0.0 < level < 1.0:
            raise ConfigError(f"level must be in (0, 1), got {level!r}")
        if not 0.0 < delta < 0.5:
            raise ConfigError(f"delta must be in (0, 0.5), got {delta!r}")
        self.cap = math.inf if cap is None else float(cap)
        self.rule = recommend
        self.level = float(level)
        self.delta = float(delta)
        self.lists: NeighbourLists | None = None
        self._features: GraspFeatures | None = None
        self._synced: BetaPosterior | None = None
        self._embedded = False
        if features is not None:
            self.set_features(features)

    #: The run state (:meth:`state_dict`): the packed counts and the Thompson
    #: index over the smoothed states (it steers which draws are made).
    state_keys = ("fs", "index_f", "index_i", "index_g")

    # -- problem data --------------------------------------------------------
    def set_features(self, features) -> None:
        """Build the neighbour lists of these grasps (once per problem)."""
        self._features = GraspFeatures.of(features)
        self._embedded = False
        self.lists = neighbour_lists(self.kernel, self._features)

    def split_arms(self, m: int, rng: np.random.Generator) -> list:
        """``m`` disjoint subsets of the arms for the split scheme.

        ``split="angle"``: sorted by doubled axis angle from a random origin on
        that circle, cut into ``m`` arcs of equal counts, so neighbours (within
        ``asin(l_psi * radius)`` in angle) share a subset except near the ``m``
        cuts; ``"random"`` (or no features): a random permutation cut in ``m``.
        """
        n = self.n_arms
        if self._features is None or self.split == "random":
            return np.array_split(rng.permutation(n), m)
        phase = np.mod(2.0 * self._features.angles + rng.uniform(0.0, 2.0 * math.pi), 2.0 * math.pi)
        return np.array_split(np.argsort(phase, kind="stable"), m)

    def prepare(self, context) -> None:
        """Start a run: the grasp centres and angles come from ``context`` when it
        has them (the lists are rebuilt only for new features), else from the
        features already set for the same number of arms. Without any, every
        arm is its own only neighbour: plain Thompson sampling on its own pulls.
        """
        super().prepare(context)
        n = self.n_arms
        embedding = getattr(context, "embedding", None)
        if embedding is not None:
            # 3D grasps: the kernel of the context's embedding (its length
            # scales are the embedding's, not this policy's planar kernel's).
            from mabgrasp.bandits.embedding import embedding_lists

            self._features = None
            self.lists = embedding_lists(embedding, self.kernel.tol)
            self._embedded = True
        elif getattr(context, "centers", None) is not None:
            new, f = GraspFeatures.of(context), self._features
            same = (
                f is not None
                and f.n_arms == n
                and all(
                    np.array_equal(getattr(f, a), getattr(new, a))
                    for a in ("centers", "angles", "origin")
                )
            )
            if not same:
                self.set_features(new)
        if self.lists is None or self.lists.n_arms != n:
            self._features = None
            self._embedded = False
            self.lists = _identity_lists(n)
        self.fs = new_corr_state(n)
        self.index_f, self.index_i, self.index_g, self._ladder = new_index_state(n)
        self._synced = None

    @property
    def correlated(self) -> bool:
        """True when grasp features link the arms (False: plain Thompson)."""
        return self._features is not None or self._embedded

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        # The ladder is a pure function of each state: rebuilt on demand.
        self._ladder = new_index_state(1)[3]
        self._synced = None

    def bind(self, posterior: BetaPosterior) -> None:
        """Make ``posterior`` the one this run decides on and updates: the smoothed
        arrays are rebuilt from its own counts.

        :meth:`prepare` and :meth:`load_state_dict` leave the policy unbound, and
        its first call with a posterior binds that one. Deciding on another
        posterior object later is an error, not a silent rebuild: call
        ``bind`` to move the run to it (a posterior restored elsewhere).
        """
        corr_rebuild(posterior.alpha, posterior.beta, self.fs, self.cap)
        self._synced = posterior

    def _sync(self, posterior: BetaPosterior) -> None:
        """The bound posterior (binding the first one of a run, see :meth:`bind`)."""
        if self._synced is posterior:
            return
        if self._synced is None:
            self.bind(posterior)
            return
        raise ConfigError(
            f"{self.name}: the run is bound to another posterior; call bind(posterior) "
            "to move it to this one"
        )

    # -- the protocol --------------------------------------------------------
    def select(self, posterior, rng, k=1):
        k = check_int("k", k, 1)
        self._sync(posterior)
        return ts_choose(
            generator_key(rng),
            self.fs[EA],
            self.fs[EB],
            k,
            -1,
            self.index_f,
            self.index_i,
            self.index_g,
            self._ladder,
            self.delta,
            self.leader_prob,
            self.max_tries,
        )

    def observe(self, arms, rewards, posterior):
        self._sync(posterior)
        lists = self._lists()
        corr_update(
            lists.indptr,
            lists.indices,
            lists.weights,
            posterior.alpha,
            posterior.beta,
            self.fs,
            np.ascontiguousarray(arms, dtype=np.int64),
            np.ascontiguousarray(rewards),
            self.cap,
        )

    def _lists(self) -> NeighbourLists:
        """The neighbour lists of this run (:meth:`prepare` makes them)."""
        if self.lists is None:
            raise ConfigError(f"{self.name}: prepare() the policy before it decides")
        return self.lists

    def fused_state(self, posterior) -> CorrelatedIndex:
        """The state the fused planning loops decide with and update."""
        self._sync(posterior)
        lists = self._lists()
        index = ThompsonIndex(
            self.index_f,
            self.index_i,
            self.index_g,
            self._ladder,
            float(self.delta),
            float(self.leader_prob),
            int(self.max_tries),
        )
        return CorrelatedIndex(
            index,
            lists.indptr,
            lists.indices,
            lists.weights,
            self.fs,
            float(self.cap),
            self.fs[EA],
            self.fs[EB],
        )

    def smoothed(self, posterior: BetaPosterior, capped: bool = True):
        """The smoothed ``(alpha, beta)``: this policy's (``capped``) or Dex-Net's
        plain sums (own pulls plus all the neighbours' evidence)."""
        self._sync(posterior)
        if capped:
            return self.fs[EA].copy(), self.fs[EB].copy()
        return posterior.alpha + self.fs[0], posterior.beta + self.fs[1]

    def recommend(self, posterior, rng):
        self._sync(posterior)
        ea, eb = self.fs[EA], self.fs[EB]
        mean = ea / (ea + eb)
        if self.rule == "mean":
            return int(argmax_random_tie(mean, rng)[0])
        perm = rng.permutation(mean.shape[0])
        order = perm[np.argsort(-mean[perm], kind="stable")]
        arm, _ = lower_bound_best(ea, eb, 0.5 * (1.0 - self.level), order)
        return int(arm)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(kernel={self.kernel!r}, cap={self.cap}, "
            f"recommend={self.rule!r})"
        )


class CorrelatedTopTwo(CorrelatedThompson):
    """Top-two Thompson sampling (Russo, "Simple Bayesian algorithms for
    best-arm identification", COLT 2016) on the smoothed posterior, its
    re-sampling capped.

    Each decision draws the Thompson leader ``I`` (the argmax of one draw of
    the smoothed posterior) and pulls it with probability ``beta``. Otherwise
    it re-draws up to ``max_tries`` times and pulls the first argmax other than
    ``I``: Russo's challenger, ``P(J = j) = a_j / (1 - a_I)`` with ``a_j`` the
    posterior probability that arm ``j`` is best. When every re-draw returns
    ``I`` again (probability ``a_I ** max_tries``) it pulls the argmax over
    the arms other than ``I`` of one fresh draw. That law, ``P(argmax_{k != I}
    p_k = j)``, ignores how likely ``j`` is to beat ``I``; Russo's is it with
    each draw weighted by ``P(p_I < max_{k != I} p_k)``, which favours a far
    but uncertain arm over a close but concentrated one (tested). The
    challenger's law is therefore Russo's within total variation ``a_I **
    max_tries``; ``max_tries = 0`` always takes the fallback. All draws come
    from the decision's counter stream.

    Re-sampling needs ``1 / (1 - a_I)`` draws on average, and ``a_I`` nears 1
    as the posterior concentrates, which is why Shang et al. ("Fixed-confidence
    guarantees for Bayesian best-arm identification", AISTATS 2020) propose
    T3C, a challenger minimising a transportation cost to ``I``; this is not
    T3C. Each re-draw is a whole argmax whose leader's neighbours, changed at
    every pull, are drawn in full, so re-draws are what this policy's
    decisions cost; how often the fallback serves and what each re-draw costs
    is in the docs (``docs/correlated.md``, "Top-two Thompson's challenger").

    Parameters
    ----------
    beta : float
        Leader probability in (0, 1).
    max_tries : int
        Re-draws for the challenger before the fallback, ``>= 0`` (default 1;
        top-two Thompson's ``ttts`` uses 100). 0 always takes the fallback.
    **kwargs
        As :class:`CorrelatedThompson`.
    """

    name = "ttts-corr"

    def __init__(self, beta: float = 0.5, max_tries: int = 1, **kwargs) -> None:
        if not 0.0 < beta < 1.0:
            raise ConfigError(f"beta must be in (0, 1), got {beta!r}")
        super().__init__(**kwargs)
        self.leader_prob = float(beta)
        self.max_tries = check_int("max_tries", max_tries, 0)


class DexNetCorrelated(CorrelatedThompson):
    """Dex-Net 1.0's correlated rule (baseline): the plain smoothed update, the
    angle not periodic, tolerance 0.01, Thompson sampling, and the highest
    lower bound at level ``p = 0.5`` as the recommendation.

    Parameters
    ----------
    center_scale, angle_scale : float
        Kernel length scales over the axis centre (its features, as Dex-Net
        1.0's, know nothing of lines): default :class:`KernelConfig`'s 1.5
        cells and 0.15 rad, among the best centre settings under ``original``
        on the held-out runs that chose :data:`DEFAULT_KERNEL`.
    level : float
        Level of the recommendation's interval (Dex-Net: 0.5).
    """

    name = "dexnet"

    def __init__(
        self,
        center_scale: float | None = None,
        angle_scale: float | None = None,
        level: float = 0.5,
        features: GraspFeatures | None = None,
        kernel: KernelConfig | None = None,
        split: str = "angle",
    ) -> None:
        base = KernelConfig()
        if kernel is None:
            kernel = KernelConfig(
                center_scale=base.center_scale if center_scale is None else center_scale,
                angle_scale=base.angle_scale if angle_scale is None else angle_scale,
                tol=0.01,
                periodic=False,
            )
        super().__init__(
            kernel=kernel, cap=None, recommend="lcb", level=level, features=features, split=split
        )
