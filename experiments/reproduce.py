"""Regenerate every figure and table of the paper and experiments/README.md's numbers.

    python experiments/reproduce.py [--quick] [--dataset ../shared/data/kimia99]

Same as ``mabgrasp experiment all``; writes experiments/out/ (or experiments/quick/).
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["all", *sys.argv[1:]]))
