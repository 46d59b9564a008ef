"""Reproduce `fig1` of Laskey et al.; same as `mabgrasp experiment fig1`.

    python experiments/fig1.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["fig1", *sys.argv[1:]]))
