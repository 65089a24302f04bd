"""The project's measured figures, in one place: each table is measured by one command on one machine and stored
with its stamp (commit, date, CPU model and flags, numpy's SIMD paths, package versions) in ``docs/results/``;
``docs/results.md`` and README's results block are written from what is stored, never by hand.

``python scripts/results.py --measure TABLE ...`` measures tables (each replaces its stored record, or with
``--add`` adds rows to a record of the same commit and machine); ``python scripts/results.py`` alone rewrites the
page and the README block from the stored records. A table never mixes machines or commits: adding rows measured
elsewhere is refused.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

from armsim.controller.errors import ArmSimError
from armsim.controller.params import DEFAULT_CONTROLLER

ROOT = Path(__file__).resolve().parent.parent
RESULTS_DIR = ROOT / "docs" / "results"
PAGE = ROOT / "docs" / "results.md"
README = ROOT / "README.md"
BLOCK_START = "<!-- results: written by `python scripts/results.py` from docs/results/; do not edit -->"
BLOCK_END = "<!-- results: end -->"
GUIDE = ROOT / "docs" / "guide.md"
COMMANDS_START = "<!-- commands: written by `python scripts/results.py` from the argument parser; do not edit -->"
COMMANDS_END = "<!-- commands: end -->"
#: The width the command reference is wrapped to (argparse reads it from COLUMNS).
HELP_WIDTH = 100
#: The packages whose versions a stamp names.
PACKAGES = ("numpy", "numba", "mujoco", "qpsolvers", "daqp", "osqp", "scipy")
#: The CPU flags a stamp names (the ones numpy's and numba's kernels choose between).
CPU_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni")


class ResultsError(ArmSimError):
    """A results table that cannot be measured, stored or written as asked."""


def machine() -> dict:
    """What a figure depends on besides the code: the CPU (model, cores, flags), numpy's SIMD paths, Python and the
    packages' versions."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
    except OSError:
        pass
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    simd = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"cpu": model, "cores": os.cpu_count(), "cpu_flags": [f for f in CPU_FLAGS if f in flags],
            "numpy_simd_baseline": list(__cpu_baseline__), "numpy_simd_dispatched": simd,
            "python": platform.python_version(), "packages": versions}


#: What a measurement measures: a change elsewhere (the pages this module writes) leaves the commit's code as it is.
CODE = ("controller", "sim", "models", "scripts", "pyproject.toml")


