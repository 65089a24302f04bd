"""The joint reference every plant drives its servos with, for the paper's arm and any MJCF arm alike.

Each control step the commanded ``ddq`` advances a joint reference ``(q_ref, dq_ref)`` by exact double integration
(its own integrator, never re-seeded from the measurement), which joint position and velocity servos track.

- **Anti-windup.** When something holds the arm back (a contact), the reference would run on without bound. Before
  each step it is therefore kept within a window of the measurement (angle [rad], velocity [rad/s]); in free
  motion the servo error is far smaller and the window never acts.
- **Limits.** The servos are never commanded past the joint limits: the reference is clipped to the angle range and
  the velocity limit (the controller's bounds keep it inside already; the window, following a joint that a contact
  drives, or the servo's lag could otherwise carry it out).
- **Sub-steps.** Where a control step spans several physics steps, the servos get the reference at the end of each.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: (angle [rad], velocity [rad/s]) the reference may lead the measurement by (anti-windup).
REFERENCE_WINDOW = (0.02, 0.5)


@njit(cache=True)
def integrate_reference(q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact double integration of a constant acceleration ``ddq`` over ``dt`` [s]."""
    return q + dq * dt + 0.5 * ddq * (dt * dt), dq + ddq * dt  # pragma: no cover - compiled


@njit(cache=True)
def advance_reference(q_ref, dq_ref, q, dq, ddq, window_q, window_dq, h, dt, plan, lower, upper,
                      velocity):  # pragma: no cover - compiled
    """One control step of the joint reference, in place.

    The reference is first kept within the window of the measured ``q, dq`` (anti-windup) and inside the limits
    (``lower``, ``upper`` [rad] and ``velocity`` [rad/s], each (n,)), then integrates ``ddq`` over the step ``dt``;
    ``plan[j]`` (2, n) is its value, clipped to the limits, at the end of physics sub-step ``j`` (of length ``h``),
    the servos' command during that sub-step; ``q_ref, dq_ref`` end at the end of the step. Returns 1 if the window
    acted, else 0."""
    clamped = 0
    for i in range(q.size):
        start_q = min(max(q_ref[i], q[i] - window_q), q[i] + window_q)
        start_dq = min(max(dq_ref[i], dq[i] - window_dq), dq[i] + window_dq)
        if start_q != q_ref[i] or start_dq != dq_ref[i]:
            clamped = 1
        q_ref[i] = min(max(start_q, lower[i]), upper[i])
        dq_ref[i] = min(max(start_dq, -velocity[i]), velocity[i])
    for j in range(plan.shape[0]):
        plan[j, 0], plan[j, 1] = integrate_reference(q_ref, dq_ref, ddq, (j + 1) * h)
        for i in range(q.size):
            plan[j, 0, i] = min(max(plan[j, 0, i], lower[i]), upper[i])
            plan[j, 1, i] = min(max(plan[j, 1, i], -velocity[i]), velocity[i])
    end_q, end_dq = integrate_reference(q_ref, dq_ref, ddq, dt)
    for i in range(q.size):
        q_ref[i] = min(max(end_q[i], lower[i]), upper[i])
        dq_ref[i] = min(max(end_dq[i], -velocity[i]), velocity[i])
    return clamped


@njit(cache=True)
def command_servos(plan, j, ctrl, pos_actuator, vel_actuator):  # pragma: no cover - compiled
    """Sub-step ``j``'s reference ``plan[j]`` into the position and velocity servos' ``ctrl``."""
    for i in range(pos_actuator.size):
        ctrl[pos_actuator[i]] = plan[j, 0, i]
        ctrl[vel_actuator[i]] = plan[j, 1, i]
