"""A calibrated interval for the returned grasp: fresh verification pulls.

A plan picks the grasp whose posterior looks best, so the grasp's own-pull
interval inherits the winner's curse: among many grasps of similar P_F the one
that happened to draw lucky samples is picked, and its interval sits too high.
In ``experiments/correlated.py`` (200 runs under each protocol, K = 1000,
15,000 pulls) the own-pull 95% interval of the returned arm covered its P_F in
45-91% of runs depending on policy and protocol, this one (500 samples) in
93.5-97.5%. The fix here is the one a test engineer
would make: after the plan has chosen, pull the chosen grasp ``n`` more times
at pull indices no plan uses, and report the Clopper-Pearson interval of those
samples alone. Their outcomes are independent of the choice (the choice was
made before they were drawn, and samples are pure functions of (seed, arm,
pull)), so the interval's coverage is at least its level for whichever grasp
was chosen (Clopper and Pearson 1934; Brown, Cai and DasGupta 2001 on its
conservatism). They are not counted in the plan's pulls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mabgrasp.errors import ConfigError, check_int, check_real

__all__ = ["VERIFY_START", "Verification", "check_fresh", "clopper_pearson", "verify"]

#: First pull index of the verification block: far from a plan's own pulls
#: (0, 1, ...) and from the experiments' truth blocks (from 2**40), so no
#: verification sample is a sample a plan or a ground truth used.
VERIFY_START = 1 << 42


@dataclass(frozen=True)
class Verification:
    """Fresh samples of the returned grasp and their interval.

    Attributes
    ----------
    arm : int
        The grasp verified.
    pulls, successes : int
        Verification samples and how many were in force closure.
    p_f : float
        ``successes / pulls``.
    ci_low, ci_high : float
        Clopper-Pearson interval at ``level``.
    level : float
    start : int
        First pull index used (``start ... start + pulls - 1``).
    """

    arm: int
    pulls: int
    successes: int
    p_f: float
    ci_low: float
    ci_high: float
    level: float
    start: int


def clopper_pearson(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval (Clopper and Pearson 1934).

    Parameters
    ----------
    successes, n : int
        ``0 <= successes <= n``, ``n >= 1``.
    level : float
        Coverage level in (0, 1).

    Returns
    -------
    (low, high) : float
        ``low = B(a/2; s, n - s + 1)`` (0 when ``s = 0``), ``high = B(1 - a/2;
        s + 1, n - s)`` (1 when ``s = n``), ``B`` the Beta quantile, ``a = 1 -
        level``: the P_F values not rejected by either one-sided exact test.
    """
    from scipy import special

    n = check_int("n", n, 1)
    s = check_int("successes", successes, 0)
    if s > n:
        raise ConfigError(f"successes must be <= n = {n}, got {s}")
    level = check_real("level", level, 0.0, 1.0, low_open=True, high_open=True)
    a = 1.0 - level
    low = 0.0 if s == 0 else float(special.betaincinv(s, n - s + 1, a / 2))
    high = 1.0 if s == n else float(special.betaincinv(s + 1, n - s, 1 - a / 2))
    return low, high


def check_fresh(source) -> None:
    """Raise :class:`ConfigError` unless ``source`` can draw fresh samples
    (``fresh_pulls = True``), as :func:`verify` needs; a plan checks it before
    it starts, so a source that cannot be verified fails before any work."""
    if not getattr(source, "fresh_pulls", False):
        raise ConfigError(
            f"{type(source).__name__} cannot draw fresh samples (an outcome "
            "table replays its columns); verification needs the live sampler"
        )


def verify(
    source, arm: int, n: int, *, level: float = 0.95, start: int = VERIFY_START
) -> Verification:
    """Pull ``arm`` ``n`` times at fresh pull indices and return their interval.

    Parameters
    ----------
    source : reward source
        One whose rewards are a pure function of (arm, pull) over an unbounded
        range of pulls (``fresh_pulls = True``: the grasp sampler, synthetic
        arms). An outcome table replays its columns, so its "fresh" pulls
        would repeat samples the plan saw; it is refused.
    arm : int
    n : int
        Verification samples, ``>= 1``.
    level : float
        Interval level.
    start : int
        First pull index (default :data:`VERIFY_START`).

    Returns
    -------
    Verification

    Raises
    ------
    ConfigError
        The source cannot draw fresh samples, or a bad argument.
    """
    n = check_int("verify pulls", n, 1)
    check_fresh(source)
    arm = check_int("arm", arm, 0)
    if arm >= int(source.n_arms):
        raise ConfigError(f"arm must be < {int(source.n_arms)}, got {arm}")
    start = check_int("start", start, 0)
    rewards = source.pull(
        np.full(n, arm, dtype=np.int64), np.arange(start, start + n, dtype=np.int64)
    )
    s = int(np.count_nonzero(rewards))
    low, high = clopper_pearson(s, n, level)
    return Verification(
        arm=arm,
        pulls=n,
        successes=s,
        p_f=s / n,
        ci_low=low,
        ci_high=high,
        level=float(level),
        start=start,
    )
