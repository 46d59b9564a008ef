"""Reproduce `timing` of Laskey et al.; same as `mabgrasp experiment timing`.

    python experiments/timing.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["timing", *sys.argv[1:]]))
