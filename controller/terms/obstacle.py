"""One second-order distance barrier per link per obstacle (DESIGN eq. 10)."""

from __future__ import annotations

import numpy as np
from numba import njit

from armsim.controller.geometry import NearestPoints
from armsim.controller.kinematics import ChainState, point_jacobian_into, point_jdot_dq
from armsim.controller.params import Params
from armsim.controller.problem import ObstacleState


def obstacle_rows(state: ChainState, near: NearestPoints, obstacles: ObstacleState,
                  params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``J_o ddq <= mu``: the barrier ``h = D - d`` with ``h'' + (k1 + k2) h' + k1 k2 h >= 0``.

    ``J_o = -n^T J_A`` with ``J_A`` the Jacobian of the link's material point at the nearest ``lam`` (held
    fixed), ``n`` the unit vector from the obstacle centre B to that point, and
    ``mu = -(k1 + k2) (J_o dq + n.dB) + k1 k2 (D - d) - Jodot_dq - n.ddB``.
    ``Jodot_dq = -(ndot . v + n . JAdot_dq)`` with ``v = J_A dq - dB`` the relative velocity and
    ``ndot = (I - n n^T) v / D``. With ``params.barrier == "exact"`` and the nearest point inside the link, ``mu``
    also loses ``(v.u + w D n.u_perp)^2 / D`` (u the link direction, w its angular velocity): the second derivative
    of the true distance to the link, whose nearest point slides, not of a fixed material point (docs/safety.md).
    (DESIGN writes ``ndot . (J_A dq)``; the exact second derivative of D has ``ndot . v``. The two agree for a
    static obstacle; the exact one is kept for moving ones.)

    Args:
        state: kinematics at the measured ``(q, dq)``.
        near: nearest points of the L links to the K obstacles, from ``state.points``.
        obstacles: the K obstacles' centres, velocities and accelerations.
        params: gains ``k1, k2`` and the safety distance ``d``.

    Returns:
        (G, h): G (L*K, n), h (L*K,); row ``l*K + k`` is link l against obstacle k.
    """
    return _barrier_rows(state.points, state.centripetal, state.direction, state.omega, state.dq, near.lam,
                         near.normal, near.distance, obstacles.vel, obstacles.acc, params.safety_distance, params.k1,
                         params.k2, params.barrier == "exact")


@njit(cache=True)
def _barrier_rows(points, centripetal, direction, omega, dq, lam, normal, distance, obst_vel, obst_acc, safety, k1,
                  k2, sliding):
    # pragma: no cover - compiled
    n_links, n_obst = distance.shape
    n = dq.size
    G = np.empty((n_links * n_obst, n))
    h = np.empty(n_links * n_obst)
    jac = np.empty((2, n))
    for link in range(n_links):
        for k in range(n_obst):
            row = link * n_obst + k
            point_jacobian_into(points, link, lam[link, k], jac)
            jdot_dq = point_jdot_dq(centripetal, link, lam[link, k])
            nx, ny = normal[link, k, 0], normal[link, k, 1]
            vx, vy = -obst_vel[k, 0], -obst_vel[k, 1]  # relative velocity v = J_A dq - dB
            for j in range(n):
                G[row, j] = -(nx * jac[0, j] + ny * jac[1, j])  # J_o = -n^T J_A
                vx += jac[0, j] * dq[j]
                vy += jac[1, j] * dq[j]
            along = nx * vx + ny * vy  # h' = n . v
            dist = max(distance[link, k], 1e-9)
            ndot_x = (vx - nx * along) / dist
            ndot_y = (vy - ny * along) / dist
            jo_dot_dq = -(ndot_x * vx + ndot_y * vy + nx * jdot_dq[0] + ny * jdot_dq[1])
            h[row] = ((k1 + k2) * along + k1 * k2 * (distance[link, k] - safety) - jo_dot_dq
                      - (nx * obst_acc[k, 0] + ny * obst_acc[k, 1]))
            if sliding and 0.0 < lam[link, k] < 1.0:
                # The nearest point slides along the link: D'' of the true distance is smaller than the material
                # point's by (f_tlam)^2 / f_lamlam = (v.u + w D n.u_perp)^2 / D.
                ux, uy = direction[link, 0], direction[link, 1]
                rate = vx * ux + vy * uy + omega[link] * dist * (-nx * uy + ny * ux)
                h[row] -= rate * rate / dist
    return G, h
