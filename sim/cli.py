"""The ``armsim`` command line."""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from controller.errors import ArmSimError


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="armsim", description="Bi-criteria acceleration-level obstacle avoidance of a redundant planar arm.")
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("list", help="list the scenarios and experiments")

    run = sub.add_parser("run", help="run one scenario into a run folder (log.npz, summary.json)")
    run.add_argument("scenario", help="scenario name (see `armsim list`)")
    run.add_argument("--out", required=True, help="run folder to write (must be new or empty, or use --force)")
    run.add_argument("--mode", choices=("physics", "kinematic"), default="physics",
                     help="physics: MuJoCo in the loop (default); kinematic: ideal double integrator")
    run.add_argument("--no-avoidance", action="store_true", help="leave out the obstacle rows")
    run.add_argument("--objective", choices=("bicriteria", "man"), default="bicriteria",
                     help="bicriteria (MAN + repetitive motion, default) or man (minimum acceleration norm)")
    run.add_argument("--d1", type=_non_negative_float, help="repetitive-motion gain [1/s^2] (default 10)")
    run.add_argument("--solver", choices=("rnn", "qp", "pinv"), default="rnn",
                     help="rnn: neural dynamics (default); qp: exact QP via qpsolvers; pinv: pseudo-inverse")
    run.add_argument("--qp-solver", default="osqp", help="qpsolvers backend for --solver qp (default osqp)")
    run.add_argument("--duration", type=_positive_float, help="run length [s] (default: the scenario's)")
    run.add_argument("--obstacles", choices=("solid", "ghost"), dest="obstacle_kind",
                     help="make every obstacle solid (collides) or ghost (distance only); default: the scenario's")
    run.add_argument("--model", help="MJCF scene to load (default: models/four_link_arm/scene.xml)")
    run.add_argument("--force", action="store_true", help="write into a non-empty --out (overwrites our files)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    bench = sub.add_parser("bench", help="print per-step cost of each solver and real-time factors")
    bench.add_argument("--duration", type=_positive_float, default=15.0, help="simulated seconds per figure")
    return parser


def describe_summary(s: dict) -> str:
    """One line of a run's key figures."""
    def num(value, fmt):
        return "n/a" if value is None else format(value, fmt)

    min_d = ("n/a" if s["min_distance"] is None
             else f"{s['min_distance']:.5f} m at t = {s['min_distance_time']:.3f} s")
    return (f"max tracking error {num(s['max_tracking_error'], '.2e')} m "
            f"(after 1 s {num(s['max_tracking_error_after_1s'], '.2e')} m), min distance {min_d}, "
            f"joint-limit violations {s['joint_limit_violations']}, relaxed steps {s['relaxed_steps']}, "
            f"{s['wall_time']:.1f} s wall ({num(s['real_time_factor'], '.1f')}x real time)")


def cmd_list() -> int:
    from sim.scenarios import SCENARIOS, experiments

    print("scenarios:")
    for scenario in SCENARIOS.values():
        print(f"  {scenario.name:16s} {scenario.duration:5.1f} s  {scenario.description}")
    print("experiments:")
    for name, runs in experiments().items():
        print(f"  {name:16s} " + "; ".join(r.label for r in runs))
    return 0


def cmd_run(args) -> int:
    from controller import make_solver
    from sim.output import prepare_out_dir, save_run
    from sim.run import controller_params, make_plant, run_scenario
    from sim.scenarios import RunOptions, get_scenario

    scenario = get_scenario(args.scenario)
    options = RunOptions(mode=args.mode, avoidance=not args.no_avoidance, objective=args.objective, d1=args.d1,
                         solver=args.solver, qp_solver=args.qp_solver, duration=args.duration,
                         obstacle_kind=args.obstacle_kind)
    # Everything that can be refused is checked before anything is written.
    params = controller_params(options)
    make_solver(options.solver, params, options.qp_solver)
    plant = make_plant(scenario, options, params, args.model)
    out = prepare_out_dir(args.out, force=args.force)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # backend chatter (OSQP status lines, sparse conversions)
        result = run_scenario(scenario, options, plant=plant, progress=not args.quiet)
    for message in result.summary.get("initial_intrusion", []):
        print(f"warning: {message}", file=sys.stderr)
    save_run(result, out)
    print(f"{scenario.name} ({options.mode}, {options.solver}): {describe_summary(result.summary)} -> {out}")
    return 0


def cmd_bench(args) -> int:
    from sim.bench import run_bench

    run_bench(duration=args.duration)
    return 0


def main(argv=None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    try:
        if args.command == "list":
            return cmd_list()
        if args.command == "run":
            return cmd_run(args)
        if args.command == "bench":
            return cmd_bench(args)
    except ArmSimError as exc:
        print(f"armsim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("armsim: interrupted", file=sys.stderr)
        return 130
    return 1


if __name__ == "__main__":
    sys.exit(main())
