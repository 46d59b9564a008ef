"""The results version and its pinned digests (issue 26, item 1).

``tests/results_pins.json`` holds, per results version, digests of
representative results (:mod:`mabgrasp.experiments.digests`). A change of code
that moves a digest fails :func:`test_serial_digests_match_their_pins` until
``RESULTS_VERSION`` is bumped and the new digests are pinned under it
(``python experiments/digest_runs.py --pin --ray``, which never rewrites a
version already pinned). The distributed digests are checked in
``tests/distributed/test_results_pins.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

from mabgrasp.version import RESULTS_VERSION

PINS = Path(__file__).resolve().parent / "results_pins.json"
HOW = ("bump RESULTS_VERSION in mabgrasp/version.py and pin the new digests "
       "(python experiments/digest_runs.py --pin --ray)")


def current_pins() -> dict:
    """The pins of the current results version (the test fails if there are none)."""
    versions = json.loads(PINS.read_text())["versions"]
    assert str(RESULTS_VERSION) in versions, f"no pins for RESULTS_VERSION {RESULTS_VERSION}"
    return versions[str(RESULTS_VERSION)]


def test_pins_belong_to_the_current_results_version():
    versions = json.loads(PINS.read_text())["versions"]
    assert max(map(int, versions)) == RESULTS_VERSION, "pins of a newer version than the code"
    pins = current_pins()
    assert set(pins) == {"serial", "distributed"}
    # A bump is a declared change of results: some digest moved with it.
    previous = versions.get(str(RESULTS_VERSION - 1))
    assert previous is None or previous != pins, "a version bump that changed no digest"


def test_serial_digests_match_their_pins():
    from mabgrasp.bandits.registry import POLICY_NAMES
    from mabgrasp.experiments.digests import serial_digests

    pins = current_pins()["serial"]
    got = serial_digests()
    assert {n for k in got if k.startswith("synthetic ") for n in [k.split(" ", 1)[1]]} \
        == set(POLICY_NAMES), "every policy is pinned"
    assert set(got) == set(pins), "the pinned set changed: " + HOW
    moved = sorted(k for k in got if got[k] != pins[k])
    assert not moved, f"results moved ({', '.join(moved)}): " + HOW
