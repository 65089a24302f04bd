"""Joint angle, velocity and acceleration limits folded into acceleration bounds (DESIGN eq. 16)."""

from __future__ import annotations

import numpy as np
from numba import njit

from armsim.controller.params import Params


def acceleration_bounds(q: np.ndarray, dq: np.ndarray, params: Params) -> tuple[np.ndarray, np.ndarray, bool]:
    """``lo <= ddq <= hi`` from angle, velocity and acceleration limits.

    ``hi = min(kappa1 (q_max - vartheta - q) - c max(dq, 0), kappa2 (dq_max - dq), ddq_max)``, ``lo`` likewise
    with max; ``c = params.angle_damping`` (0 is the paper's form, see :class:`~controller.params.Params`).
    When the measured state is already past a limit (a servo overshoot), the two can cross. The acceleration
    limits are physical and win: both bounds are clipped into ``[ddq_min, ddq_max]``; a joint whose bounds still
    cross gets one acceleration: the bound that slows it down when it is past its velocity limit, else the
    midpoint.

    Returns:
        (lo, hi, crossed): bounds (n,) [rad/s^2] with lo <= hi, and whether any joint's bounds had crossed.
    """
    p = params
    return _bounds(q, dq, p.q_limit, p.dq_limit, p.ddq_limit, p.kappa1, p.kappa2, p.vartheta,
                   p.angle_damping)


@njit(cache=True)
def _bounds(q, dq, q_limit, dq_limit, ddq_limit, kappa1, kappa2, vartheta, damping):  # pragma: no cover - compiled
    n = q.size
    lo = np.empty(n)
    hi = np.empty(n)
    crossed = False
    for i in range(n):
        upper = min(kappa1 * (q_limit - vartheta - q[i]) - damping * max(dq[i], 0.0), kappa2 * (dq_limit - dq[i]))
        lower = max(kappa1 * (-q_limit + vartheta - q[i]) - damping * min(dq[i], 0.0),
                    kappa2 * (-dq_limit - dq[i]))
        upper = min(max(upper, -ddq_limit), ddq_limit)
        lower = min(max(lower, -ddq_limit), ddq_limit)
        if lower > upper:
            crossed = True
            if dq[i] > dq_limit:
                lower = upper
            elif dq[i] < -dq_limit:
                upper = lower
            else:
                lower = upper = 0.5 * (lower + upper)
        lo[i] = lower
        hi[i] = upper
    return lo, hi, crossed
