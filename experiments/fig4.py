"""Reproduce `fig4` of Laskey et al.; same as `mabgrasp experiment fig4`.

    python experiments/fig4.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["fig4", *sys.argv[1:]]))
