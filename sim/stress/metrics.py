"""One episode's CSV metrics from its run: clearances, collision and its cause, tracking, limits."""

from __future__ import annotations

import numpy as np

from armsim.controller import Params, PlanarChain
from armsim.sim.scenarios import Scenario

#: How far back from the first contact the cause looks [s].
CAUSE_WINDOW = 0.02




def collision_cause(log: dict, k: int, params: Params, avoidance: bool, rows_infeasible: bool) -> str:
    """Why the arm touched an obstacle at step ``k``: the conditions that held then (``+``-joined), or ``none``.

    ``joint_limit``: a joint inside the margin ``vartheta`` of its position limit; ``accel_saturated``: a joint's
    commanded acceleration at its folded bound; ``rows_infeasible``: no acceleration within the joint bounds meets
    every obstacle row (checked exactly at that step, whatever the solver); ``tracking_relaxed``: tracking gave way;
    ``no_avoidance``: the obstacle rows were off. The flags logged by the solver count over the last
    :data:`CAUSE_WINDOW` seconds before contact.
    """
    from armsim.controller.terms import acceleration_bounds

    window = slice(max(0, k - int(round(CAUSE_WINDOW / params.dt))), k + 1)
    causes = []
    if not avoidance:
        causes.append("no_avoidance")
    if np.any(np.abs(log["q"][window]) >= params.q_limit - params.vartheta):
        causes.append("joint_limit")
    saturated = False
    for j in range(window.start, window.stop):
        lo, hi, _ = acceleration_bounds(log["q"][j], log["dq"][j], params)
        ddq = log["ddq"][j]
        saturated |= bool(np.any((ddq <= lo + 1e-6) | (ddq >= hi - 1e-6)))
    if saturated:
        causes.append("accel_saturated")
    if rows_infeasible or np.any(log["infeasible"][window]):
        causes.append("rows_infeasible")
    if np.any(log["tracking_relaxed"][window]):
        causes.append("tracking_relaxed")
    return "+".join(causes) or "none"


def _rows_infeasible_at(scenario: Scenario, log: dict, k: int, params: Params) -> bool:
    """Whether, at step ``k``, the obstacle rows and the joint bounds admit no common acceleration."""
    from armsim.controller import build_qp
    from armsim.controller.solvers.qpsolvers_ import minimum_obstacle_violation
    from armsim.sim.scenarios import obstacle_states

    if not params.avoidance:
        return False
    chain = PlanarChain(scenario.link_lengths)
    t = float(log["t"][k])
    state = chain.state(log["q"][k], log["dq"][k])
    qp, _, _ = build_qp(state, np.asarray(scenario.q0), scenario.path.sample(t),
                        obstacle_states(scenario.obstacles, t), params)
    return minimum_obstacle_violation(qp) > 1e-6




def episode_metrics(scenario: Scenario, log: dict, summary: dict, params: Params, link_radius,
                    avoidance: bool) -> dict:
    """The metric columns of one finished episode from its log and run summary (units: see the README)."""
    t = log["t"]
    d = params.safety_distance
    radii = np.array([o.radius for o in scenario.obstacles])
    surface = log["link_distance"] - np.asarray(link_radius)[None, :, None] - radii[None, None, :]
    err = np.linalg.norm(log["ee"] - log["ee_des"], axis=1)
    contacts = log["contacts"] > 0
    first = int(np.argmax(contacts)) if contacts.any() else None
    cause = ""
    if first is not None:
        cause = collision_cause(log, first, params, avoidance,
                                _rows_infeasible_at(scenario, log, first, params))
    finite = all(np.all(np.isfinite(log[key])) for key in ("q", "dq", "ddq", "ee"))
    return {
        "min_clearance": round(summary["min_distance"], 9),
        "min_surface_clearance": round(float(surface.min()), 9),
        "min_clearance_time": round(summary["min_distance_time"], 3),
        "collision": summary["contact_steps"] > 0,
        "contact_steps": summary["contact_steps"],
        "first_contact_time": "" if first is None else round(float(t[first]), 3),
        "collision_cause": cause,
        "intrusion": round(max(0.0, d - summary["min_distance"]), 9),
        "intrusion_steps": int((log["min_distance"] < d - 1e-9).sum()),
        "max_tracking_error": round(summary["max_tracking_error"], 9),
        "rms_tracking_error": round(float(np.sqrt(np.mean(err**2))), 9),
        "relaxed_steps": summary["relaxed_steps"],
        "infeasible_steps": summary["infeasible_steps"],
        "max_obstacle_violation": round(summary["max_obstacle_violation"], 9),
        "solver_failures": summary["solver_failures"],
        "joint_limit_margin": round(params.q_limit - summary["max_abs_q"], 9),
        "joint_limit_violations": summary["joint_limit_violations"],
        "nonfinite": not finite,
    }
