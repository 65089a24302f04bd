"""Every portable scenario on one arm, in MuJoCo physics, with the any-arm issue's criteria as a table.

    python scripts/arm_scenarios.py --out DIR [--model ARM.xml --ee NAME] [--solver qp|rnn] [--videos]
    python scripts/arm_scenarios.py --out DIR --foreign     # the foreign-style arm of tests/test_foreign_arm.py

Each scenario gets a run folder ``DIR/NAME`` (log.npz, summary.json, figure.png, with --videos video.mp4); the
table is printed and written to ``DIR/table.md``. The criteria checked (exit status 1 if one fails): clearance at
least ``d - 2 mm``, 0 contact steps, 0 steps past a joint limit, MuJoCo's distance of the controller's nearest pair
within 1e-9 m of the controller's. The tip error after 1 s is printed beside them (its 5 mm bound holds where no
obstacle blocks the path).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # tests/ (the foreign-style arm)


def add_arm_options(parser: argparse.ArgumentParser) -> None:
    """``--model``, ``--ee`` and ``--foreign``: the arm a script runs on (see :func:`chosen_arm`)."""
    parser.add_argument("--model", help="the arm's MJCF (default: models/seven_dof_arm/scene.xml)")
    parser.add_argument("--ee", help="its end effector (site or body)")
    parser.add_argument("--foreign", action="store_true", help="the foreign-style arm of the tests")


def chosen_arm(args, folder: Path):
    """``(model, ee)`` of :func:`add_arm_options`' options: the foreign-style arm (its MJCF written into
    ``folder``), ``--model`` with ``--ee``, or the seven-joint arm; None, after one line on stderr, if ``--model``
    or ``--ee`` comes alone."""
    from armsim.sim.portable import DEFAULT_ARM

    if args.foreign:
        from tests.test_foreign_arm import FOREIGN

        model = folder / "foreign_arm.xml"
        model.write_text(FOREIGN)
        return model, "tool_center"
    if args.model and args.ee:
        return Path(args.model), args.ee
    if args.model or args.ee:
        print("error: --model and --ee go together", file=sys.stderr)
        return None
    return DEFAULT_ARM


def main(argv=None) -> int:
    from armsim.controller.errors import ArmSimError
    from armsim.sim.portable import PORTABLE, run_portable

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for the run folders and table.md")
    add_arm_options(parser)
    parser.add_argument("--solver", choices=("qp", "rnn"), default="qp")
    parser.add_argument("--videos", action="store_true", help="an MP4 in every run folder")
    parser.add_argument("--only", nargs="+", choices=tuple(PORTABLE), help="these scenarios only")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    arm = chosen_arm(args, out)
    if arm is None:
        return 2
    model, ee = arm
    rows = ["| scenario | clearance (d = 0.05 m) | contact steps | steps past a limit | tip error after 1 s | "
            "MuJoCo vs controller | servo error | real time |", "|---|---|---|---|---|---|---|---|"]
    failed = []
    for name in args.only or PORTABLE:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                s = run_portable(name, model, ee, out / name, solver=args.solver, force=True,
                                 video=out / name / "video.mp4" if args.videos else None)
        except ArmSimError as exc:
            print(f"{name}: {exc}", file=sys.stderr)
            failed.append(name)
            continue
        ok = (s["min_distance"] >= s["safety_distance"] - 2e-3 and s["contact_steps"] == 0
              and s["joint_limit_violations"] == 0 and s["max_distance_disagreement"] <= 1e-9)
        failed += [] if ok else [name]
        row = (f"| {name} | {s['min_distance']:.4f} m | {s['contact_steps']} | {s['joint_limit_violations']} | "
               f"{1000 * s['max_tracking_error_after_1s']:.2f} mm | {s['max_distance_disagreement']:.1e} m | "
               f"{s['max_servo_error']:.1e} rad | {s['real_time_factor']:.2f}x |")
        rows.append(row)
        print(row, flush=True)
    table = "\n".join([f"{model} ({ee}), physics, {args.solver}", "", *rows, ""])
    (out / "table.md").write_text(table)
    print(f"-> {out / 'table.md'}" + (f"; criteria not met: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