def commit() -> str:
    """The checkout's commit, with ``+changes`` when its code (:data:`CODE`) differs from it (or ``unknown``)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *CODE], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+changes" if dirty else "")


def stamp() -> dict:
    return {"commit": commit(), "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": machine()}


# ------------------------------------------------------------------------------------------------- the tables

@dataclass(frozen=True)
class Table:
    """One table of the page: its title, the command that measures it, what it measures (``measure(options) ->
    rows``), and its markdown (``lines(rows) -> list[str]``)."""

    name: str
    title: str
    command: str
    measure: object
    lines: object


def _bench(options: dict) -> list[dict]:
    from armsim.sim.bench import arm_bench, run_bench  # here: writing the pages loads no MuJoCo

    rows = [{"controller": "default", **row} for row in run_bench(duration=15.0, modes=("kinematic", "physics"),
                                                                   video=True)]
    # run_bench has measured the seven-joint arm with the default controller (and its preparation): the others
    for controller in (c for c in ("reactive", "predictive", "refuge") if c != DEFAULT_CONTROLLER):
        rows += [{"controller": controller, **row} for row in arm_bench(controller=controller)
                 if row["what"] != "arm_preparation_seconds"]
    # what the arm's own pairs cost: the same arm and scenario with ten of its link pairs as barriers too
    # and what far scene geoms cost (the broadphase leaves most of their pairs out)
    for scene in (OWN_PAIRS_SCENE, CLUTTER_SCENE):
        rows += [{"controller": "reactive", "scene": scene, **row}
                 for row in arm_bench(model=str(ROOT / scene), ee="ee", controller="reactive")
                 if row["what"] != "arm_preparation_seconds"]
    return rows


#: The seven-joint arm's scene with its own link pairs as barriers (ten ``<pair>``), for the bench's cost of them.
OWN_PAIRS_SCENE = "models/seven_dof_arm/self_collision.xml"
#: The seven-joint arm among 40 far static geoms (280 scene pairs that never come near it).
CLUTTER_SCENE = "models/seven_dof_arm/clutter.xml"
SCENE_ROWS = {OWN_PAIRS_SCENE: "with 10 own pairs", CLUTTER_SCENE: "among 40 far scene geoms"}


def _bench_lines(rows: list[dict]) -> list[str]:
    lines = ["| figure | controller | solver | value |", "|---|---|---|---|"]
    for r in rows:
        what = r["what"]
        if r.get("controller") == "default":  # the bench's own rows: the paper arm's default controller
            r = {**r, "controller": f"{DEFAULT_CONTROLLER} (the default)"}
        if what == "step_cost":
            lines.append(f"| controller step on circle-dynamic | default | {r['solver']} | {r['us_per_step']:.1f} us |")
        elif what in ("real_time_factor", "five_obstacle_real_time_factor"):
            scene = "circle-dynamic" if what == "real_time_factor" else "five-obstacle stress episodes"
            lines.append(f"| {r['mode']} {scene}, paper arm | default | {r['solver']} | {r['factor']:.1f}x real time |")
        elif what == "seven_joint_real_time_factor":
            lines.append(f"| {r['mode']} mixed-obstacles, seven-joint arm | {r['controller']} | {r['solver']} | "
                         f"{r['factor']:.2f}x real time |")
        elif what == "arm_real_time_factor":
            what_scene = SCENE_ROWS.get(r.get("scene"), "in its own scene")
            lines.append(f"| {r['mode']} mixed-obstacles, seven-joint arm {what_scene} (`{r.get('scene')}`) | "
                         f"{r['controller']} | {r['solver']} | {r['factor']:.2f}x real time |")
        elif what == "arm_preparation_seconds":
            lines.append(f"| seven-joint arm prepared (model, servos, layout, hulls) | | | {r['seconds']:.3f} s |")
        elif what == "video":
            lines.append(f"| video 640x480, render + draw + encode | | | {r['ms_per_frame']:.2f} ms/frame "
                         f"(GL {r['gl_ms_per_frame']:.2f}) |")
    return lines


def _reproduce(options: dict) -> list[dict]:
    from armsim.sim.reproduce import reproduce  # here: writing the pages loads no MuJoCo

    with tempfile.TemporaryDirectory() as tmp:
        report = reproduce(Path(tmp) / "reproduce", videos="none", progress=False)
    rows = []
    for network, table in report["paper_table_2"].items():
        for label, values in table.items():
            if isinstance(values, dict) and "max_point_deviation" in values:
                rows.append({"network": network, "case": label, "max_point_deviation": values["max_point_deviation"],
                             "max_distance_deviation": values["max_distance_deviation"]})
    rows.append({"runs": report["run_count"], "seconds": report["total_seconds"]})
    return rows


def _reproduce_lines(rows: list[dict]) -> list[str]:
    lines = ["| network | circle-dynamic | largest point deviation from the paper's Table 2 | largest distance "
             "deviation |", "|---|---|---|---|"]
    for r in rows:
        if "network" in r:
            lines.append(f"| {r['network']} | {r['case']} | {1e3 * r['max_point_deviation']:.1f} mm | "
                         f"{1e3 * r['max_distance_deviation']:.1f} mm |")
    total = [r for r in rows if "runs" in r]
    if total:
        lines += ["", f"All {total[0]['runs']} runs (physics, no videos) took {total[0]['seconds']:.1f} s."]
    return lines


def _sweep_row(summary: dict, **labels) -> dict:
    bounds = summary.get("certification") or {}
    side = summary.get("with_avoidance", summary)  # an MJCF arm's sweep keeps its counts at the top
    task = summary.get("task") or side.get("task") or {}
    c = bounds.get("collision_episodes", {})
    return {**labels, "episodes": side["episodes"], "collisions": side["collisions"],
            "avoidable": c.get("avoidable"), "undetermined": c.get("undetermined"),
            "unavoidable": c.get("unavoidable"), "lower": bounds.get("collision_rate_lower_bound"),
            "upper": bounds.get("collision_rate_upper_bound"),
            "on_path": task.get("on_path_fraction_median"), "rms": task.get("rms_tracking_error_median"),
            "seconds": summary["sweep_seconds"]}


def _certified_sweeps(options: dict, run) -> list[dict]:
    """A row per seed, controller and solver of ``options``, each ``run(out, seed, controller, solver, force) ->
    summary`` into a folder of its own; the first sweep of a seed certifies its episodes, the others start from a
    copy of its certificate file (a certificate is the episode's, whatever ran it)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in options["seeds"]:
            first = None
            for controller in options["controllers"]:
                for solver in options["solvers"]:
                    out = Path(tmp) / f"s{seed}-{controller}-{solver}"
                    if first is not None:
                        out.mkdir()
                        shutil.copy(first / "certificates.json", out / "certificates.json")
                    summary = run(out, seed, controller, solver, first is not None)
                    first = first or out
                    rows.append(_sweep_row(summary, seed=seed, controller=controller, solver=solver))
    return rows


def _paper_sweeps(options: dict, slow: bool = False) -> list[dict]:
    """Certified sweeps of the paper's arm (:func:`_certified_sweeps`): the default episodes, or one slow obstacle."""
    from armsim.sim.stress import SweepOptions, stress  # here: writing the pages loads no MuJoCo
    from armsim.sim.stress.episodes import StressConfig

    config = StressConfig(obstacles=(1, 1), speed=(0.01, 0.05)) if slow else StressConfig()

    def run(out, seed, controller, solver, force):
        kind, backend = ("qp", "daqp") if solver == "qp" else (solver, "daqp")
        return stress(out, SweepOptions(episodes=options["episodes"], seed=seed, workers=options["workers"],
                                        solver=kind, qp_solver=backend, controller=controller, videos=0,
                                        certify=True, config=config), progress=True, force=force)

    return _certified_sweeps(options, run)


def _arm_sweeps(options: dict) -> list[dict]:
    """Certified sweeps of the seven-joint arm (``armsim stress --model models/seven_dof_arm/scene.xml --ee ee``,
    :func:`_certified_sweeps`)."""
    from armsim.sim.portable import DEFAULT_ARM  # here: writing the pages loads no MuJoCo
    from armsim.sim.stress.any_arm import arm_sweep

    def run(out, seed, controller, solver, force):
        return arm_sweep(out, str(DEFAULT_ARM[0]), DEFAULT_ARM[1], options["episodes"], seed, options["workers"],
                         solver, "daqp" if solver == "qp" else None, controller=controller, certify=True,
                         force=force, progress=True)

    return _certified_sweeps(options, run)


def _arm_table_sweeps(options: dict) -> list[dict]:
    """Certified sweeps of the seven-joint arm over a table, as ``armsim stress --model models/seven_dof_arm/scene.xml
    --ee ee --table --obstacles 3 5 --speed 0.1 0.3`` runs them (15 s episodes, every motion kind):
    :func:`_certified_sweeps`."""
    from armsim.sim.portable import DEFAULT_ARM  # here: writing the pages loads no MuJoCo
    from armsim.sim.stress.any_arm import ARM_MOTIONS, arm_sweep

    def run(out, seed, controller, solver, force):
        return arm_sweep(out, str(DEFAULT_ARM[0]), DEFAULT_ARM[1], options["episodes"], seed, options["workers"],
                         solver, "daqp" if solver == "qp" else None, duration=15.0, controller=controller,
                         certify=True, force=force, progress=True, motions=ARM_MOTIONS, obstacles=(3, 5),
                         speed=(0.1, 0.3), table=True)

    return _certified_sweeps(options, run)


def _sweep_lines(rows: list[dict]) -> list[str]:
    lines = ["| controller | solver | seeds | collisions | avoidable / undetermined / unavoidable | collision rate, "
             "lower to upper bound (worst seed's upper) | on path, median | RMS error, median |",
             "|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["controller"], r["solver"]), []).append(r)
    for (controller, solver), group in groups.items():
        total = sum(r["collisions"] for r in group)
        episodes = sum(r["episodes"] for r in group)
        classes = [sum(r[k] or 0 for r in group) for k in ("avoidable", "undetermined", "unavoidable")]
        counted = episodes - classes[2]
        low, high = classes[0] / counted if counted else 0.0, (classes[0] + classes[1]) / counted if counted else 0.0
        worst = max((r["upper"] or 0.0) for r in group)
        on_path = np.median([r["on_path"] for r in group if r["on_path"] is not None] or [np.nan])
        rms = np.median([r["rms"] for r in group if r["rms"] is not None] or [np.nan])
        lines.append(f"| `{controller}` | {solver} | {', '.join(str(r['seed']) for r in group)} | {total} of "
                     f"{episodes} | {classes[0]} / {classes[1]} / {classes[2]} | {100 * low:.1f}% to "
                     f"{100 * high:.1f}% ({100 * worst:.1f}%) | {100 * on_path:.1f}% | {1e3 * rms:.0f} mm |")
    return lines


TABLES = {
    "sweeps": Table("sweeps", "Certified sweeps of the paper's arm: random dynamic obstacles (1 to 5, up to 0.2 m/s)",
                    "armsim stress --episodes 200 --seed S --certify --controller C [--solver qp] --out DIR",
                    _paper_sweeps, _sweep_lines),
    "slow": Table("slow", "One slow obstacle (0.01 to 0.05 m/s), the paper's arm",
                  "armsim stress --episodes 200 --seed S --certify --obstacles 1 1 --speed 0.01 0.05 --out DIR",
                  lambda options: _paper_sweeps(options, slow=True), _sweep_lines),
    "arm-sweeps": Table("arm-sweeps", "Certified sweeps of the seven-joint arm: 1 to 3 obstacles of every shape, "
                        "0.02 to 0.1 m/s, 8 s", "armsim stress --model models/seven_dof_arm/scene.xml --ee ee "
                        "--episodes N --seed S --certify --controller C [--solver qp] --out DIR",
                        _arm_sweeps, _sweep_lines),
    "arm-table": Table("arm-table", "Certified sweeps of the seven-joint arm over a table: 3 to 5 obstacles of every "
                       "shape, 0.1 to 0.3 m/s, 15 s", "armsim stress --model models/seven_dof_arm/scene.xml --ee ee "
                       "--table --obstacles 3 5 --speed 0.1 0.3 --episodes 200 --seed S --certify --controller C "
                       "[--solver qp] --out DIR", _arm_table_sweeps, _sweep_lines),
    "bench": Table("bench", "Speed (one core per run)",
                   "armsim bench --modes kinematic physics; armsim bench --controller C (seven-joint arm rows)",
                   _bench, _bench_lines),
    "reproduce": Table("reproduce", "The paper's Table 2 (circle-dynamic, physics)",
                       "armsim reproduce --out DIR --videos none", _reproduce, _reproduce_lines),
}
#: The tables README's results block shows (no timings: those stay on the results page).
README_TABLES = ("sweeps", "slow", "arm-sweeps")


# ------------------------------------------------------------------------------------------ records and pages

def record_path(name: str, folder: Path = RESULTS_DIR) -> Path:
    return folder / f"{name}.json"


def load_records(folder: Path = RESULTS_DIR) -> dict[str, dict]:
    records = {}
    for name in TABLES:
        path = record_path(name, folder)
        if path.is_file():
            records[name] = json.loads(path.read_text())
    return records


def store(name: str, rows: list[dict], add: bool = False, folder: Path = RESULTS_DIR, now: dict | None = None) -> dict:
    """Store ``rows`` as table ``name``'s record, stamped now; with ``add``, after the stored rows, which must come
    from the same commit and machine."""
    now = now or stamp()
    path = record_path(name, folder)
    if add and path.is_file():
        old = json.loads(path.read_text())
        if old["stamp"]["commit"] != now["commit"] or old["stamp"]["machine"] != now["machine"]:
            was = old["stamp"]
            raise ResultsError(f"{path}: measured at commit {was['commit']} on {was['machine']['cpu']}; this is "
                               f"{now['commit']} on {now['machine']['cpu']}: a table does not mix machines or "
                               f"commits; measure it again without --add")
        rows = old["rows"] + rows
        now = {**now, "date": old["stamp"]["date"] + " to " + now["date"]}
    record = {"table": name, "command": TABLES[name].command, "stamp": now, "rows": rows}
    folder.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(record, indent=1) + "\n")
    temporary.replace(path)
    return record


def _stamp_line(s: dict) -> str:
    m = s["machine"]
    packages = ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v)
    return (f"commit `{s['commit']}`, {s['date']}; {m['cpu']} ({m['cores']} cores; flags {' '.join(m['cpu_flags'])}); "
            f"numpy SIMD {' '.join(m['numpy_simd_dispatched']) or 'baseline only'}; Python {m['python']}, {packages}")


