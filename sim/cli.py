"""The ``armsim`` command line.

Each command's handler imports the modules it runs when it runs, not at the top of this module: that keeps
``armsim --help``, ``armsim list`` and a mistyped option free of MuJoCo, the renderer and the sweeps. (Elsewhere
only ``sim/results.py`` imports inside functions, for the same reason and saying so at each, and the optional
``ray`` backend where it is asked for.)
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import warnings
from pathlib import Path

from armsim.controller.errors import ArmSimError
from armsim.controller.params import CONTROLLERS, DEFAULT_ARM_CONTROLLER, DEFAULT_CONTROLLER
from armsim.controller.solvers import DEFAULT_QP_SOLVER, SOLVER_KINDS, TRACKING_ONLY_SOLVERS
from armsim.sim.scenario_format import MAX_DURATION, PORTABLE


class OneLineParser(argparse.ArgumentParser):
    """argparse, with a usage error in one line (and where to find help) instead of the whole usage first."""

    def error(self, message: str):
        # "argument --seed: '-1' must be >= 0" reads as "--seed -1: must be >= 0", the option as typed.
        message = re.sub(r"^argument (\S+): '([^']*)' (is|must) ", r"\1 \2 \3 ", message)
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


_QP_SOLVER_HELP = (f"qpsolvers backend for --solver qp (default {DEFAULT_QP_SOLVER}, the fastest installed; "
                   "osqp is the cross-check)")


def _add_solver_options(parser, from_scenario: bool = False) -> None:
    """--controller, --solver, --qp-solver; ``from_scenario``: their defaults are the scenario file's (None here)."""
    default = "the scenario's; " if from_scenario else ""
    parser.add_argument("--controller", choices=tuple(CONTROLLERS), default=None if from_scenario else
                        DEFAULT_CONTROLLER,
                        help=f"paper: the paper's fold of the joint limits (reproduces its tables); reactive: joint "
                             f"limits that hold, rows that brake early; predictive: the reactive QP following a 2 s "
                             f"plan against predicted obstacles; refuge: predictive, and a global search for a clear "
                             f"pose when the obstacles' course 8 s ahead closes on the plan (default "
                             f"{default}{DEFAULT_CONTROLLER} on the paper's arm, {DEFAULT_ARM_CONTROLLER} on an MJCF "
                             f"arm)")
    parser.add_argument("--solver", choices=SOLVER_KINDS, default=None if from_scenario else "rnn",
                        help=f"rnn: neural dynamics (default {default}rnn); rnn-paper: the paper's own network; qp: "
                             "exact QP via qpsolvers; pinv: pseudo-inverse (tracking only: no obstacle rows, no joint "
                             "bounds)")
    parser.add_argument("--qp-solver", help=_QP_SOLVER_HELP)


def _check_solver_options(args) -> None:
    """--qp-solver only with --solver qp; an unknown or missing backend is refused before any work."""
    if args.qp_solver is not None and args.solver != "qp":
        raise ArmSimError(f"--qp-solver {args.qp_solver} has no effect with --solver {args.solver}; "
                          "it names the backend of --solver qp")
    if args.solver == "qp":
        from armsim.controller import Params, make_solver

        make_solver("qp", Params(), args.qp_solver)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _duration(text: str) -> float:
    value = _positive_float(text)
    if not value <= MAX_DURATION:
        raise argparse.ArgumentTypeError(f"{text!r} is too long: at most {MAX_DURATION:g} s")
    return value


