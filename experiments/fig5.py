"""Reproduce `fig5` of Laskey et al.; same as `mabgrasp experiment fig5`.

    python experiments/fig5.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["fig5", *sys.argv[1:]]))
