"""Figures of runs and experiments (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def run_figures(log: dict, summary: dict, out_dir) -> list[Path]:
    """PNGs of one run in ``out_dir``: tip path, tracking error, minimum distance, joints, drift."""
    plt = _pyplot()
    out = Path(out_dir)
    t = log["t"]
    params = summary["params"]
    d = params["safety_distance"]
    title = f"{summary['scenario']} ({summary['options']['mode']}, {summary['options']['solver']}" + (
        ", no avoidance)" if not summary["options"]["avoidance"] else ")")
    paths = []

    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot(log["ee_des"][:, 0], log["ee_des"][:, 1], color="tab:green", lw=2.5, label="desired path")
    ax.plot(log["ee"][:, 0], log["ee"][:, 1], color="tab:pink", lw=1, label="tip")
    for k in range(log["obstacle_pos"].shape[1]):
        track = log["obstacle_pos"][:, k]
        ax.plot(track[:, 0], track[:, 1], color="tab:red", lw=1, ls=":")
        ax.add_patch(plt.Circle(track[-1], d, color="tab:orange", alpha=0.2))
        ax.plot(*track[-1], "o", color="tab:red", label="obstacle (end)" if k == 0 else None)
    if np.isfinite(log["min_distance"]).any():
        i = int(np.nanargmin(log["min_distance"]))
        ax.plot(*log["nearest_point"][i], "kx", label=f"closest point, t = {t[i]:.2f} s")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    paths.append(_save(fig, out / "tip_path.png"))

    fig, ax = plt.subplots(figsize=(7, 3))
    error = log["ee"] - log["ee_des"]
    ax.plot(t, error[:, 0] * 1e3, label="x")
    ax.plot(t, error[:, 1] * 1e3, label="y")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [mm]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "tracking_error.png"))

    fig, ax = plt.subplots(figsize=(7, 3))
    if np.isfinite(log["min_distance"]).any():
        ax.plot(t, log["min_distance"], label="min distance (centre line)")
        ax.axhline(d, color="tab:red", ls="--", label=f"d = {d} m")
        ax.set_ylim(0, max(0.3, d * 1.5))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "min_distance.png"))

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for ax, key, limit, unit in zip(axes, ("q", "dq", "ddq"),
                                    (params["q_limit"], params["dq_limit"], params["ddq_limit"]),
                                    ("rad", "rad/s", "rad/s^2"), strict=True):
        ax.plot(t, log[key], lw=1)
        ax.axhline(limit, color="tab:red", ls="--", lw=0.8)
        ax.axhline(-limit, color="tab:red", ls="--", lw=0.8)
        ax.set_ylabel(f"{key} [{unit}]")
    axes[0].legend([f"joint {j + 1}" for j in range(log["q"].shape[1])], fontsize=7, ncol=4, loc="upper right")
    axes[0].set_title(title, fontsize=9)
    axes[-1].set_xlabel("t [s]")
    paths.append(_save(fig, out / "joints.png"))

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(t, np.abs(log["q"] - log["q"][0]), lw=1)
    for period in summary.get("drift_at_periods", []):
        ax.axvline(period["time"], color="grey", ls=":", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|q - q(0)| [rad]")
    ax.set_title(title, fontsize=9)
    ax.legend([f"joint {j + 1}" for j in range(log["q"].shape[1])], fontsize=7, ncol=4)
    paths.append(_save(fig, out / "drift.png"))
    return paths


def pair_figure(path, runs: list[tuple[str, dict]], quantity: str, ylabel: str, title: str,
                reference: float | None = None) -> Path:
    """One axis, one curve per labelled run, of ``quantity``: a log column or ``"drift"`` / ``"ddq_norm"``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for label, log in runs:
        if quantity == "drift":
            values = np.linalg.norm(log["q"] - log["q"][0], axis=1)
        elif quantity == "ddq_norm":
            values = np.linalg.norm(log["ddq"], axis=1)
        else:
            values = log[quantity]
        ax.plot(log["t"], values, lw=1.2, label=label)
    if reference is not None:
        ax.axhline(reference, color="tab:red", ls="--", lw=0.8, label=f"d = {reference} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, Path(path))


def arm_run_figure(log: dict, summary: dict, path, baseline: dict | None = None) -> Path:
    """One PNG of a run on any arm (``armsim run NAME --ee``): the clearance against ``d`` (the controller's and
    MuJoCo's of the same pair), the tip's tracking error, each joint within its range (0 and 1 its limits), and
    ``|q - q(0)|`` with the path's whole periods marked. ``baseline``, a log of the same scenario without avoidance
    (``t``, ``tip``, ``tip_des``, and its MuJoCo clearance ``clearance`` at times ``clearance_t``), is drawn
    dashed."""
    plt = _pyplot()
    t = log["t"]
    d = summary["safety_distance"]
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9), sharex=True)
    ax = axes[0]
    if np.isfinite(log["min_distance"]).any():
        ax.plot(t, log["min_distance"], lw=1.2, label="clearance (controller)")
    if "mj_distance" in log and np.isfinite(log["mj_distance"]).any():
        ax.plot(t, log["mj_distance"], lw=0.8, ls=":", color="k", label="MuJoCo, same pair")
    if baseline is not None and "clearance" in baseline:
        ax.plot(baseline["clearance_t"], baseline["clearance"], lw=1, ls="--", color="tab:grey",
                label="without avoidance")
    ax.axhline(d, color="tab:red", ls="--", lw=0.8, label=f"d = {d:g} m")
    ax.axhline(d - 0.002, color="tab:red", ls=":", lw=0.6)
    finite = log["min_distance"][np.isfinite(log["min_distance"])]
    ax.set_ylim(0.0, max(3 * d, min(float(finite.max()) if finite.size else 0.0, 0.4)))
    ax.set_ylabel("clearance [m]")
    ax.legend(fontsize=7, loc="upper right")
    ax = axes[1]
    ax.plot(t, 1e3 * np.linalg.norm(log["tip"] - log["tip_des"], axis=1), lw=1, label="with avoidance")
    if baseline is not None:
        ax.plot(baseline["t"], 1e3 * np.linalg.norm(baseline["tip"] - baseline["tip_des"], axis=1), lw=1, ls="--",
                color="tab:grey", label="without avoidance")
    ax.axhline(5.0, color="tab:red", ls=":", lw=0.6, label="5 mm")
    ax.set_ylabel("tip error [mm]")
    ax.legend(fontsize=7, loc="upper right")
    ax = axes[2]
    lower, upper = (np.array([np.inf * sign if v is None else v for v in summary[key]], dtype=float)
                    for key, sign in (("joint_lower", -1), ("joint_upper", 1)))
    span = np.where(np.isfinite(upper - lower), upper - lower, 2 * np.pi)
    ax.plot(t, (log["q"] - np.where(np.isfinite(lower), lower, -np.pi)) / span, lw=1)
    ax.axhline(0.0, color="tab:red", ls="--", lw=0.8)
    ax.axhline(1.0, color="tab:red", ls="--", lw=0.8)
    ax.set_ylabel("q in its range")
    ax.legend([f"joint {j + 1}" for j in range(log["q"].shape[1])], fontsize=6, ncol=4, loc="upper right")
    ax = axes[3]
    ax.plot(t, np.abs(log["q"] - log["q"][0]).max(axis=1), lw=1, label="max |q - q(0)|")
    period = summary.get("period")
    if period:
        for k in range(1, int(t[-1] / period + 1e-9) + 1):
            ax.axvline(k * period, color="grey", ls=":", lw=0.8)
    ax.set_ylabel("drift [rad]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(f"{summary['scenario']} on {Path(summary['model']).name} ({summary['mode']}, "
                      f"{summary['controller']}, {summary['solver']})", fontsize=9)
    return _save(fig, Path(path))
