"""Benchmark: a thin wrapper for `armsim bench` (same options, e.g. --duration 10): per-step cost of each solver,
closed-loop real-time factors, video and stress throughput (prints figures)."""

import sys

from armsim.sim.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