def _integer(minimum: int):
    """An argparse type: an integer >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be >= {minimum}")
        return value
    return parse


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 640x480") from None
    return width, height


def _add_video_options(parser, required: bool) -> None:
    parser.add_argument("--video", required=required, help="MP4 to write (off-screen, MUJOCO_GL=egl by default)")
    parser.add_argument("--fps", type=_positive_float, default=30.0,
                        help="video frame rate (default 30, at most 1000: the log's rate)")
    parser.add_argument("--size", type=_size, default=(640, 480), help="video size WIDTHxHEIGHT (default 640x480)")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="armsim", description="Bi-criteria acceleration-level obstacle avoidance of a redundant arm (the "
                                   "paper's planar arm, or any MJCF arm).")
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("list", help="list the scenarios and experiments")
    show = sub.add_parser("show", help="print a built-in scenario's file (a starting point to copy)")
    show.add_argument("scenario", help="built-in scenario name (see `armsim list`)")

    run = sub.add_parser("run", help="run one scenario into a run folder (log.npz, summary.json, scenario.toml)")
    run.add_argument("scenario", help="a built-in scenario's name (see `armsim list`) or a scenario file FILE.toml "
                     "(docs/scenario_files.md)")
    run.add_argument("--out", required=True, help="run folder to write (must be new or empty, or use --force)")
    run.add_argument("--mode", choices=("physics", "kinematic"), default=None,
                     help="physics: MuJoCo in the loop; kinematic: ideal double integrator (default: the scenario's, "
                          "physics)")
    run.add_argument("--no-avoidance", action="store_true", help="leave out the obstacle rows")
    run.add_argument("--objective", choices=("bicriteria", "man"), default=None,
                     help="bicriteria (MAN + repetitive motion) or man (minimum acceleration norm) (default: the "
                          "scenario's, bicriteria)")
    run.add_argument("--d1", type=_non_negative_float, help="repetitive-motion gain [1/s^2] (default: the "
                     "scenario's, 10)")
    _add_solver_options(run, from_scenario=True)
    run.add_argument("--duration", type=_duration, help="run length [s] (default: the scenario's)")
    run.add_argument("--obstacles", choices=("solid", "ghost"), dest="obstacle_kind",
                     help="make every obstacle solid (collides) or ghost (distance only); default: the scenario's")
    run.add_argument("--model", help="MJCF scene to load (default: models/four_link_arm/scene.xml); with --ee, "
                     "any arm's MJCF")
    run.add_argument("--ee", help="the end effector (site or body) of --model's arm: runs a portable scenario "
                     f"({', '.join(PORTABLE)}) on any arm")
    run.add_argument("--force", action="store_true",
                     help="write into a non-empty --out (overwrites our files), and over an existing --video")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_video_options(run, required=False)

    render = sub.add_parser("render", help="replay a finished run's log through the model into an MP4")
    render.add_argument("run_dir", help="a run folder written by `armsim run`, or an arm sweep's certificate folder "
                        "(DIR/certificates/episode_N of `armsim stress --ee ... --certify`)")
    render.add_argument("--model", help="MJCF scene (default: models/four_link_arm/scene.xml)")
    render.add_argument("--force", action="store_true", help="overwrite an existing --video")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_video_options(render, required=True)

    compare = sub.add_parser("compare", help="video: the run with avoidance, and without it as a translucent ghost")
    compare.add_argument("scenario", help="a built-in scenario's name (see `armsim list`) or FILE.toml")
    compare.add_argument("--mode", choices=("physics", "kinematic"), default=None,
                         help="default: the scenario's (physics)")
    _add_solver_options(compare, from_scenario=True)
    compare.add_argument("--duration", type=_duration, help="run length [s] (default: the scenario's)")
    compare.add_argument("--obstacles", choices=("solid", "ghost"), dest="obstacle_kind")
    compare.add_argument("--model", help="with --ee: any arm's MJCF, for a portable scenario (default for those: "
                         "models/seven_dof_arm/scene.xml)")
    compare.add_argument("--ee", help="the end effector (site or body) of --model's arm")
    compare.add_argument("--force", action="store_true", help="overwrite an existing --video")
    compare.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_video_options(compare, required=True)

    reproduce = sub.add_parser("reproduce", help="every experiment of the paper: videos, figures, report")
    reproduce.add_argument("--out", required=True, help="folder to write (new or empty, or use --force)")
    reproduce.add_argument("--mode", choices=("physics", "kinematic"), default="physics")
    reproduce.add_argument("--workers", type=_integer(1), default=os.cpu_count() or 1,
                           help="parallel runs (default: cores)")
    reproduce.add_argument("--videos", choices=("avoidance", "all", "none"), default="avoidance",
                           help="which runs get a video (default: the avoidance experiment's, plus compare videos)")
    reproduce.add_argument("--fps", type=_positive_float, default=30.0)
    reproduce.add_argument("--size", type=_size, default=(640, 480))
    reproduce.add_argument("--force", action="store_true", help="write into a non-empty --out")
    reproduce.add_argument("--quiet", action="store_true", help="no progress bar")

    stress = sub.add_parser("stress", help="random dynamic-obstacle episodes in parallel: CSV, summary, figures")
    stress.add_argument("--episodes", type=_integer(1), required=True, help="number of random episodes")
    stress.add_argument("--seed", type=_integer(0), default=0,
                        help="sweep seed (same seed, same episodes; default 0)")
    stress.add_argument("--workers", type=_integer(1), help="parallel episodes (default: all cores)")
    stress.add_argument("--out", required=True, help="sweep folder (new or empty; or --resume / --force)")
    _add_solver_options(stress, from_scenario=True)
    stress.add_argument("--mode", choices=("physics", "kinematic"), default=None,
                        help="default: --scenario's, else physics")
    stress.add_argument("--scenario", help="a scenario file (or a built-in's name) as the base: its arm, start pose, "
                        "path, controller, solver, parameters, mode and duration; the sweep draws the obstacles")
    stress.add_argument("--backend", default="local", help="local (process pool) or ray")
    stress.add_argument("--address", help="Ray cluster address HOST:PORT (default: start a local Ray)")
    stress.add_argument("--baseline", action="store_true", help="also run every episode without the obstacle rows")
    stress.add_argument("--table", action="store_true",
                        help="MJCF arms: a table top 0.22 m under the start tip, a scene geom every link keeps d from "
                             "(the squeeze between moving obstacles and a static one)")
    stress.add_argument("--videos", type=_integer(0), default=3,
                        help="re-run the K lowest-clearance episodes with video")
    stress.add_argument("--resume", action="store_true", help="finish an interrupted sweep in --out")
    stress.add_argument("--force", action="store_true", help="start over in a non-empty --out")
    stress.add_argument("--duration", type=_duration, default=None,
                        help="episode length [s] (default: --scenario's, else 15)")
    stress.add_argument("--obstacles", type=int, nargs=2, metavar=("MIN", "MAX"), default=None,
                        help="obstacle count range (default 1 5 on the paper's arm, 1 3 on an MJCF arm)")
    stress.add_argument("--speed", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                        help="obstacle speed range [m/s] (default 0.01 0.2 on the paper's arm, 0.02 0.1 on an MJCF "
                             "arm)")
    stress.add_argument("--motions", nargs="+", choices=("line", "circle", "waypoints"), default=None,
                        help="the obstacles' motion kinds to draw from (default: all three)")
    stress.add_argument("--certify", action="store_true",
                        help="class every collision episode: unavoidable (reachability bound), avoidable (a planner "
                             "that knows the obstacles' future, replayed in physics with 0 contacts; kept in "
                             "certificates/), or undetermined")
    stress.add_argument("--quiet", action="store_true", help="no progress bar")
    stress.add_argument("--model", help="with --ee: any arm's MJCF, for random 3D episodes on the generic path")
    stress.add_argument("--ee", help="the end effector (site or body) of --model's arm")

    bench = sub.add_parser("bench", help="print per-step cost of each solver and real-time factors")
    bench.add_argument("--duration", type=_duration, default=15.0, help="simulated seconds per figure")
    bench.add_argument("--modes", nargs="+", default=["kinematic", "physics"], choices=["kinematic", "physics"])
    bench.add_argument("--no-video", action="store_true", help="skip the rendering figure")
    bench.add_argument("--stress-episodes", type=_integer(0), default=None,
                       help="episodes of the stress figure (default 40; 0: skip)")
    bench.add_argument("--controller", choices=tuple(CONTROLLERS),
                       help=f"the controller whose figures are printed (default {DEFAULT_CONTROLLER}; with --model "
                            f"{DEFAULT_ARM_CONTROLLER})")
    bench.add_argument("--model", help="with --ee: the real-time factors of this arm on the generic path only "
                       "(the mixed-obstacles scenario, its first 3 s, or --duration if shorter)")
    bench.add_argument("--ee", help="the end effector (site or body) of --model's arm")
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
    from armsim.sim.builtin import experiments
    from armsim.sim.scenario_file import builtin_names, builtin_path, parse

    print("scenarios (`armsim show NAME` prints one's file; `armsim run FILE.toml` runs your own):")
    for name in builtin_names():
        raw = parse(builtin_path(name))
        arm = "paper's arm" if raw.get("arm", {}).get("model") == "paper" else "7-DoF arm "
        print(f"  {name:18s} {arm} {raw.get('duration', 0):5.1f} s  {raw.get('description', '')}")
    print(f"portable: {', '.join(PORTABLE)} also run on any arm: --model ARM.xml --ee NAME")
    print("experiments:")
    for name, runs in experiments().items():
        print(f"  {name:16s} " + "; ".join(r.label for r in runs))
    return 0


def cmd_show(args) -> int:
    from armsim.sim.scenario_file import builtin_path

    sys.stdout.write(builtin_path(args.scenario).read_text())
    return 0


def load_scenario(args, arm_flags: bool = True):
    """The scenario file of ``args.scenario`` (a built-in's name or FILE.toml), checked, with the command line's
    options over the file's (the run folder's ``scenario.toml`` records the result)."""
    from armsim.sim.scenario_file import load

    changes: dict = {}
    if getattr(args, "mode", None):
        changes["mode"] = args.mode
    if getattr(args, "duration", None):
        changes["duration"] = args.duration
    controller = {key: getattr(args, attr) for key, attr in (("name", "controller"), ("solver", "solver"),
                                                              ("qp_solver", "qp_solver"), ("objective", "objective"))
                  if getattr(args, attr, None) is not None}
    if getattr(args, "no_avoidance", False):
        controller["avoidance"] = False
    if getattr(args, "d1", None) is not None:
        controller["params"] = {"d1": args.d1}
    if controller:
        changes["controller"] = controller
    scenario = load(args.scenario, changes, solid=None if not getattr(args, "obstacle_kind", None)
                    else args.obstacle_kind == "solid")
    solver = scenario.content["controller"]["solver"]
    if args.qp_solver is not None and solver != "qp":
        raise ArmSimError(f"--qp-solver {args.qp_solver} has no effect with --solver {solver}; it names the backend "
                          "of --solver qp")
    if arm_flags and not scenario.paper and (args.model or args.ee):
        raise ArmSimError(f"--model/--ee with {args.scenario}: the scenario names its arm (arm.model, arm.ee); "
                          "the portable layout on another arm is `armsim run NAME --model ARM.xml --ee NAME`")
    return scenario


def _note_tracking_only(solver: str) -> None:
    if solver in TRACKING_ONLY_SOLVERS:
        print(f"note: --solver {solver} solves the tracking rows alone: no obstacle rows, no joint bounds "
              "(the summary says so)", file=sys.stderr)


def _resolve_arm(args) -> None:
    """Check a portable scenario's arm options (``--model ARM.xml --ee NAME``, or neither: the seven-joint arm of
    models/) and what the generic path cannot do yet; fills in the default arm."""
    from armsim.controller.errors import InvalidParameterError
    from armsim.sim.portable import DEFAULT_ARM

    if args.ee and not args.model:
        raise InvalidParameterError("--ee needs --model ARM.xml (the arm's MJCF)")
    if args.model and not args.ee:
        raise InvalidParameterError(f"scenario {args.scenario!r} with --model needs --ee NAME (the arm's end "
                                    "effector, a site or a body)")
    if not args.model:  # the seven-joint arm of models/
        args.model, args.ee = (str(x) for x in DEFAULT_ARM)
    if args.scenario not in PORTABLE:
        raise InvalidParameterError(f"scenario {args.scenario!r} with --ee: the portable ones are "
                                    f"{', '.join(PORTABLE)}")
    _check_solver_options(args)


def _fill_defaults(args, arm: bool = True) -> None:
    """The defaults of the options a scenario file would give: for the portable layout on a user's arm, or
    (``arm`` false) for a sweep of the paper's arm."""
    for name, value in (("mode", "physics"), ("solver", "rnn"),
                        ("controller", DEFAULT_ARM_CONTROLLER if arm else DEFAULT_CONTROLLER),
                        ("objective", "bicriteria")):
        if getattr(args, name, None) is None:
            setattr(args, name, value)


