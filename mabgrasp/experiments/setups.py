"""What each protocol means for the experiments: problems, samples, truth, sweeps.

Two protocols (``../shared/paper-protocol.md``):

* ``original``: what the paper's MATLAB code did (GitHub ``jeffmahler/GPIS``,
  commits ``3d25aa9``, ``fcc3984``, ``38a95ae``): a shared 1000-sample outcome
  table replayed in order and judged by ``(S + 1) / (N + 2)`` on that table,
  every arm pulled once first (counted), pruning every 1,500 pulls, a
  40,000-pull horizon for every policy, and its Table I sweeps;
* ``stated``: the paper's text taken literally, sampled live with fresh
  ground truth.

The observation, GPIS, candidate and uncertainty settings of a protocol belong
to the library (:mod:`mabgrasp.config.presets`); this module only builds a run's
problem from them and adds what belongs to the experiments.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

PROTOCOLS = ("original", "stated")

#: The code's baseline pose covariance diag(tx, ty, phi) (``run_grasp_bandit_experiment.m``).
ORIGINAL_POSE_VAR = (1.0, 1.0, 0.03)
#: The code's friction: mu = 0.5 + width * U(0, 1) (``collect_samples.m``).
ORIGINAL_MU_LOW = 0.5
ORIGINAL_MU_WIDTH = 0.4


@dataclass(frozen=True)
class Table1Cell:
    """One cell of Table I: a parameter at one level, as uncertainty overrides.

    Attributes
    ----------
    param : str
        ``rotation``, ``translation``, ``translation (text)`` or ``friction``.
    level : str
        ``low``, ``medium`` or ``high``.
    value : float
        The swept number (a variance for rotation/translation under
        ``original``, a width for friction; a standard deviation under ``stated``).
    overrides : tuple of (field, value)
        Fields of :class:`~mabgrasp.planar.uncertainty.Uncertainty` to set.
    paper : int or None
        The paper's pulls for this cell (Table I), where the value is the paper's.
    """

    param: str
    level: str
    value: float
    overrides: tuple
    paper: int | None = None


#: The paper's Table I (pulls to within 3%, Thompson sampling).
PAPER_TABLE1 = {"rotation": (4230, 5431, 6432), "translation": (4210, 5207, 8763),
                "friction": (4985, 4456, 4876)}
_LEVELS = ("low", "medium", "high")


def check_protocol(name: str) -> str:
    """``name`` if it is a protocol (:func:`mabgrasp.config.presets.get_protocol`), else
    :class:`ConfigError`."""
    from mabgrasp.config.presets import get_protocol

    return get_protocol(name).name


def original_uncertainty(pose_var=ORIGINAL_POSE_VAR, mu_low: float = ORIGINAL_MU_LOW,
                         mu_width: float = ORIGINAL_MU_WIDTH) -> tuple:
    """Uncertainty fields of the code's noise: no approach noise, pose covariance
    ``diag(pose_var)`` (tx, ty in cells², φ in rad²), friction uniform on
    ``[mu_low, mu_low + mu_width]``.

    Returns
    -------
    tuple of (field, value)
    """
    tx, ty, phi = (float(v) for v in pose_var)
    return (("sigma_psi", 0.0), ("sigma_y", 0.0),
            ("pose_cov", ((tx, 0.0, 0.0), (0.0, ty, 0.0), (0.0, 0.0, phi))),
            ("friction", "uniform"), ("mu_low", float(mu_low)),
            ("mu_high", float(mu_low + mu_width)))


def table1_cells(protocol: str) -> tuple:
    """The Table I sweeps of ``protocol``.

    ``original`` sweeps as the code did (``run_grasp_bandit_{rot,trans,fc}_var_
    experiment.m``): rotation variance {0.03, 0.12, 0.24} with translation I and
    friction width 0.05; translation variance i*I for i in {1, 4, 8} (the
    low/medium/high of the code's 1..8) with rotation variance 0.01 and
    friction width 0.05; friction widths 0.05*i for i in {1, 4, 8} = {0.05, 0.2,
    0.4} with the baseline pose diag(1, 1, 0.03). The text's translation values
    {3, 12, 24} are not in the code; they are run too, read as variances.
    ``stated`` reads the text's numbers as standard deviations around the
    stated defaults.
    """
    check_protocol(protocol)
    cells = []
    if protocol == "original":
        for i, r in enumerate((0.03, 0.12, 0.24)):
            cells.append(Table1Cell("rotation", _LEVELS[i], r, original_uncertainty(
                (1.0, 1.0, r), mu_width=0.05), PAPER_TABLE1["rotation"][i]))
        for i, v in enumerate((1.0, 4.0, 8.0)):
            cells.append(Table1Cell("translation", _LEVELS[i], v, original_uncertainty(
                (v, v, 0.01), mu_width=0.05), None))
        for i, v in enumerate((3.0, 12.0, 24.0)):
            cells.append(Table1Cell("translation (text)", _LEVELS[i], v, original_uncertainty(
                (v, v, 0.01), mu_width=0.05), PAPER_TABLE1["translation"][i]))
        for i, w in enumerate((0.05, 0.2, 0.4)):
            cells.append(Table1Cell("friction", _LEVELS[i], w, original_uncertainty(
                mu_width=w), PAPER_TABLE1["friction"][i]))
        return tuple(cells)
    for param, field, values in (("rotation", "sigma_phi", (0.03, 0.12, 0.24)),
                                 ("translation", "sigma_t", (3.0, 12.0, 24.0)),
                                 ("friction", "sigma_mu", (0.05, 0.2, 0.4))):
        for i, v in enumerate(values):
            cells.append(Table1Cell(param, _LEVELS[i], v, ((field, v),),
                                    PAPER_TABLE1[param][i]))
    return tuple(cells)


def protocol_uncertainty(protocol: str, overrides: tuple = ()):
    """The protocol's :class:`~mabgrasp.planar.uncertainty.Uncertainty` with ``overrides``."""
    from mabgrasp.config.presets import get_protocol

    return replace(get_protocol(protocol).uncertainty, **dict(overrides))


def build_run_problem(protocol: str, spec: str, *, n_grasps: int, seed: int,
                      overrides: tuple = ()):
    """The grasp problem of one run under ``protocol``
    (:meth:`mabgrasp.config.presets.Protocol.build_problem`).

    Parameters
    ----------
    protocol : {"original", "stated"}
    spec : str
        Image path or built-in shape name.
    n_grasps : int
    seed : int
        Seeds the observation (and, unless the protocol shares them, the candidates).
    overrides : tuple of (field, value)
        Uncertainty fields set on top of the protocol's.

    Returns
    -------
    GraspProblem
    """
    from mabgrasp.config.presets import build_problem, get_protocol

    proto = get_protocol(protocol)
    if overrides:
        proto = proto.replace(uncertainty=protocol_uncertainty(protocol, overrides))
    with warnings.catch_warnings():
        # Studies build hundreds of problems: per-object warnings would bury the bar.
        warnings.simplefilter("ignore")
        return build_problem(spec, proto, n_grasps=n_grasps, seed=seed)


def with_uncertainty(problem, protocol: str, overrides: tuple):
    """``problem`` with the uncertainty of ``protocol`` plus ``overrides`` (the
    shape, GPIS and candidates do not depend on it, so a sweep builds them once)."""
    return replace(problem, uncertainty=protocol_uncertainty(protocol, overrides))
