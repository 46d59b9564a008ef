"""The paper's experiments; scripts in the repository's experiments/ call these."""

from mabgrasp.experiments.paper import EXPERIMENTS, run_experiments

__all__ = ["EXPERIMENTS", "run_experiments"]
