"""One second-order distance barrier per link per obstacle (docs/method.md, "The barrier")."""

from __future__ import annotations

import numpy as np
from numba import njit

from armsim.controller.geometry import NearestPoints
from armsim.controller.kinematics import ChainState, point_jacobian_into, point_jdot_dq
from armsim.controller.params import Params
from armsim.controller.problem import ObstacleState
from armsim.controller.terms.joint_bounds import acceleration_bounds


def obstacle_rows(state: ChainState, near: NearestPoints, obstacles: ObstacleState,
                  params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``J_o ddq <= mu``: the barrier ``h = D - d`` with ``h'' + (k1 + k2) h' + k1 k2 h >= 0`` (and, with
    ``params.obstacle_rows == "brakeable"``, the early braking of :func:`brake_early`).

    ``J_o = -n^T J_A`` with ``J_A`` the Jacobian of the link's material point at the nearest ``lam`` (held
    fixed), ``n`` the unit vector from the obstacle centre B to that point, and
    ``mu = -(k1 + k2) (J_o dq + n.dB) + k1 k2 (D - d) - Jodot_dq - n.ddB``.
    ``Jodot_dq = -(ndot . v + n . JAdot_dq)`` with ``v = J_A dq - dB`` the relative velocity and
    ``ndot = (I - n n^T) v / D``. With ``params.barrier == "exact"`` and the nearest point inside the link, ``mu``
    also loses ``(v.u + w D n.u_perp)^2 / D`` (u the link direction, w its angular velocity): the second derivative
    of the true distance to the link, whose nearest point slides, not of a fixed material point (docs/safety.md).
    (the paper writes ``ndot . (J_A dq)``; the exact second derivative of D has ``ndot . v``. The two agree for a
    static obstacle; the exact one is kept for moving ones.)

    Args:
        state: kinematics at the measured ``(q, dq)``.
        near: nearest points of the L links to the K obstacles, from ``state.points``.
        obstacles: the K obstacles' centres, velocities and accelerations.
        params: gains ``k1, k2`` and the safety distance ``d``.

    Returns:
        (G, h): G (L*K, n), h (L*K,); row ``l*K + k`` is link l against obstacle k.
    """
    G, h, rate = _barrier_rows(state.points, state.centripetal, state.direction, state.omega, state.dq, near.lam,
                               near.normal, near.distance, obstacles.vel, obstacles.acc, params.safety_distance,
                               params.k1, params.k2, params.barrier == "exact")
    if params.obstacle_rows == "brakeable":  # with the step's acceleration bounds, as the builder does

        lo, hi, _ = acceleration_bounds(state.q, state.dq, params)
        brake_early(G, h, rate, (near.distance - params.safety_distance).ravel(), lo, hi, params.k1, params.k2,
                    params.braking_gain, params.braking_band)
    return G, h


@njit(cache=True)
def _barrier_rows(points, centripetal, direction, omega, dq, lam, normal, distance, obst_vel, obst_acc, safety, k1,
                  k2, sliding):
    # pragma: no cover - compiled
    n_links, n_obst = distance.shape
    n = dq.size
    G = np.empty((n_links * n_obst, n))
    h = np.empty(n_links * n_obst)
    rate = np.empty(n_links * n_obst)  # h' of each row [m/s]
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
            rate[row] = along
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
                slide = vx * ux + vy * uy + omega[link] * dist * (-nx * uy + ny * ux)
                h[row] -= slide * slide / dist
    return G, h, rate


@njit(cache=True)
def brake_early(G, h, rate, gap, lo, hi, k1, k2, braking_gain, braking_band):  # pragma: no cover - compiled
    """Rows that start braking early enough for a fast approach, with the deceleration the bounds allow (in place).

    With ``h'' = -G_j ddq + c_j`` (``c_j`` the row's drift), the box ``lo <= ddq <= hi`` allows at most
    ``A = c_j - min_box G_j ddq``; the box includes the joint angle limits' braking bounds, so a joint near its
    limit lowers ``A``. When closing (``h' < 0``) and cancelling the approach at ``A`` needs more than
    ``braking_band`` [m], ``s = h'^2 / (2 A)``, the braking barrier ``h_b = h - s`` may decay no faster than
    ``braking_gain`` [1/s]: ``h_b' >= -braking_gain h_b``, i.e. (``A`` held) ``h'' >= A (1 + braking_gain h_b / h')``,
    capped at full braking ``A``, which it asks exactly when ``h_b`` reaches 0. The row keeps the larger of that and
    the second-order barrier's demand ``-(k1 + k2) h' - k1 k2 h``: braking starts earlier, and where the
    second-order row already asks more than the box gives it is left as it is (capping it there let the network's
    obstacle multipliers relax and cost clearance: docs/safety.md).

    Args:
        G: (r, n) rows; h: (r,) right sides, changed in place; rate: (r,) ``h'`` [m/s]; gap: (r,) ``h = D - d`` [m];
        lo, hi: (n,) acceleration bounds [rad/s^2]; k1, k2: the barrier's gains [1/s].
    """
    for j in range(h.size):
        if rate[j] >= 0.0:
            continue
        least = 0.0
        for i in range(lo.size):
            least += min(G[j, i] * lo[i], G[j, i] * hi[i])
        drift = h[j] - (k1 + k2) * rate[j] - k1 * k2 * gap[j]
        best = drift - least  # the largest h'' the box allows
        if best <= 0.0:
            continue
        stop = rate[j] * rate[j] / (2.0 * best)
        if stop > braking_band:
            braking = min(best * (1.0 + braking_gain * (gap[j] - stop) / rate[j]), best)
            h[j] = min(h[j], drift - braking)


def broadphase_reach(params) -> np.ndarray:
    """What the broadphase (``left_out`` in ``sim/mujoco_distance.py``) needs of the controller's parameters to
    prove a far pair's rows redundant: ``k1, k2, d, braking_gain`` and whether the rows brake early (1.0 or 0.0)."""
    return np.array([params.k1, params.k2, params.safety_distance, params.braking_gain,
                     1.0 if params.obstacle_rows == "brakeable" else 0.0])