class _PaperJob:
    """``run``/``compare`` of a scenario on the paper's arm (a built-in or a file without an arm of its own)."""

    def __init__(self, args, scenario_file):
        self.args, self.file, self.text = args, scenario_file, scenario_file.text
        self.scenario, self.options, _ = scenario_file.paper_run()
        self.label = self.scenario.name
        _note_tracking_only(self.options.solver)

    def simulate(self, avoidance: bool | None = None, obstacles: str | None = None):
        """The run (``avoidance``, ``obstacles``: over the file's and the command line's, where given)."""
        import dataclasses

        from armsim.sim.run import run_scenario

        options = self.options
        if avoidance is not None:
            options = dataclasses.replace(options, avoidance=avoidance)
        if obstacles is not None:
            options = dataclasses.replace(options, obstacle_kind=obstacles)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # backend chatter (OSQP status lines, sparse conversions)
            result = run_scenario(self.scenario, options, params=self.file.base_params(), progress=not self.args.quiet,
                                  scene_path=self.args.model)
        result.summary["scenario_file"] = self.file.record()
        return result

    def save(self, result, out) -> None:
        from armsim.sim.output import save_run

        save_run(result, out, self.text)

    def describe(self, summary: dict) -> str:
        for message in summary.get("initial_intrusion", []):
            print(f"warning: {message}", file=sys.stderr)
        options = summary["options"]
        return f"({options['mode']}, {options['solver']}): {describe_summary(summary)}"

    def video(self, real, ghost=None) -> None:
        _write_video(self.args, real.log, real.summary, scene_path=self.args.model,
                     **({} if ghost is None else {"ghost_log": ghost.log}))


