"""Benchmark: controller cost per step for each solver and closed-loop real-time factors (prints figures)."""

import argparse

from armsim.sim.bench import run_bench

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=15.0, help="simulated seconds per real-time figure")
    parser.add_argument("--modes", nargs="+", default=["kinematic", "physics"], choices=["kinematic", "physics"])
    parser.add_argument("--no-video", action="store_true", help="skip the rendering figure")
    parser.add_argument("--stress-episodes", type=int, default=40, help="episodes of the stress figure (0: skip)")
    args = parser.parse_args()
    run_bench(duration=args.duration, modes=tuple(args.modes), video=not args.no_video,
              stress_episodes=args.stress_episodes)
