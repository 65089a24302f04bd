"""A sweep: its folder (new, resumed or forced), the run of its episodes, its certification and report; one
:func:`run_sweep` for every arm family, each a :class:`Sweep` (the paper's arm: :class:`SweepOptions`; any MJCF
arm: :class:`~sim.stress.any_arm.ArmSweep`)."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from armsim.controller.params import CONTROLLERS, DEFAULT_CONTROLLER
from armsim.controller.solvers import DEFAULT_QP_SOLVER
from armsim.sim.interrupts import was_terminated
from armsim.sim.output import prepare_out_dir
from armsim.sim.stress.certify import certification_figure, certification_summary, certify_rows, contact_distance
from armsim.sim.stress.episodes import StressConfig
from armsim.sim.stress.errors import StressError, StressInterruptedError
from armsim.sim.stress.executors import (
    BACKENDS,
    _check_ray_address,
    _import_ray,
    _local_results,
    _ray_results,
    collect,
)
from armsim.sim.stress.report import summarize_sweep, sweep_figures, worst_videos
from armsim.sim.stress.runner import EpisodeTask, run_episode
from armsim.sim.stress.store import COLUMNS, RowWriter, drop_partial_line, read_rows, row_key, write_sorted


class Sweep:
    """What :func:`run_sweep` needs of one family of episodes: its options (``episodes``, ``seed``, ``workers``,
    ``backend``, ``address``, ``videos``, ``controller``, ``certify``), the ``columns`` of its ``episodes.csv``,
    the picklable ``run(task) -> row`` its workers call, and the methods below."""

    label = "stress"
    columns = COLUMNS
    run = staticmethod(run_episode)

    def check(self) -> None:
        """The options every sweep has, checked (a bad one is refused in one line)."""
        if int(self.episodes) != self.episodes or self.episodes < 1:
            raise StressError(f"--episodes {self.episodes} must be a whole number >= 1")
        if self.backend not in BACKENDS:
            raise StressError(f"--backend {self.backend!r}; allowed: {', '.join(BACKENDS)}")
        if self.workers is not None and self.workers < 1:
            raise StressError(f"--workers {self.workers} must be >= 1")
        if self.videos < 0:
            raise StressError(f"--videos {self.videos} must be >= 0")
        if self.address and self.backend != "ray":
            raise StressError("--address is for --backend ray")
        if self.controller not in CONTROLLERS:
            raise StressError(f"--controller {self.controller!r}; allowed: {', '.join(CONTROLLERS)}")

    def manifest(self) -> dict:
        """What makes the sweep's rows what they are (``stress.json``; a resumed sweep must match it)."""
        raise NotImplementedError

    def tasks(self) -> list:
        """Every episode's task (each with a ``key``, ``(episode, avoidance)``)."""
        raise NotImplementedError

    def recorded(self, manifest: dict) -> dict:
        """A resumed sweep's ``stress.json`` as this version reads it (older sweeps left out some defaults)."""
        return manifest

    def read_rows(self, path: Path) -> list[dict]:
        """The complete rows of ``episodes.csv`` at ``path``."""
        return read_rows(path)

    def certify_rows(self, rows: list[dict], out: Path, workers: int, progress: bool) -> list[dict]:
        """``rows`` with every episode's class (``--certify``)."""
        raise NotImplementedError

    def report(self, rows: list[dict], out: Path, seconds: float, workers: int, ran: int, progress: bool) -> dict:
        """``summary.json``: the figures of ``rows`` (``ran`` episodes run now in ``seconds`` on ``workers``), with
        its figures and videos written into ``out``."""
        raise NotImplementedError


@dataclass
class SweepOptions(Sweep):
    """``armsim stress`` options on the paper's arm (see :func:`stress`)."""

    episodes: int
    seed: int = 0
    workers: int | None = None
    solver: str = "rnn"
    qp_solver: str = DEFAULT_QP_SOLVER
    mode: str = "physics"
    controller: str = DEFAULT_CONTROLLER
    backend: str = "local"
    address: str | None = None
    baseline: bool = False
    videos: int = 3
    certify: bool = False
    config: StressConfig = field(default_factory=StressConfig)

    def __post_init__(self):
        self.check()

    def manifest(self) -> dict:
        """What makes a sweep's rows what they are (a resumed sweep must match it)."""
        config = dataclasses.asdict(self.config)
        if not config["scenario"]:  # sweeps without a base scenario keep the manifest they always had
            del config["scenario"]
        return {"seed": self.seed, "solver": self.solver, "qp_solver": self.qp_solver, "mode": self.mode,
                "controller": self.controller, "baseline": self.baseline, "config": config}

    def tasks(self) -> list[EpisodeTask]:
        arms = (True, False) if self.baseline else (True,)
        return [EpisodeTask(self.seed, i, self.config, self.solver, self.qp_solver, avoidance, self.mode,
                            self.controller) for i in range(self.episodes) for avoidance in arms]

    def certify_rows(self, rows, out, workers, progress):

        return certify_rows(rows, out, self.seed, self.config, workers, progress=progress)

    def report(self, rows, out, seconds, workers, ran, progress):

        summary = summarize_sweep(rows, self, seconds, workers, ran=ran)
        summary["figures"] = sweep_figures(rows, out / "figures", self.config.safety_distance,
                                           contact_distance(self.config))
        if self.certify:
            summary["certification"] = certification_summary(rows)
            if summary["certification"]:
                figure = certification_figure(summary["certification"], out / "figures" / "certification.png")
                summary["figures"]["certification"] = str(Path(figure).relative_to(out))
        summary["videos"] = worst_videos(rows, self, out / "videos", progress=progress)
        return summary