class _ArmJob:
    """``run``/``compare`` on an MJCF arm: a scenario file naming its arm, or a portable scenario laid out on
    ``--model/--ee`` (default the seven-joint arm)."""

    def __init__(self, args, scenario_file=None):
        self.args, self.file = args, scenario_file
        self.text = None if scenario_file is None else scenario_file.text
        self.label = args.scenario if scenario_file is None else scenario_file.name
        if scenario_file is None:
            _fill_defaults(args)
            _resolve_arm(args)

    def simulate(self, avoidance: bool | None = None, obstacles: str | None = None):
        """The run (``avoidance``: over the file's or ``--no-avoidance``, where given; ``obstacles``: a portable
        scenario's ``--obstacles``, which a file had applied when it was loaded)."""
        from armsim.sim.portable import simulate, simulate_file

        a = self.args
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if self.file is not None:
                return simulate_file(self.file, avoidance, progress=not a.quiet)
            if avoidance is None:
                avoidance = not getattr(a, "no_avoidance", False)
            return simulate(a.scenario, a.model, a.ee, a.solver, a.qp_solver, a.mode, avoidance, a.duration,
                            a.controller, a.objective, getattr(a, "d1", None), progress=not a.quiet,
                            solid=None if obstacles is None else obstacles == "solid")

    def save(self, run, out) -> None:
        from armsim.sim.portable import save_arm_run

        save_arm_run(run, out, self.text)

    def describe(self, s: dict) -> str:
        for note in s["model_changes"]:
            print(f"model: {note}", file=sys.stderr)
        parts = [f"{s['duration']:g} s"]
        if s["min_distance"] is not None:
            parts.append(f"min clearance {s['min_distance']:.4f} m (d = {s['safety_distance']:g}, surface to "
                         "surface)")
        if s["contact_steps"] is not None:
            parts.append(f"{s['contact_steps']} contact steps")
        if "min_scene_distance" in s:  # the scene's geoms and the arm's own pairs, where they are barriers
            parts.append(f"scene ({', '.join(s['scene_geoms'])}) {s['min_scene_distance']:.4f} m, "
                         f"{s['scene_contact_steps']} contact steps")
        if "min_self_distance" in s:
            parts.append(f"own {s['self_pairs']} pairs {s['min_self_distance']:.4f} m, {s['self_contact_steps']} "
                         "contact steps")
        if s["max_tracking_error_after_1s"] is not None:
            parts.append(f"tracking error after 1 s {1000 * s['max_tracking_error_after_1s']:.2f} mm")
        parts.append(f"{s['joint_limit_violations']} steps past a joint limit")
        parts.append(f"{s['real_time_factor']:.2f}x real time")
        return f"on {s['model']} ({s['mode']}, {s['controller']}, {s['solver']}): {', '.join(parts)}"

    def video(self, real, ghost=None) -> None:
        from armsim.sim.portable import _render, compare_runs

        a = self.args
        if ghost is None:
            info = _render(real, a.video, a.fps, tuple(a.size), progress=not a.quiet)
            print(f"video: {info['frames']} frames at {info['fps']:g} fps -> {a.video}")
            return
        _, _, figure = compare_runs(real, ghost, a.video, a.fps, tuple(a.size))
        print(f"video: {real.summary['video']['frames']} frames at {real.summary['video']['fps']:g} fps -> "
              f"{a.video}; figure -> {figure}")


