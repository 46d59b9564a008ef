"""The results version: one number that moves with every declared change of results.

Every cache the project writes (the experiments' ``.study.pkl``, ``.runs/`` and
Table I caches, the distributed comparison's, a dataset's ``--out`` store) is
keyed by the resolved configuration *and* :data:`RESULTS_VERSION`, so a result
made by older code is recomputed, never reused. ``tests/test_results_version.py``
pins digests of representative results under this version: a change of code
that moves a digest fails that test until the pins and this number move
together (``python experiments/digest_runs.py --pin`` rewrites the pins).

Each grasp model has its own results version beside this one (its registry
module's ``RESULTS_VERSION``, as :func:`mabgrasp.models.registry.results_tag`
reads it): a result store's lines and the mesh and physics outputs record the
model's tag too, so a change of one model's results re-plans that model's
objects only. This number covers the layers above the models.

This module imports nothing beyond the standard library, so ``import mabgrasp``
stays light.
"""

from __future__ import annotations

import hashlib

__all__ = ["RESULTS_VERSION", "results_key", "key_digest"]

#: Bumped with every change of code that changes a result (a seed's answer,
#: trace or figure). History: 1 = the first pinned version (commit after 60cdc1c).
RESULTS_VERSION = 1


def results_key(text: str) -> str:
    """``text`` (a configuration's canonical text) tagged with the results version."""
    return f"results-v{RESULTS_VERSION}|{text}"


def key_digest(text: str, n: int = 64) -> str:
    """SHA-256 (hex, first ``n`` characters) of :func:`results_key` of ``text``."""
    return hashlib.sha256(results_key(text).encode()).hexdigest()[:n]