def _prepare(out: Path, sweep: Sweep, resume: bool, force: bool) -> list[dict]:
    """Check or create the sweep folder; the rows already there (``resume``)."""

    manifest_path = out / "stress.json"
    if resume:
        if not manifest_path.is_file():
            raise StressError(f"--resume: {str(out)!r} holds no sweep (no stress.json)")
        previous = sweep.recorded(json.loads(manifest_path.read_text()))
        mine = json.loads(json.dumps(sweep.manifest()))
        changed = [k for k in dict.fromkeys([*mine, *previous]) if previous.get(k) != mine.get(k)]
        if changed:
            raise StressError(f"--resume: the sweep in {str(out)!r} was run with other {', '.join(changed)}; "
                              f"resume it with the same options or use a new --out")
        csv_path = out / "episodes.csv"
        drop_partial_line(csv_path)
        return sweep.read_rows(csv_path)
    prepare_out_dir(out, force=force)
    if force:
        for name in ("episodes.csv", "summary.json"):
            (out / name).unlink(missing_ok=True)
    manifest_path.write_text(json.dumps(sweep.manifest(), indent=2) + "\n")
    return []


def stress(out_dir, options: SweepOptions, resume: bool = False, force: bool = False,
           progress: bool = True) -> dict:
    """A sweep on the paper's arm (:func:`run_sweep`)."""
    return run_sweep(out_dir, options, resume=resume, force=force, progress=progress)


def run_sweep(out_dir, sweep: Sweep, resume: bool = False, force: bool = False, progress: bool = True) -> dict:
    """Run (or finish) ``sweep`` into ``out_dir``: ``episodes.csv`` (each row appended and synced as its episode
    finishes), then with ``certify`` every episode's class, then ``summary.json`` with the report's figures and
    videos.

    Raises:
        StressInterruptedError: on Ctrl-C or SIGTERM; every finished episode (and certificate) is on disk and
            ``resume=True`` finishes the rest.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    if sweep.backend == "ray":  # refused before any file is written
        _import_ray()
        if sweep.address:
            _check_ray_address(sweep.address)
    done = _prepare(out, sweep, resume, force)
    done_keys = {row_key(row) for row in done}
    every = sweep.tasks()
    wanted = {task.key for task in every}
    todo = [task for task in every if task.key not in done_keys]
    rows = [row for row in done if row_key(row) in wanted]
    workers = max(1, min(sweep.workers or os.cpu_count() or 1, max(1, len(todo))))
    start = time.perf_counter()
    csv_path = out / "episodes.csv"
    writer = RowWriter(csv_path, sweep.columns)
    bar = tqdm(total=len(every), initial=len(every) - len(todo), unit="episode", desc=sweep.label,
               disable=not progress, smoothing=0.1)
    results = (_local_results(todo, workers, sweep.run) if sweep.backend == "local"
               else _ray_results(todo, workers, sweep.address, sweep.run))
    try:
        collect(results, writer.write, bar, rows, lambda kept: f"{kept} of {len(every)} episodes kept in {csv_path}")
    finally:
        writer.close()
        bar.close()
    seconds = time.perf_counter() - start
    write_sorted(csv_path, rows, sweep.columns)
    rows = sweep.read_rows(csv_path)
    if sweep.certify:
        try:
            rows = sweep.certify_rows(rows, out, workers, progress)
        except BaseException as exc:
            if not (isinstance(exc, KeyboardInterrupt) or was_terminated()):
                raise
            raise StressInterruptedError(f"interrupted while certifying: the certificates so far are kept in "
                                         f"{out / 'certificates.json'}; run again with --resume --certify") from None
        write_sorted(csv_path, rows, sweep.columns)
    summary = sweep.report(rows, out, seconds, workers, len(todo), progress)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
