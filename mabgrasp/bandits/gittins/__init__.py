r"""Gittins indices of Beta–Bernoulli arms, computed by mabgrasp itself.

An arm whose success probability has the posterior ``Beta(alpha, beta)`` and whose
rewards are discounted by ``gamma`` per pull has the Gittins index (Gittins 1979)

.. math::

    G(\alpha, \beta) = \sup_{\tau \ge 1}
        \frac{E[\sum_{t<\tau} \gamma^t r_t]}{E[\sum_{t<\tau} \gamma^t]},

the constant per-pull reward of a standard arm that makes one indifferent between
the two arms (calibration; Gittins, Glazebrook & Weber 2011; Chakravorty &
Mahajan 2014 survey how to compute it). Indices are on the reward scale, so
``G`` lies in ``[alpha / (alpha + beta), 1)``.

Algorithm (calibration over a grid of retirement rates)
--------------------------------------------------------
For a retirement rate ``lam`` and a lattice state ``x = (a, b)`` with
``p = a / (a + b)`` let

``D(x) = (p - lam) + gamma * (p * W(a+1, b) + (1 - p) * W(a, b+1))``, ``W = max(0, D)``

``T(x) = 1 + gamma * (p * T+(a+1, b) + (1 - p) * T+(a, b+1))``, ``T+ = T if D > 0 else 0``

by backward induction over the diagonals ``n = a + b``, from a truncation depth
at which learning is switched off (``D = (p - lam) / (1 - gamma)``,
``T = 1 / (1 - gamma)``: commit to the arm for ever or retire). ``D`` is the
advantage of pulling at least once over retiring; it is a maximum of functions
``R_pi - lam * T_pi`` over policies, hence convex and decreasing in ``lam`` with
slope ``-T``, and ``G(x)`` is its root. Two consequences:

* for every grid rate, ``lam + D / T`` is a certified **lower** bound on ``G``
  (the tangent of a convex function lies below it). It is exact when the optimal
  continuation policies at ``lam`` and at ``G`` coincide, and the best of them is
  attained at one of the two grid rates that bracket ``G``;
* the chord between those two rates gives a certified **upper** bound (on the
  index of the truncated problem).

One sweep over the lattice evaluates every state at once for one rate, so a
grid of ``n_lambda`` uniformly spaced rates costs ``n_lambda`` sweeps. States
whose children both retire are skipped (``D = p - lam`` there), which halves
the work on average. The sweeps run in parallel over rates (numba ``prange``).

Accuracy
--------
* The truncated problem only restricts the policies, so the tabulated index is
  also a lower bound on the exact index. The truncation depth is ``n + H`` for a
  state on diagonal ``n`` with ``gamma**H`` about ``2000 * tol``; doubling ``H``
  moves indices by less than ``1e-6`` for ``gamma <= 0.999`` (checked by the
  tests and ``experiments/bench_gittins.py``; :attr:`GittinsTable.error_estimate`
  includes this check at probe states).
* The tangent bound converges roughly like ``h**3`` in the grid spacing ``h``
  (measured: 8-10x smaller error per halving of ``h``); its error
  is estimated a posteriori by comparing with the half grid (every other rate).
  The chord bound is only first order in ``h`` because the indices of a state's
  descendants cluster just above its own (e.g. ``(a, 1)`` for large ``a``), so
  :attr:`GittinsTable.error_bound` is a rigorous but pessimistic figure.

Large discount factors
----------------------
The work grows like ``n_lambda * (max_n + H)**2`` with ``H ~ 1 / (1 - gamma)``.
For ``gamma <= 0.99`` the table covers ``alpha + beta <= 1000``. Above 0.99 the
exact region shrinks (:func:`default_max_n`: 300 at ``gamma = 0.999``) and
:meth:`GittinsTable.index` uses the Brezzi & Lai (2002) closed form beyond it;
the benchmark reports the deviation of that approximation at the boundary.
:func:`gittins_index` computes single states exactly for any ``gamma``, at a
cost of ``O(H**2)`` per state.

Modules
-------
``params``
    Parameter checks; the truncation depth, default table size, grid size and
    build time they imply.
``kernels``
    The numba kernels: lattice sweeps, Newton's method, the sweeps over rates.
``indices``
    Single states: exact indices (:func:`gittins_index`) and the Brezzi–Lai
    approximation (:func:`brezzi_lai_index`).
``table``
    :class:`GittinsTable` and its build (:func:`build_table`).
``cache``
    The disk cache (:func:`load_table`) and the notice before a slow build.

References
----------
J. C. Gittins (1979). Bandit processes and dynamic allocation indices. JRSS B 41.
J. C. Gittins, K. Glazebrook, R. Weber (2011). Multi-armed Bandit Allocation
Indices, 2nd ed., Wiley (calibration, ch. 8; Bernoulli/Beta tables).
M. Brezzi, T. L. Lai (2002). Optimal learning and experimentation in bandit
problems. J. Economic Dynamics & Control 27, 87-108.
J. Chakravorty, A. Mahajan (2014). Multi-armed bandits, Gittins index, and its
calculation. In Methods and Applications of Statistics in Clinical Trials,
vol. 2, Wiley (calibration / retirement-option formulation).
"""

from mabgrasp.bandits.gittins.cache import default_cache_dir, load_table
from mabgrasp.bandits.gittins.indices import brezzi_lai_index, gittins_index
from mabgrasp.bandits.gittins.params import default_max_n
from mabgrasp.bandits.gittins.table import ALGORITHM_VERSION, GittinsTable, build_table

__all__ = (
    "ALGORITHM_VERSION",
    "GittinsTable",
    "brezzi_lai_index",
    "build_table",
    "default_cache_dir",
    "default_max_n",
    "gittins_index",
    "load_table",
)
