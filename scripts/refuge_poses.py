"""Is there a pose that stays clear of a stress episode's obstacles from some time on, and how far is it?

    python scripts/refuge_poses.py --seed 4 --episode 85 --obstacles 1 1 --speed 0.01 0.05 --after 5

Draws random poses of the paper's arm inside ``|q| <= --within`` (seeded), and prints those whose every link keeps
at least ``--clearance`` (centre line to sphere centre) from every obstacle's true path over ``[--after, end]``,
nearest to the episode's start pose first (the largest joint change). Such a pose is a refuge: an arm already
there when the obstacles arrive needs no motion at all. Whether the arm can get there in time, past the obstacles,
is a different question (a route), which this does not answer.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from armsim.controller import PlanarChain, nearest_points
from armsim.controller.errors import ArmSimError
from armsim.sim.scenarios import obstacle_trajectories
from armsim.sim.stress.episodes import StressConfig, make_episode


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episode", type=int, required=True)
    parser.add_argument("--obstacles", type=int, nargs=2, metavar=("MIN", "MAX"), help="as armsim stress --obstacles")
    parser.add_argument("--speed", type=float, nargs=2, metavar=("MIN", "MAX"), help="as armsim stress --speed [m/s]")
    parser.add_argument("--after", type=float, default=0.0, help="from this time of the episode on [s]")
    parser.add_argument("--within", type=float, default=1.2, help="poses drawn inside |q| <= this [rad] (the band)")
    parser.add_argument("--clearance", type=float, default=0.12, help="least link-centre distance kept [m]")
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--show", type=int, default=5, help="how many refuges to print")
    args = parser.parse_args(argv)
    try:
        config = StressConfig()
        if args.obstacles or args.speed:
            config = StressConfig(obstacles=tuple(args.obstacles or config.obstacles),
                                  speed=tuple(args.speed or config.speed))
        scenario = make_episode(args.seed, args.episode, config).scenario
    except ArmSimError as exc:
        print(f"refuge_poses: {exc}", file=sys.stderr)
        return 2
    times = np.arange(args.after, scenario.duration + 1e-9, 0.05)
    centres = obstacle_trajectories(scenario.obstacles, times)[0].reshape(-1, 2)  # every obstacle at every time
    chain, q0 = PlanarChain(scenario.link_lengths), np.asarray(scenario.q0, dtype=float)
    rng = np.random.default_rng([args.seed, args.episode])
    found = []
    for q in rng.uniform(-args.within, args.within, (args.samples, chain.n)):
        clear = float(nearest_points(chain.state(q, np.zeros(chain.n)).points, centres).distance.min())
        if clear >= args.clearance:
            found.append((float(np.abs(q - q0).max()), clear, q))
    found.sort(key=lambda item: item[0])
    print(f"seed {args.seed} episode {args.episode}: {len(found)} of {args.samples} poses inside |q| <= "
          f"{args.within} keep {args.clearance} m from the obstacles' paths after {args.after} s")
    for change, clear, q in found[:args.show]:
        print(f"  q = {np.array2string(q, precision=2)}  clearance {clear:.3f} m, largest joint change from the start "
              f"{change:.2f} rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
