"""The distributed schemes' pinned digests (issue 26, item 1; see
``tests/test_results_version.py``): batch (M = 8) and split (M = 2) Thompson
sampling on the session's clear arms, 2 workers, 1,600 pulls, seed 3."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

PINS = Path(__file__).resolve().parents[1] / "results_pins.json"
pytestmark = pytest.mark.ray


def test_distributed_digests_match_their_pins(ray_session, clear_arms):
    from mabgrasp.experiments.digests import distributed_digests
    from mabgrasp.version import RESULTS_VERSION

    pins = json.loads(PINS.read_text())["versions"][str(RESULTS_VERSION)]["distributed"]
    got = distributed_digests(clear_arms)
    moved = sorted(k for k in got if got[k] != pins.get(k))
    assert set(got) == set(pins) and not moved, (
        f"results moved ({', '.join(moved)}): bump RESULTS_VERSION in mabgrasp/version.py and "
        "pin the new digests (python experiments/digest_runs.py --pin --ray)")