def _job(args):
    """The ``run``/``compare`` request of ``args``, checked before anything is written: a portable scenario on an
    MJCF arm (``--ee``, or ``--model`` with a portable scenario's name), else the scenario file (a built-in's name or
    FILE.toml) on its arm."""
    from armsim.sim.scenario_file import is_scenario_file

    if args.ee or (args.model and args.scenario in PORTABLE and not is_scenario_file(args.scenario)):
        return _ArmJob(args)
    scenario_file = load_scenario(args)  # --obstacles solid|ghost sets every obstacle of the file
    return _PaperJob(args, scenario_file) if scenario_file.paper else _ArmJob(args, scenario_file)


def cmd_run(args) -> int:
    """``armsim run``: one scenario on its arm, to a run folder (log, summary; a figure on an MJCF arm), and with
    ``--video`` its MP4."""
    from armsim.sim.output import new_out_dir
    from armsim.sim.render.encoding import check_video_request

    job = _job(args)
    if args.video:  # everything that can be refused is checked before anything is written
        check_video_request(args.video, args.fps, *args.size, overwrite=args.force)
    with new_out_dir(args.out, force=args.force) as out:  # removed again if the run fails or is interrupted
        result = job.simulate(obstacles=getattr(args, "obstacle_kind", None))
        job.save(result, out)
    print(f"{job.label} {job.describe(result.summary)} -> {out}")
    if args.video:
        job.video(result)
    return 0


def cmd_compare(args) -> int:
    """``armsim compare``: a scenario with and without avoidance (the second as a ghost arm, passing through the
    obstacles as the paper's virtual shadow does unless ``--obstacles`` says otherwise) in one video."""
    from armsim.sim.render.encoding import check_video_request

    job = _job(args)
    check_video_request(args.video, args.fps, *args.size, overwrite=args.force)
    kind = getattr(args, "obstacle_kind", None)
    real = job.simulate(True, kind)
    # The paper's shadow passes through the obstacle as its virtual shadow does (a ghost) unless told otherwise.
    shadow = job.simulate(False, kind or ("ghost" if isinstance(job, _PaperJob) else None))
    print(f"with avoidance:    {job.describe(real.summary)}")
    print(f"without avoidance: {job.describe(shadow.summary)}")
    job.video(real, shadow)
    return 0


