"""A sweep: its options, its folder (new, resumed or forced), and the run of its episodes."""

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
from armsim.sim.stress.runner import EpisodeTask
from armsim.sim.stress.store import RowWriter, drop_partial_line, read_rows, row_key, write_sorted


@dataclass
class SweepOptions:
    """``armsim stress`` options (see :func:`stress`)."""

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


def _prepare(out: Path, options: SweepOptions, resume: bool, force: bool) -> list[dict]:
    """Check or create the sweep folder; the rows already there (``resume``)."""
    from armsim.sim.output import prepare_out_dir

    manifest_path = out / "stress.json"
    if resume:
        if not manifest_path.exists():
            raise StressError(f"--resume: {str(out)!r} holds no sweep (no stress.json)")
        previous = json.loads(manifest_path.read_text())
        mine = json.loads(json.dumps(options.manifest()))
        changed = [k for k in mine if previous.get(k) != mine[k]]
        if changed:
            raise StressError(f"--resume: the sweep in {str(out)!r} was run with other {', '.join(changed)}; "
                              f"resume it with the same options or use a new --out")
        csv_path = out / "episodes.csv"
        drop_partial_line(csv_path)
        return read_rows(csv_path)
    prepare_out_dir(out, force=force)
    if force:
        for name in ("episodes.csv", "summary.json"):
            (out / name).unlink(missing_ok=True)
    manifest_path.write_text(json.dumps(options.manifest(), indent=2) + "\n")
    return []


def stress(out_dir, options: SweepOptions, resume: bool = False, force: bool = False,
           progress: bool = True) -> dict:
    """Run (or finish) a sweep into ``out_dir``: ``episodes.csv``, ``summary.json``, figures, worst-K videos.

    Raises:
        StressInterruptedError: on Ctrl-C; every finished episode is on disk and ``resume=True`` finishes the rest.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    workers = options.workers or os.cpu_count() or 1
    if options.backend == "ray":  # refused before any file is written
        _import_ray()
        if options.address:
            _check_ray_address(options.address)
    done = _prepare(out, options, resume, force)
    done_keys = {row_key(row) for row in done}
    wanted = {task.key for task in options.tasks()}
    todo = [task for task in options.tasks() if task.key not in done_keys]
    rows = [row for row in done if row_key(row) in wanted]
    total = len(options.tasks())
    start = time.perf_counter()
    writer = RowWriter(out / "episodes.csv")
    bar = tqdm(total=total, initial=total - len(todo), unit="episode", desc="stress", disable=not progress,
               smoothing=0.1)
    results = _local_results(todo, workers) if options.backend == "local" else _ray_results(
        todo, workers, options.address)
    try:
        collect(results, writer.write, bar, rows, lambda kept: f"{kept} of {total} episodes kept in "
                                                               f"{out / 'episodes.csv'}")
    finally:
        writer.close()
        bar.close()
    sweep_seconds = time.perf_counter() - start
    write_sorted(out / "episodes.csv", rows)
    rows = read_rows(out / "episodes.csv")
    if options.certify:
        from armsim.sim.stress.certify import certify_rows

        try:
            rows = certify_rows(rows, out, options.seed, options.config, workers, progress=progress)
        except BaseException as exc:
            if not (isinstance(exc, KeyboardInterrupt) or was_terminated()):
                raise
            raise StressInterruptedError(f"interrupted while certifying: the certificates so far are kept in "
                                         f"{out / 'certificates.json'}; run again with --resume --certify") from None
        write_sorted(out / "episodes.csv", rows)
    summary = summarize_sweep(rows, options, sweep_seconds, workers, ran=len(todo))
    from armsim.sim.stress.certify import certification_figure, certification_summary, contact_distance

    summary["figures"] = sweep_figures(rows, out / "figures", options.config.safety_distance,
                                       contact_distance(options.config))
    if options.certify:
        summary["certification"] = certification_summary(rows)
        if summary["certification"]:
            figure = certification_figure(summary["certification"], out / "figures" / "certification.png")
            summary["figures"]["certification"] = str(Path(figure).relative_to(out))
    summary["videos"] = worst_videos(rows, options, out / "videos", progress=progress)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
