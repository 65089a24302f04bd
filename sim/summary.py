"""Summary figures of a run, computed from its log."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from armsim.controller import Params
from armsim.controller.solvers import TRACKING_ONLY_SOLVERS


def drift_at_periods(t: np.ndarray, q: np.ndarray, period: float) -> list[dict]:
    """``|q(kT) - q(0)|`` [rad] at each full period ``kT`` inside the log (interpolated between steps).

    ``drift`` is the largest joint's ``|q_i(kT) - q_i(0)|`` (the paper tabulates joints one by one), ``drift_norm``
    the 2-norm over joints, ``per_joint`` each joint's signed difference.
    """
    out = []
    if not period or not math.isfinite(period):
        return out
    k = 1
    while k * period <= t[-1] + 1e-9:
        tk = k * period
        qk = np.array([np.interp(tk, t, q[:, j]) for j in range(q.shape[1])])
        delta = qk - q[0]
        out.append({"period": k, "time": tk, "drift": float(np.abs(delta).max()),
                    "drift_norm": float(np.linalg.norm(delta)), "per_joint": delta.tolist()})
        k += 1
    return out


def summarize(log: dict, scenario, options, params: Params, wall_time: float, compile_time: float = 0.0) -> dict:
    """The ``summary.json`` fields of a run (units in the field docs of the README)."""
    t = log["t"]
    err = np.linalg.norm(log["ee"] - log["ee_des"], axis=1)
    after = t >= 1.0
    tol = 1e-9
    # Under physics the measured joints trail the controller's reference by the servo error: a step counts as past
    # a limit when the measured angle or velocity is past it by more than the servo's error at that step (the
    # reference itself, the controller's command, is checked strictly). Kinematic runs have no servo: strict.
    servo_q = np.abs(log["q"] - log["q_ref"]) if "q_ref" in log else 0.0
    servo_dq = np.abs(log["dq"] - log["dq_ref"]) if "dq_ref" in log else 0.0
    limits_broken = ((np.abs(log["q"]) > params.q_limit + tol + servo_q).any(axis=1)
                     | (np.abs(log["dq"]) > params.dq_limit + tol + servo_dq).any(axis=1)
                     | (np.abs(log["ddq"]) > params.ddq_limit + tol).any(axis=1))
    if "q_ref" in log:
        limits_broken |= ((np.abs(log["q_ref"]) > params.q_limit + tol).any(axis=1)
                          | (np.abs(log["dq_ref"]) > params.dq_limit + tol).any(axis=1))
    has_obstacles = np.isfinite(log["min_distance"]).any()
    i_min = int(np.argmin(log["min_distance"])) if has_obstacles else 0
    summary = {
        "scenario": scenario.name,
        "link_lengths": list(scenario.link_lengths),
        "options": dataclasses.asdict(options),
        # What the run enforced (a tracking-only solver keeps neither the obstacle rows nor the joint bounds).
        "obstacle_rows": bool(params.avoidance),
        "joint_bounds": options.solver not in TRACKING_ONLY_SOLVERS,
        "params": dataclasses.asdict(params),
        "duration": float(t[-1]),
        "steps": int(t.size),
        "max_tracking_error": float(err.max()),
        "max_tracking_error_after_1s": float(err[after].max()) if after.any() else None,
        "rms_tracking_error_after_1s": float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else None,
        "min_distance": float(log["min_distance"][i_min]) if has_obstacles else None,
        "min_distance_time": float(t[i_min]) if has_obstacles else None,
        "joint_limit_violations": int(limits_broken.sum()),
        "max_abs_q": float(np.abs(log["q"]).max()),
        "max_abs_dq": float(np.abs(log["dq"]).max()),
        "max_abs_ddq": float(np.abs(log["ddq"]).max()),
        "max_joint_velocity_error": float(np.max(servo_dq)),
        "relaxed_steps": int(log["tracking_relaxed"].sum()),
        "infeasible_steps": int(log["infeasible"].sum()),
        "max_obstacle_violation": float(log["obstacle_violation"].max()),
        "bounds_crossed_steps": int(log["bounds_crossed"].sum()),
        "path_period": scenario.path.period,
        "drift_at_periods": drift_at_periods(t, log["q"], scenario.path.period),
        "solver_failures": int((log["solver_status"] == 4).sum()),
        "obstacles": [{"name": o.name, "radius": o.radius,
                       "kind": options.obstacle_kind or ("solid" if o.solid else "ghost")}
                      for o in scenario.obstacles],
        **_mujoco_fields(log),
        "wall_time": float(wall_time),
        "real_time_factor": float(t[-1] / wall_time) if wall_time > 0 else None,
        "compile_time": float(compile_time),
    }
    return summary


def _mujoco_fields(log: dict) -> dict:
    """Cross-check and contact figures, when the run had MuJoCo in it."""
    if "mj_distance" not in log:
        return {}
    fields = {
        "contact_steps": int((log["contacts"] > 0).sum()),
        "max_joint_tracking_error": float(log["joint_tracking_error"].max()),
    }
    if log["mj_distance"].size:
        fields["max_distance_disagreement"] = float(np.abs(log["mj_distance"] - log["link_distance"]).max())
        fields["max_nearest_point_disagreement"] = float(
            np.linalg.norm(log["mj_nearest_point"] - log["link_nearest_point"], axis=-1).max())
    else:
        fields["max_distance_disagreement"] = fields["max_nearest_point_disagreement"] = 0.0
    return fields
