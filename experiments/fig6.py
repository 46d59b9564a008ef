"""Reproduce `fig6` of Laskey et al.; same as `mabgrasp experiment fig6`.

    python experiments/fig6.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["fig6", *sys.argv[1:]]))
