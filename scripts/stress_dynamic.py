"""Dynamic-obstacle stress sweep: a thin wrapper for `armsim stress` (same options, e.g. --episodes 200 --seed 0)."""

import sys

from armsim.sim.cli import main

if __name__ == "__main__":
    sys.exit(main(["stress", *sys.argv[1:]]))
