"""The predictive controller with other plan settings, over the default sweep's episodes: which settings matter.

    python scripts/horizon_variants.py '{"escape": false}' --episodes 200 --seed 0 --solver rnn
    python scripts/horizon_variants.py '{"escape": false}' --predictor true    # knows the obstacles' future
    python scripts/horizon_variants.py '{"refuge": true}' --classes runs/*/episodes.csv   # scored as the certifier

The first argument is a JSON object of :class:`~armsim.controller.predictive.HorizonSettings` fields. Each episode
runs in MuJoCo physics as in ``armsim stress`` (same episodes, same safety distance); a collision is any
arm-obstacle contact. ``--predictor true`` gives the plan the obstacles' true future (the certifier's predictor),
to tell a prediction error from a planning one. Prints the collision count and the colliding episodes.

``--classes`` scores the collisions against certified sweeps of the same seed and episodes (``armsim stress
--certify``): an episode is avoidable if any of their ``episodes.csv`` calls it so (a run with no contact, or a
certificate, is a witness whichever controller it came from), unavoidable if any proves it so.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

from armsim.controller.errors import ArmSimError


def _run(job) -> tuple[int, bool]:
    seed, index, settings, solver, predictor, obstacles, speed, distance = job
    from armsim.controller import Params
    from armsim.controller.predictive import HorizonSettings
    from armsim.sim.run import run_scenario
    from armsim.sim.scenarios import RunOptions
    from armsim.sim.stress.certify import TrueFuture
    from armsim.sim.stress.episodes import StressConfig, make_episode

    config = StressConfig()
    if obstacles or speed:
        config = StressConfig(obstacles=tuple(obstacles or config.obstacles), speed=tuple(speed or config.speed))
    scenario = make_episode(seed, index, config).scenario
    options = RunOptions(mode="physics", solver=solver, controller="predictive")
    from armsim.controller.predictive import ConstantTurn, Predictor

    future = {"true": TrueFuture(scenario.obstacles), "quadratic": Predictor(), "turn": ConstantTurn()}.get(predictor)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_scenario(scenario, options, params=Params(safety_distance=distance or config.safety_distance),
                              predictor=future, settings=HorizonSettings(**settings))
    return index, result.summary["contact_steps"] > 0


def episode_classes(paths) -> dict[int, str]:
    """Each episode's class from certified sweeps' ``episodes.csv`` files: avoidable or unavoidable if any file
    says so (a witness or a proof), else what they say (undetermined)."""
    from pathlib import Path

    from armsim.sim.stress.store import read_rows

    classes: dict[int, str] = {}
    for path in map(Path, paths):
        if not path.is_file():
            raise ArmSimError(f"{path}: no such episodes.csv")
        for row in read_rows(path):
            episode, certificate = int(row["episode"]), row["certificate"]
            if certificate in ("avoidable", "unavoidable"):
                if classes.get(episode) not in (None, "undetermined", "", certificate):
                    raise ArmSimError(f"episode {episode} is both {classes[episode]} and {certificate} in "
                                      f"{', '.join(map(str, paths))}: sweeps of different seeds or episodes?")
                classes[episode] = certificate
            else:
                classes.setdefault(episode, certificate or "undetermined")
    return classes


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("settings", help="JSON object of HorizonSettings fields, e.g. '{\"escape\": false}'")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver", default="rnn", choices=("rnn", "qp"))
    parser.add_argument("--predictor", default="default", choices=("default", "quadratic", "turn", "true"),
                        help="how the plan predicts the obstacles: the controller's default, quadratic extrapolation, "
                             "constant turn, or their true future")
    parser.add_argument("--only", default="", help="comma-separated episode numbers to run (default: all)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--obstacles", type=int, nargs=2, metavar=("MIN", "MAX"),
                        help="obstacles per episode, as armsim stress --obstacles (default: the sweep's)")
    parser.add_argument("--speed", type=float, nargs=2, metavar=("MIN", "MAX"),
                        help="obstacle speeds [m/s], as armsim stress --speed (default: the sweep's)")
    parser.add_argument("--safety-distance", type=float, default=None, metavar="D",
                        help="the controller's safety distance d [m] (default: the sweep's)")
    parser.add_argument("--classes", nargs="+", metavar="CSV", default=(),
                        help="episodes.csv of certified sweeps of the same seed: score the collisions in avoidable "
                             "episodes")
    args = parser.parse_args(argv)
    try:
        settings = json.loads(args.settings)
        from armsim.controller.predictive import HorizonSettings

        HorizonSettings(**settings)
    except (ValueError, TypeError, ArmSimError) as exc:
        print(f"horizon_variants: bad settings {args.settings!r}: {exc}", file=sys.stderr)
        return 2
    try:
        classes = episode_classes(args.classes)
    except (OSError, ValueError, ArmSimError) as exc:
        print(f"horizon_variants: --classes: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    indices = [int(i) for i in args.only.split(",")] if args.only else range(args.episodes)
    jobs = [(args.seed, i, settings, args.solver, args.predictor, args.obstacles, args.speed,
             args.safety_distance) for i in indices]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(_run, jobs))
    collided = [index for index, hit in results if hit]
    print(f"{json.dumps(settings)} {args.solver} predictor={args.predictor}: collisions in {len(collided)} of "
          f"{len(results)} episodes ({time.perf_counter() - start:.0f} s)")
    print("episodes:", " ".join(map(str, collided)))
    if classes:
        ran = {index for index, _ in results}
        avoidable = sorted(i for i in ran if classes.get(i) == "avoidable")
        hit = [i for i in collided if classes.get(i) == "avoidable"]
        share = 100.0 * len(hit) / len(avoidable) if avoidable else 0.0
        print(f"collisions in avoidable episodes: {len(hit)} of {len(avoidable)} ({share:.1f}%):",
              " ".join(map(str, hit)))
        print("unclassed episodes run:", " ".join(str(i) for i in sorted(ran) if i not in classes) or "none")
    return 0


if __name__ == "__main__":
    sys.exit(main())