def table_markdown(record: dict, heading: str = "##") -> list[str]:
    table = TABLES[record["table"]]
    return [f"{heading} {table.title}", "", f"Measured: {_stamp_line(record['stamp'])}.", "",
            f"Command: `{record['command']}`.", "", *table.lines(record["rows"]), ""]


def page(records: dict[str, dict]) -> str:
    lines = ["# Results", "",
             "Every figure the project states, each table with the commit, machine and command that measured it. "
             "This page is written by `python scripts/results.py` from `docs/results/*.json`; do not edit it. "
             "Timings from different tables are from different runs: compare figures only within one table.", ""]
    for name in TABLES:
        if name in records:
            lines += table_markdown(records[name])
        else:
            lines += [f"## {TABLES[name].title}", "",
                      f"Not measured yet: `python scripts/results.py --measure {name}`.", ""]
    return "\n".join(lines)


def readme_block(records: dict[str, dict]) -> str:
    lines = [BLOCK_START, ""]
    for name in README_TABLES:
        if name in records:
            record = records[name]
            lines += [f"**{TABLES[name].title}** (commit `{record['stamp']['commit']}`, "
                      f"[docs/results.md](docs/results.md)):", "", *TABLES[name].lines(record["rows"]), ""]
        else:
            lines += [f"**{TABLES[name].title}**: not measured yet.", ""]
    lines.append(BLOCK_END)
    return "\n".join(lines)


