"""The sweep's report: summary.json figures (rates by speed and obstacle count, causes), figures, the worst
episodes' videos."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from armsim.sim import render  # its frame code loads on first use (render/__init__), when a video is written
from armsim.sim.figures import _pyplot, _save
from armsim.sim.output import save_run
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import RunOptions
from armsim.sim.stress.episodes import make_episode
from armsim.sim.stress.metrics import task_summary
from armsim.sim.stress.store import csv_flag as _flag


def _num(row: dict, key: str) -> float:
    value = row[key]
    return float(value) if value not in ("", None) else math.nan


SPEED_BINS = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, math.inf)


def _rates(rows: list[dict]) -> dict:
    n = len(rows)
    collisions = sum(_flag(r, "collision") for r in rows)
    intrusions = sum(_num(r, "intrusion") > 0.002 for r in rows)
    return {"episodes": n, "collisions": collisions, "collision_rate": collisions / n if n else None,
            "intrusions_over_2mm": intrusions, "intrusion_rate": intrusions / n if n else None}


def _spread(values: list[float]) -> dict:
    """How many of ``values`` are positive, and their median and largest (the "since when" columns [s])."""
    positive = np.array([v for v in values if v > 0])
    return {"episodes": int(positive.size), "median_s": float(np.median(positive)) if positive.size else None,
            "max_s": float(positive.max()) if positive.size else None}


def summarize_sweep(rows: list[dict], options, seconds: float, workers: int, ran: int) -> dict:
    # ``options``: the sweep's :class:`~sim.stress.sweep.SweepOptions` (not imported: the sweep imports this)
    """The sweep's ``summary.json``: rates overall, by fastest speed and by obstacle count, with and without
    avoidance; failures; throughput."""
    good = [r for r in rows if not r["error"]]
    summary = {"options": {**options.manifest(), "episodes": options.episodes, "backend": options.backend,
                           "workers": workers}, "rows": len(rows), "errors": len(rows) - len(good),
               "nonfinite_episodes": sum(_flag(r, "nonfinite") for r in good)}
    for avoidance in (True, False):
        arm = [r for r in good if _flag(r, "avoidance") == avoidance]
        if not arm:
            continue
        by_speed = {}
        for lo, hi in zip(SPEED_BINS[:-1], SPEED_BINS[1:], strict=True):
            chosen = [r for r in arm if lo <= _num(r, "max_speed") < hi]
            if chosen:
                by_speed[f"{lo:g}-{hi:g}"] = _rates(chosen)
        counts = sorted({int(r["n_obstacles"]) for r in arm})
        causes: dict[str, int] = {}
        for r in arm:
            if _flag(r, "collision"):
                causes[r["collision_cause"]] = causes.get(r["collision_cause"], 0) + 1
        clearance = np.array([_num(r, "min_clearance") for r in arm])
        collided = [r for r in arm if _flag(r, "collision")]
        pre = np.array([_num(r, "pre_contact_min_clearance") for r in arm])
        summary["with_avoidance" if avoidance else "without_avoidance"] = {
            **_rates(arm), "by_max_speed": by_speed,
            "by_obstacle_count": {str(c): _rates([r for r in arm if int(r["n_obstacles"]) == c]) for c in counts},
            "by_stratum": {name: _rates(chosen) for name in ("nominal", "hard")
                           if (chosen := [r for r in arm if r.get("stratum") == name])},
            "collision_causes": causes,
            # Up to the first contact: what the controller did before the obstacle drove the arm.
            "pre_contact_min_clearance": float(np.nanmin(pre)) if pre.size else None,
            "pre_contact_intrusions_over_2mm": int(sum(_num(r, "pre_contact_intrusion") > 0.002 for r in arm)),
            "pre_contact_limit_crossings": int(sum(_num(r, "pre_contact_joint_limit_margin") < 0 for r in arm)),
            "collisions_with_a_joint_at_its_limit": int(sum(bool(r["joints_at_limit"]) for r in collided)),
            "infeasible_before_contact": _spread([_num(r, "infeasible_since") for r in collided]),
            "saturated_before_contact": _spread([_num(r, "saturated_since") for r in collided]),
            "min_clearance": float(clearance.min()), "median_min_clearance": float(np.median(clearance)),
            "max_tracking_error_median": float(np.median([_num(r, "max_tracking_error") for r in arm])),
            "task": task_summary(arm),
            "relaxed_steps": int(sum(int(r["relaxed_steps"]) for r in arm)),
            "infeasible_steps": int(sum(int(r["infeasible_steps"]) for r in arm)),
            "solver_failures": int(sum(int(r["solver_failures"]) for r in arm)),
        }
    steps = sum(int(round(options.config.duration / 1e-3)) + 1 for _ in range(ran))
    summary["sweep_seconds"] = seconds
    summary["episodes_run_now"] = ran
    summary["episode_steps_per_second_per_core"] = steps / seconds / workers if seconds > 0 and ran else None
    return summary


def sweep_figures(rows: list[dict], fig_dir: Path, d: float, contact: float | None = None) -> dict[str, str]:
    """Clearance histogram; collision and intrusion rates against fastest speed and obstacle count (with and
    without avoidance); tracking error against speed. Returns name -> path relative to the sweep folder."""

    plt = _pyplot()
    fig_dir.mkdir(parents=True, exist_ok=True)
    good = [r for r in rows if not r["error"]]
    arms = [(label, [r for r in good if _flag(r, "avoidance") == avoidance])
            for label, avoidance in (("with avoidance", True), ("without avoidance", False))]
    arms = [(label, arm) for label, arm in arms if arm]
    paths = {}

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for label, arm in arms:
        ax.hist([_num(r, "min_clearance") for r in arm], bins=40, alpha=0.6, label=label)
    ax.axvline(d, color="tab:red", ls="--", label=f"d = {d} m")
    if contact is not None:
        ax.axvline(contact, color="k", ls=":", label=f"contact: link + sphere radius = {contact:g} m")
    ax.set_xlabel("minimum clearance, centre line [m]")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=8)
    paths["clearance_histogram"] = _save(fig, fig_dir / "clearance_histogram.png")

    edges = np.array(SPEED_BINS[:-1] + (max([_num(r, "max_speed") for r in good] + [0.25]),))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
    for label, arm in arms:
        speed = np.array([_num(r, "max_speed") for r in arm])
        count = np.array([int(r["n_obstacles"]) for r in arm])
        hit = np.array([_flag(r, "collision") for r in arm], dtype=float)
        deep = np.array([_num(r, "intrusion") > 0.002 for r in arm], dtype=float)
        mids, coll, intr = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            chosen = (speed >= lo) & (speed < hi)
            if chosen.any():
                mids.append(0.5 * (lo + hi))
                coll.append(hit[chosen].mean())
                intr.append(deep[chosen].mean())
        axes[0].plot(mids, coll, "o-", label=f"collision, {label}")
        axes[0].plot(mids, intr, "s--", label=f"intrusion > 2 mm, {label}")
        counts = sorted(set(count))
        axes[1].plot(counts, [hit[count == c].mean() for c in counts], "o-", label=f"collision, {label}")
        axes[1].plot(counts, [deep[count == c].mean() for c in counts], "s--", label=f"intrusion > 2 mm, {label}")
    axes[0].set_xlabel("fastest obstacle speed [m/s]")
    axes[1].set_xlabel("obstacles")
    axes[0].set_ylabel("fraction of episodes")
    axes[1].legend(fontsize=7)
    paths["collision_rates"] = _save(fig, fig_dir / "collision_rates.png")

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for label, arm in arms:
        ax.semilogy([_num(r, "max_speed") for r in arm], [_num(r, "max_tracking_error") for r in arm], ".",
                    alpha=0.6, label=label)
    ax.set_xlabel("fastest obstacle speed [m/s]")
    ax.set_ylabel("max tracking error [m]")
    ax.legend(fontsize=8)
    paths["tracking_error_vs_speed"] = _save(fig, fig_dir / "tracking_error_vs_speed.png")
    return {name: str(Path(path).relative_to(fig_dir.parent)) for name, path in paths.items()}


def worst_videos(rows: list[dict], options, video_dir: Path, progress: bool = False) -> list[dict]:
    """Re-run the K episodes with the lowest clearance (with avoidance) and render them; their logs are kept."""

    candidates = [r for r in rows if not r["error"] and _flag(r, "avoidance")]
    worst = sorted(candidates, key=lambda r: (_num(r, "min_clearance"), int(r["episode"])))[: options.videos]
    if not worst:
        return []
    render.check_gl_environment()
    made = []
    for row in worst:
        index = int(row["episode"])
        episode = make_episode(options.seed, index, options.config)
        run_options = RunOptions(mode=options.mode, solver=options.solver, qp_solver=options.qp_solver,
                                 controller=options.controller)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_scenario(episode.scenario, run_options, params=options.config.controller_params())
        folder = video_dir / f"episode_{index:05d}"
        folder.mkdir(parents=True, exist_ok=True)
        save_run(result, folder)
        render.render_log(result.log, result.summary, folder / "video.mp4", progress=progress)
        made.append({"episode": index, "min_clearance": _num(row, "min_clearance"),
                     "video": str((folder / "video.mp4").relative_to(video_dir.parent))})
    return made