def _write_video(args, log: dict, summary: dict, **extra) -> None:
    """Render a log to ``args.video`` at ``args.fps`` and ``args.size``, and say so in one line."""
    from armsim.sim.render.video import render_log

    info = render_log(log, summary, args.video, fps=args.fps, width=args.size[0], height=args.size[1],
                      progress=not args.quiet, **extra)
    print(f"video: {info['frames']} frames at {info['fps']:g} fps, {info['ms_per_frame']:.1f} ms/frame "
          f"-> {args.video}")


def cmd_render(args) -> int:
    from armsim.sim.output import load_log, load_summary
    from armsim.sim.portable import is_portable_run, render_portable
    from armsim.sim.render.encoding import check_video_request

    if args.model and (is_portable_run(args.run_dir) or _is_certificate(args.run_dir)):
        raise ArmSimError(f"--model with {args.run_dir}: the run names its arm (its summary's model); --model is "
                          "the paper arm's scene")
    if is_portable_run(args.run_dir):  # a run on any arm (`armsim run ... --ee`)
        check_video_request(args.video, args.fps, *args.size, overwrite=args.force)
        info = render_portable(args.run_dir, args.video, args.fps, tuple(args.size))
        print(f"video: {info['frames']} frames at {info['fps']:g} fps -> {args.video}")
        return 0
    from armsim.sim.stress.any_arm import is_arm_certificate, render_certificate

    if is_arm_certificate(args.run_dir):  # an arm sweep's certificate (`stress --ee ... --certify`)
        check_video_request(args.video, args.fps, *args.size, overwrite=args.force)
        info = render_certificate(args.run_dir, args.video, args.fps, tuple(args.size))
        print(f"video: {info['frames']} frames at {info['fps']:g} fps -> {args.video}")
        return 0

    log, summary = load_log(args.run_dir), load_summary(args.run_dir)  # a damaged run folder is refused first
    if log["obstacle_pos"].ndim != 3 or log["obstacle_pos"].shape[1] != len(summary["obstacles"]):
        raise ArmSimError(f"{args.run_dir!r}: log.npz and summary.json disagree on the obstacles "
                          "(not from the same run)")
    check_video_request(args.video, args.fps, *args.size, overwrite=args.force)
    _write_video(args, log, summary, scene_path=args.model)
    return 0


def _is_certificate(folder) -> bool:
    from armsim.sim.stress.any_arm import is_arm_certificate

    return is_arm_certificate(folder)


def cmd_reproduce(args) -> int:
    from armsim.sim.output import new_out_dir
    from armsim.sim.reproduce import reproduce

    # Interrupted or refused (reproduce checks the video request first), the runs that finished are kept; the
    # folder is removed if nothing finished.
    with new_out_dir(args.out, force=args.force, keep_finished=True) as out:
        report = reproduce(out, mode=args.mode, workers=args.workers, videos=args.videos, fps=args.fps,
                           width=args.size[0], height=args.size[1], progress=not args.quiet)
    print(f"reproduce: {report['run_count']} runs and {report['compare_count']} compare videos in "
          f"{report['total_seconds']:.1f} s -> {out / 'report.html'}")
    return 0


def cmd_bench(args) -> int:
    from armsim.sim.bench import arm_bench, run_bench

    if args.model or args.ee:
        if not (args.model and args.ee):
            raise ArmSimError("bench on an arm needs both --model ARM.xml and --ee NAME")
        ignored = [flag for flag, given in (("--no-video", args.no_video),
                                            ("--stress-episodes", args.stress_episodes is not None)) if given]
        if ignored:
            raise ArmSimError(f"{', '.join(ignored)} with --model: an arm's bench has no video or stress figure")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arm_bench(args.model, args.ee, tuple(args.modes), min(args.duration, 3.0),
                      args.controller or DEFAULT_ARM_CONTROLLER)
        return 0

    run_bench(duration=args.duration, modes=tuple(args.modes), video=not args.no_video,
              stress_episodes=40 if args.stress_episodes is None else args.stress_episodes,
              controller=args.controller or DEFAULT_CONTROLLER)
    return 0


def _base_distance(base: str) -> float:
    from armsim.sim.stress.episodes import base_scenario

    return base_scenario(base).params().safety_distance


def _stress_base(args) -> str:
    """``stress --scenario``: the file's resolved content as the sweep's base (the command line's options over the
    file's), its arm, solver, controller, mode and duration into ``args``; ``""`` without one."""
    if not args.scenario:
        args.duration = args.duration or 15.0
        _fill_defaults(args, arm=bool(args.ee))
        return ""
    from armsim.sim.scenario_format import dump_toml

    if args.model or args.ee:
        raise ArmSimError("--scenario names its arm (arm.model, arm.ee): leave out --model/--ee")
    base = load_scenario(args, arm_flags=False)
    c = base.content["controller"]
    args.solver, args.controller = c["solver"], c["name"]
    args.qp_solver = c["qp_solver"] if c["solver"] == "qp" else None
    args.mode, args.duration = base.content["mode"], base.content["duration"]
    if not base.paper:
        args.model, args.ee = base.content["arm"]["model"], base.content["arm"]["ee"]
    return dump_toml(base.content)


