"""Regenerate every figure and table of the paper, and experiments/README.md.

    python experiments/reproduce.py [--quick] [--dataset ../shared/data/kimia99]

Runs ``mabgrasp experiment all`` into experiments/out/ (experiments/quick/ with
--quick), then writes experiments/README.md from README_header.md and the report.
"""

import sys
from pathlib import Path

from mabgrasp.experiments.paper import main

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    argv = sys.argv[1:]
    quick = "--quick" in argv
    out = HERE / ("quick" if quick else "out")
    if "--out" not in argv:
        argv += ["--out", str(out)]
    rc = main(["all", *argv])
    if rc == 0 and not quick:
        report = (out / "report.md").read_text()
        # Images live in out/; the README sits one folder up.
        report = report.replace("](", "](out/").replace("](out/http", "](http")
        header = (HERE / "README_header.md").read_text()
        (HERE / "README.md").write_text(header + "\n" + report.split("\n", 1)[1])
    sys.exit(rc)