def with_block(text: str, block: str, start_mark: str = BLOCK_START, end_mark: str = BLOCK_END) -> str:
    """``text`` with its block between ``start_mark`` and ``end_mark`` replaced by ``block`` (marks included)."""
    start, end = text.find(start_mark), text.find(end_mark)
    if start < 0 or end < start:
        raise ResultsError(f"no generated block ({start_mark!r} ... {end_mark!r})")
    return text[:start] + block + text[end + len(end_mark):]


def command_reference() -> str:
    """Every command's ``--help``, as the argument parser prints it at :data:`HELP_WIDTH` columns."""
    import argparse

    from armsim.sim.cli import build_parser  # the command line's parser (it loads no MuJoCo)

    columns = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(HELP_WIDTH)
    try:
        parser = build_parser()
        commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
        parts = [COMMANDS_START, ""]
        for name, sub in commands.items():
            parts += [f"### `armsim {name}`", "", "```", sub.format_help().rstrip(), "```", ""]
    finally:
        if columns is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = columns
    parts.append(COMMANDS_END)
    return "\n".join(parts)


def write_pages(folder: Path = RESULTS_DIR, page_path: Path = PAGE, readme: Path = README,
                guide: Path = GUIDE) -> None:
    """The results page and README's block from the stored records, and the guide's command reference."""
    records = load_records(folder)
    page_path.write_text(page(records))
    readme.write_text(with_block(readme.read_text(), readme_block(records)))
    guide.write_text(with_block(guide.read_text(), command_reference(), COMMANDS_START, COMMANDS_END))


