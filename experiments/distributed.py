"""Reproduce `distributed` of Laskey et al.; same as `mabgrasp experiment distributed`.

    python experiments/distributed.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["distributed", *sys.argv[1:]]))
