"""Reproduce `table1` of Laskey et al.; same as `mabgrasp experiment table1`.

    python experiments/table1.py [--quick] [--dataset DIR] [--out DIR] [--seed S]
"""

import sys

from mabgrasp.experiments.paper import main

if __name__ == "__main__":
    sys.exit(main(["table1", *sys.argv[1:]]))