def measure(names, options: dict, add: bool = False) -> None:
    for name in names:
        if name not in TABLES:
            raise ResultsError(f"unknown table {name!r}; tables: {', '.join(TABLES)}")
    for name in names:
        print(f"== measuring {name}: {TABLES[name].command}", flush=True)
        now = stamp()  # the code measured is the code at the start
        store(name, TABLES[name].measure(options), add=add, now=now)


STILL = ROOT / "docs" / "images" / "compare_circle_dynamic.png"
#: The time of README's still [s]: the sphere beside the arm, the ghost through it.
STILL_TIME = 9.0


def write_still(path: Path = STILL) -> Path:
    """README's picture: one frame of ``armsim compare circle-dynamic`` (the run with avoidance, and without it as
    a ghost) at :data:`STILL_TIME`, as a PNG."""
    import imageio.v3 as iio

    from armsim.sim.cli import main as armsim  # here: writing the pages loads no MuJoCo

    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "compare.mp4"
        if armsim(["compare", "circle-dynamic", "--video", str(video), "--quiet"]) != 0:
            raise ResultsError("armsim compare circle-dynamic failed")
        frames = iio.imread(video)
        fps = 30.0
        frame = frames[min(len(frames) - 1, int(round(STILL_TIME * fps)))]
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, frame)
    return path


def main(argv=None) -> int:
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python scripts/results.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--measure", nargs="+", default=[], metavar="TABLE",
                        help=f"measure these tables first ({', '.join(TABLES)}); then write the page and README")
    parser.add_argument("--still", action="store_true", help=f"write README's picture ({STILL.relative_to(ROOT)})")
    parser.add_argument("--add", action="store_true", help="add the rows to the stored table (same commit, machine)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--controllers", nargs="+", default=["refuge", "reactive", "predictive", "paper"])
    parser.add_argument("--solvers", nargs="+", default=["rnn", "qp"], choices=("rnn", "qp"))
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    try:
        if args.still:
            print(f"wrote {write_still().relative_to(ROOT)}")
        measure(args.measure, {"seeds": args.seeds, "controllers": args.controllers, "solvers": args.solvers,
                               "episodes": args.episodes, "workers": args.workers}, add=args.add)
        write_pages()
    except ArmSimError as error:
        print(f"results: {error}", file=sys.stderr)
        return 2
    print(f"wrote {PAGE.relative_to(ROOT)}, README's results block and the guide's command reference")
    return 0
