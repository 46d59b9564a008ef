"""UCB on sample means, as the paper's MATLAB code wrote it (``ucb.m``).

The code (GitHub ``jeffmahler/GPIS``, ``matlab/bandit_sampling/ucb.m``) pulls the
arm maximising ``S_k / n_k + sqrt(1 / n_k) * sqrt(6 sigma^2 log t)`` with
``sigma = 1``: UCB1 (Auer, Cesa-Bianchi & Fischer 2002) with a wider bonus,
``c = 6 sigma^2`` instead of 2. (That code lags ``n_k`` by one pull in the bonus;
this class uses the current count.) The committed runs of 14-15 March 2015 have
the call commented out and store uniform allocation's result under "ucb"
(``grasp_transfer/compare_bandits.m``), so no figure of the paper shows it.
"""

#: numba cache salt: 3d3f3db2af964e95 (tools/numba_salt.py)
from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.bandits.policies import Policy, _check_k
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.errors import ConfigError


@numba.njit(cache=True)
def ucb_scores(alpha, beta, alpha0, beta0, c):
    """``mean_k + sqrt(c log t / n_k)`` from the Beta parameters, ``inf`` for
    arms never pulled; ``t`` is the pulls so far plus one. ``(K,) float64``."""
    k = alpha.shape[0]
    n = np.empty(k)
    total = 0.0
    for i in range(k):
        n[i] = alpha[i] + beta[i] - alpha0 - beta0
        total += n[i]
    width = c * math.log(total + 1.0)
    out = np.empty(k)
    for i in range(k):
        if n[i] > 0.5:
            out[i] = (alpha[i] - alpha0) / n[i] + math.sqrt(width / n[i])
        else:
            out[i] = np.inf
    return out


class UCB(Policy):
    """Upper confidence bound on the sample mean.

    Pull ``argmax_k  mean_k + sqrt(c log t / n_k)``, where ``t`` is the pulls so
    far plus one; arms never pulled come first (in random order).

    Parameters
    ----------
    c : float
        Width of the bonus, ``> 0``; 6 is the code's ``6 sigma^2`` with
        ``sigma = 1``, 2 is UCB1.
    """

    name = "ucb"

    def __init__(self, c: float = 6.0) -> None:
        if (
            isinstance(c, bool)
            or not isinstance(c, int | float)
            or not c > 0
            or not math.isfinite(c)
        ):
            raise ConfigError(f"c must be a finite number > 0, got {c!r}")
        self.c = float(c)

    def select(self, posterior: BetaPosterior, rng: np.random.Generator, k: int = 1):
        _check_k(k, posterior.n_arms)
        score = ucb_scores(
            posterior.alpha, posterior.beta, posterior.alpha0, posterior.beta0, self.c
        )
        return argmax_random_tie(score, rng, 1)

    def __repr__(self) -> str:
        return f"UCB(c={self.c})"