def _arm_sweep(args, base: str):
    """``stress --model ARM.xml --ee NAME``: random 3D episodes on any arm; ``base``: a scenario file's resolved
    text (``--scenario``)."""
    from armsim.sim.stress.any_arm import ARM_MOTIONS, ARM_OBSTACLES, ARM_SPEED, ArmSweep

    if not args.model:
        raise ArmSimError("--ee needs --model ARM.xml (the arm's MJCF)")
    return ArmSweep.of(args.model, args.ee, args.episodes, seed=args.seed, workers=args.workers, solver=args.solver,
                       qp_solver=args.qp_solver, duration=args.duration, scenario=base, baseline=args.baseline,
                       videos=args.videos, backend=args.backend, address=args.address,
                       controller=args.controller or DEFAULT_ARM_CONTROLLER, certify=args.certify,
                       motions=tuple(args.motions or ARM_MOTIONS), obstacles=tuple(args.obstacles or ARM_OBSTACLES),
                       speed=tuple(args.speed or ARM_SPEED), mode=args.mode, table=args.table)


def _paper_sweep(args, base: str):
    """``stress`` on the paper's arm: random 2D episodes (:class:`~sim.stress.sweep.SweepOptions`)."""
    from armsim.controller import Params, PlanarChain
    from armsim.controller.params import PAPER_LINK_LENGTHS
    from armsim.sim.run import check_run_memory
    from armsim.sim.stress import StressConfig, SweepOptions

    if args.baseline and args.solver in TRACKING_ONLY_SOLVERS:
        raise ArmSimError(f"--baseline with --solver {args.solver}: its runs have no obstacle rows already")
    if args.table:
        raise ArmSimError("--table is for MJCF arms (--model ARM.xml --ee NAME): the paper's planar arm has no scene")
    config = StressConfig(duration=args.duration, **({"obstacles": tuple(args.obstacles)} if args.obstacles else {}),
                          **({"speed": tuple(args.speed)} if args.speed else {}),
                          **({"motions": tuple(args.motions)} if args.motions else {}),
                          **({"scenario": base, "safety_distance": _base_distance(base)} if base else {}))
    options = SweepOptions(episodes=args.episodes, seed=args.seed, workers=args.workers, solver=args.solver,
                           qp_solver=args.qp_solver or DEFAULT_QP_SOLVER, mode=args.mode,
                           controller=args.controller, backend=args.backend,
                           address=args.address, baseline=args.baseline, videos=args.videos, certify=args.certify,
                           config=config)
    n = PlanarChain(PAPER_LINK_LENGTHS).n  # the stress episodes' arm; each worker runs one episode at a time
    check_run_memory(config.duration, Params().dt, n, n, config.obstacles[1],
                     runs_at_once=args.workers or os.cpu_count() or 1)
    return options


def cmd_stress(args) -> int:
    """``armsim stress``: a sweep on the paper's arm, or with ``--model/--ee`` on any arm; one run
    (:func:`~sim.stress.sweep.run_sweep`) for both."""
    from armsim.sim.stress import StressInterruptedError
    from armsim.sim.stress.sweep import run_sweep

    base = _stress_base(args)
    if args.resume and args.force:
        raise ArmSimError("--resume and --force exclude each other")
    _check_solver_options(args)
    sweep = _arm_sweep(args, base) if args.ee else _paper_sweep(args, base)
    if sweep.videos:
        from armsim.sim.render.gl import check_gl_environment

        check_gl_environment()
    try:
        summary = run_sweep(args.out, sweep, resume=args.resume, force=args.force, progress=not args.quiet)
    except StressInterruptedError as exc:
        from armsim.sim.interrupts import exit_status

        print(f"armsim: {exc}", file=sys.stderr)
        return exit_status()
    print(describe_arm_sweep(summary, args.out) if args.ee else describe_sweep(summary, args.out))
    return 0


