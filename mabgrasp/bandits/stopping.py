"""Stopping rules, composable with ``|`` (stop when any rule fires).

* :class:`Budget`: the pull budget ``T_s``.
* :class:`IntervalWidth`: Laskey et al., Eq. 5: stop when the 95% credible
  interval of the current best arm, from Beta quantiles, is narrower than ε.
* :class:`Separation`: stop when the best arm's lower bound exceeds every other
  arm's upper bound minus ε, i.e. the best arm is ε-optimal with confidence set
  by the interval level (an (ε, δ) rule in the style of LUCB; Kalyanakrishnan
  et al., ICML 2012). The paper has no such rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mabgrasp.bandits._beta import upper_quantile
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.errors import ConfigError, check_int


def _check_width_and_level(epsilon: float, level: float) -> None:
    if not 0.0 < epsilon < 1.0:
        raise ConfigError(f"epsilon must be in (0, 1), got {epsilon!r}")
    if not 0.0 < level < 1.0:
        raise ConfigError(f"level must be in (0, 1), got {level!r}")


class StoppingRule:
    """``should_stop(posterior, best, pulls) -> bool``; combine with ``|``."""

    def should_stop(self, posterior: BetaPosterior, best: int, pulls: int) -> bool:
        raise NotImplementedError

    def __or__(self, other: StoppingRule) -> AnyOf:
        return AnyOf((self, other))

    def reason(self) -> str:
        return type(self).__name__

    def which(self, posterior: BetaPosterior, best: int, pulls: int) -> str | None:
        """The reason of the rule that fires now, or None."""
        return self.reason() if self.should_stop(posterior, best, pulls) else None


@dataclass(frozen=True)
class AnyOf(StoppingRule):
    """Stops when any of ``rules`` does; :attr:`fired` names the first that did."""

    rules: tuple

    def __or__(self, other):
        return AnyOf(self.rules + (other,))

    def should_stop(self, posterior, best, pulls):
        return any(r.should_stop(posterior, best, pulls) for r in self.rules)

    def which(self, posterior, best, pulls) -> str | None:
        for r in self.rules:
            if r.should_stop(posterior, best, pulls):
                return r.reason()
        return None


@dataclass(frozen=True)
class Budget(StoppingRule):
    """Stop after ``max_pulls`` pulls (the paper's ``T_s``)."""

    max_pulls: int

    def __post_init__(self):
        object.__setattr__(self, "max_pulls", check_int("max_pulls", self.max_pulls, 1))

    def should_stop(self, posterior, best, pulls):
        return pulls >= self.max_pulls

    def reason(self):
        return "budget"


@dataclass(frozen=True)
class IntervalWidth(StoppingRule):
    """Laskey et al., Eq. 5: the best arm's credible interval is narrower than ``epsilon``."""

    epsilon: float
    level: float = 0.95

    def __post_init__(self):
        _check_width_and_level(self.epsilon, self.level)

    def should_stop(self, posterior, best, pulls):
        lo, hi = posterior.interval(best, self.level)
        return float(hi - lo) < self.epsilon

    def reason(self):
        return "interval"


def _max_upper(alpha: np.ndarray, beta: np.ndarray, skip: int, tail: float) -> float:
    """Largest upper-``tail`` quantile over the arms other than ``skip``.

    Exact quantiles are computed only while they can matter: Cantelli's
    inequality bounds each by ``mean + sd * sqrt(1/tail - 1)``, and arms are
    visited in decreasing order of that bound until it falls below the running
    maximum.
    """
    n = alpha + beta
    mean = alpha / n
    sd = np.sqrt(alpha * beta / (n * n * (n + 1.0)))
    bound = mean + sd * np.sqrt(1.0 / tail - 1.0)
    bound[skip] = -np.inf
    best = -np.inf
    for k in np.argsort(-bound):
        if bound[k] <= best or not np.isfinite(bound[k]):
            break
        best = max(best, upper_quantile(alpha[k], beta[k], tail, 0.0, 1.0))
    return float(best)


@dataclass(frozen=True)
class Separation(StoppingRule):
    """The best arm's lower bound beats every other upper bound minus ``epsilon``."""

    epsilon: float
    level: float = 0.95

    def __post_init__(self):
        _check_width_and_level(self.epsilon, self.level)

    def should_stop(self, posterior, best, pulls):
        if posterior.n_arms == 1:
            return True
        lo, _ = posterior.interval(best, self.level)
        tail = 0.5 * (1.0 - self.level)
        return bool(lo > _max_upper(posterior.alpha, posterior.beta, best, tail) - self.epsilon)

    def reason(self):
        return "separation"