def describe_arm_sweep(summary: dict, out) -> str:
    """An arm sweep's summary in a few lines."""
    lines = [f"stress on {summary['model']} ({summary['solver']}, {summary['controller']}, {summary['episodes']} "
             f"episodes of {summary['duration']:g} s): {summary['collisions']} collisions, min clearance "
             f"{summary['min_clearance']:.4f} m (d = {summary['safety_distance']:g}, surface to surface), "
             f"{summary['episodes_past_a_joint_limit']} episodes past a joint limit "
             f"({summary['episodes_past_a_joint_limit_before_contact']} before a first contact), "
             f"{summary['sweep_seconds']:.0f} s -> {out}"]
    lines += _describe_task(summary["task"], "  ")
    if "without_avoidance" in summary:
        s = summary["without_avoidance"]
        lines.append(f"  without avoidance: {s['collisions']} collisions, min clearance {s['min_clearance']:.4f} m")
    lines += _describe_certification(summary.get("certification"))
    for video in summary.get("videos", []):
        lines.append(f"  video of episode {video['episode']} (min clearance {video['min_clearance']:.4f} m) -> "
                     f"{Path(out) / video['video']}")
    return "\n".join(lines)


def _describe_task(task: dict, indent: str) -> list[str]:
    """The task beside the safety: the collision-free episodes' median on-path share and RMS error."""
    from armsim.sim.stress.metrics import ON_PATH

    if not task["collision_free_episodes"]:
        return []
    return [f"{indent}task over the {task['collision_free_episodes']} collision-free episodes: median "
            f"{100 * task['on_path_fraction_median']:.1f}% of the time within {1000 * ON_PATH:g} mm of the path, "
            f"median RMS error {1000 * task['rms_tracking_error_median']:.1f} mm"]


def _describe_certification(certification: dict | None) -> list[str]:
    """The certified safety figure's lines: with avoidance, and without it (``--baseline``)."""
    from armsim.sim.stress.certify import describe_bounds

    if not certification:
        return []
    lines = [f"  certified with avoidance: {describe_bounds(certification)}"]
    if "without_avoidance" in certification:
        lines.append(f"  certified without avoidance: {describe_bounds(certification['without_avoidance'])}")
    return lines


def describe_sweep(summary: dict, out) -> str:
    lines = [f"stress: {summary['rows']} rows ({summary['errors']} errors, {summary['nonfinite_episodes']} with "
             f"NaN) -> {out}"]
    for key in ("with_avoidance", "without_avoidance"):
        if key in summary:
            s = summary[key]
            lines.append(f"  {key.replace('_', ' ')}: {s['collisions']}/{s['episodes']} collisions, "
                         f"{s['intrusions_over_2mm']} intrusions > 2 mm, min clearance {s['min_clearance']:.4f} m")
            strata = "; ".join(f"{name} {r['collisions']}/{r['episodes']}" for name, r in s["by_stratum"].items())
            causes = ", ".join(f"{cause} {count}" for cause, count in
                               sorted(s["collision_causes"].items(), key=lambda item: -item[1]))
            lines.append(f"    by stratum: {strata}; before first contact: min clearance "
                         f"{s['pre_contact_min_clearance']:.4f} m, {s['pre_contact_limit_crossings']} limit crossings")
            if causes:
                lines.append(f"    causes: {causes}")
            lines += _describe_task(s["task"], "    ")
    lines += _describe_certification(summary.get("certification"))
    if summary.get("episode_steps_per_second_per_core"):
        lines.append(f"  {summary['episodes_run_now']} episodes in {summary['sweep_seconds']:.1f} s: "
                     f"{summary['episode_steps_per_second_per_core']:.0f} episode-steps/s per core")
    return "\n".join(lines)


COMMANDS = {"show": cmd_show, "run": cmd_run, "render": cmd_render, "compare": cmd_compare, "reproduce": cmd_reproduce,
            "stress": cmd_stress, "bench": cmd_bench}


def main(argv=None) -> int:
    from armsim.sim.interrupts import exit_status, terminate_like_interrupt, was_terminated

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, already printed) or --help: its status, as main's
        return exc.code if isinstance(exc.code, int) else 2
    terminate_like_interrupt()  # SIGTERM ends a command as Ctrl-C does: finished work kept, no partial file
    try:
        if args.command == "list":
            return cmd_list()
        # MuJoCo reads MUJOCO_GL when it is imported and refuses unknown values: check it first (default egl).
        from armsim.sim.render.gl import check_gl_environment

        check_gl_environment()
        status = COMMANDS[args.command](args)
        if was_terminated():  # a SIGTERM whose exception Python dropped (raised inside a callback): still honoured
            print("armsim: terminated", file=sys.stderr)
            return exit_status()
        return status
    except ArmSimError as exc:
        for line in str(exc).splitlines() or [""]:  # a scenario file's problems: one line each
            print(f"armsim: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        status = exit_status(exc)
        print(f"armsim: {'terminated' if status != 130 else 'interrupted'}", file=sys.stderr)
        return status
    except Exception:
        # SIGTERM that arrived inside a C callback (numba, MuJoCo) surfaces as another exception (SystemError);
        # the clean-up paths ran all the same.
        if was_terminated():
            print("armsim: terminated", file=sys.stderr)
            return exit_status()
        raise


if __name__ == "__main__":
    sys.exit(main())
