"""The step's QP for any :class:`~controller.robot.Robot` and any :class:`~controller.distance.DistanceQuery`, in
numpy: the same equations as the compiled planar kernel (:func:`~controller.workspace.build_step`), which stays the
paper's arm's fast path and is tested equal to this one.

- tracking: ``J ddq = ddr - Jdot dq - beta (J dq - dr) - gamma (x - r)`` along the robot's tip axes;
- bounds: :func:`~controller.terms.joint_bounds.joint_acceleration_bounds` with the robot's own limits per joint;
- barriers, one row per pair: ``h = D - d``, ``h'' + (k1 + k2) h' + k1 k2 h >= 0`` with ``h' = n . v``,
  ``v = J_p dq - dB``; ``D''`` of the true distance loses ``(v . u + D n . (w x u))^2 / D`` where the nearest point
  slides along a link of direction ``u`` and angular velocity ``w`` (docs/safety.md); then the early braking of
  :func:`~controller.terms.obstacle.brake_early`;
- objective: :func:`~controller.terms.bicriteria_objective`.
"""

from __future__ import annotations

import numpy as np

from armsim.controller.distance import DistanceQuery, Pairs
from armsim.controller.params import Params
from armsim.controller.problem import QP
from armsim.controller.robot import Robot, RobotState
from armsim.controller.terms.bicriteria import bicriteria_objective
from armsim.controller.terms.joint_bounds import joint_acceleration_bounds
from armsim.controller.terms.obstacle import brake_early


def tracking_rows(robot: Robot, state: RobotState, r, dr, ddr, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """(J, b): the tip's rows along ``robot.tip_axes``; ``r, dr, ddr`` are given along the same axes."""
    axes = list(robot.tip_axes)
    jac = state.tip_jacobian()[axes]
    tip, jdot_dq = state.tip()[axes], state.tip_jdot_dq()[axes]
    r, dr, ddr = (np.asarray(x, dtype=float) for x in (r, dr, ddr))
    b = ddr - jdot_dq - params.beta * (jac @ state.dq - dr) - params.gamma * (tip - r)
    return jac, b


def barrier_rows(state: RobotState, pairs: Pairs, vel: np.ndarray, acc: np.ndarray,
                 params: Params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, h, rate): ``G ddq <= h`` for every pair, and each row's ``h'`` [m/s]; ``vel``, ``acc`` (K, 3) are the
    obstacles' velocities and accelerations."""
    P, n = pairs.distance.size, state.q.size
    k1, k2, d = params.k1, params.k2, params.safety_distance
    if pairs.drift is not None and pairs.row is not None:  # the query's own rates and rows, for every pair
        h = (k1 + k2) * pairs.rate + k1 * k2 * (pairs.distance - d) + pairs.drift
        if params.barrier == "paper":  # the material points' own second derivative: no sliding
            h = h + pairs.sliding
        return -pairs.row, h, pairs.rate.copy()
    G, h, rate = np.empty((P, n)), np.empty(P), np.empty(P)
    for row in range(P):
        link, k = int(pairs.link[row]), int(pairs.obstacle[row])
        point, normal = pairs.point[row], pairs.normal[row]
        jac = state.point_jacobian(link, point)
        if pairs.drift is not None:  # the query's own rates (any primitive shapes)
            G[row] = -(normal @ jac)
            rate[row] = pairs.rate[row]
            h[row] = (k1 + k2) * pairs.rate[row] + k1 * k2 * (pairs.distance[row] - d) + pairs.drift[row]
            if params.barrier == "paper":  # the material points' own second derivative: no sliding
                h[row] += pairs.sliding[row]
            continue
        v = jac @ state.dq - vel[k]
        along = float(normal @ v)
        dist = max(float(pairs.distance[row]), 1e-9)
        ndot = (v - normal * along) / dist
        jo_dot_dq = -(ndot @ v + normal @ state.point_jdot_dq(link, point))
        G[row] = -(normal @ jac)
        rate[row] = along
        h[row] = (k1 + k2) * along + k1 * k2 * (pairs.distance[row] - d) - jo_dot_dq - normal @ acc[k]
        if params.barrier == "exact" and pairs.sliding[row]:
            u = pairs.direction[row]
            slide = v @ u + dist * (normal @ np.cross(state.angular_velocity(link), u))
            h[row] -= slide * slide / dist
    return G, h, rate


def build_generic_qp(robot: Robot, state: RobotState, q_home, r, dr, ddr, centres, vel, acc, params: Params,
                     query: DistanceQuery) -> tuple[QP, Pairs | None, bool]:
    """The step's QP (see the module's description). ``centres, vel, acc``: (K, 3) obstacle centres [m],
    velocities [m/s], accelerations [m/s^2].

    Returns:
        (qp, pairs, bounds_crossed): pairs is None with avoidance off or no obstacle.
    """
    q, dq = state.q, state.dq
    A, b = tracking_rows(robot, state, r, dr, ddr, params)
    lo, hi, crossed = joint_acceleration_bounds(q, dq, robot.limits, params)
    H, c = bicriteria_objective(q, q_home, params)
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    pairs = None
    G, h = np.zeros((0, q.size)), np.zeros(0)
    if params.avoidance and centres.shape[0]:
        vel = np.asarray(vel, dtype=float).reshape(-1, 3)
        acc = np.asarray(acc, dtype=float).reshape(-1, 3)
        pairs = query.pairs(state, centres, vel, acc)
        G, h, rate = barrier_rows(state, pairs, vel, acc, params)
        if params.obstacle_rows == "brakeable":
            brake_early(G, h, rate, pairs.distance - params.safety_distance, lo, hi, params.k1, params.k2,
                        params.braking_gain, params.braking_band)
    return QP(H=H, c=c, A=A, b=b, G=G, h=h, lo=lo, hi=hi), pairs, crossed


class GenericController:
    """The one-step controller on any :class:`~controller.robot.Robot`: builds :func:`build_generic_qp` and hands
    it to a solver. (The paper's arm keeps its compiled :class:`~controller.Controller` as the fast path.)

    Args:
        robot: the arm. params: gains, safety distance, the fold and barrier forms (its angle, speed and
            acceleration limits are the robot's, not ``params``'). solver: any :class:`~controller.solvers.Solver`.
        q_home: (n,) the pose repetitive motion returns to [rad]. query: how distances are computed (default the
            paper's centre line to each obstacle's centre).
    """

    def __init__(self, robot: Robot, params: Params, solver, q_home, query: DistanceQuery | None = None):
        from armsim.controller.distance import SegmentPointDistance
        from armsim.controller.errors import InvalidParameterError

        self.robot, self.params, self.solver = robot, params, solver
        self.q_home = np.asarray(q_home, dtype=float)
        if self.q_home.shape != (robot.n,):
            raise InvalidParameterError(f"q_home must have shape ({robot.n},); got {self.q_home.shape}")
        outside = robot.limits.outside(self.q_home)
        if outside:
            raise InvalidParameterError(f"start pose outside the joint ranges at joint(s) {[i + 1 for i in outside]}")
        self.query = query or SegmentPointDistance()
        self.state = None  # the robot state of the last step

    def reset(self) -> None:
        self.solver.reset()

    def step(self, q, dq, r, dr, ddr, centres, vel, acc):
        """(ddq, result, qp, pairs) for the measured ``q, dq``, the path sample along the robot's tip axes and the
        obstacles' (K, 3) centres [m], velocities [m/s], accelerations [m/s^2]."""
        state = self.state = self.robot.state(q, dq)  # kept: the loop logs its tip without computing it again
        qp, pairs, _ = build_generic_qp(self.robot, state, self.q_home, r, dr, ddr, centres, vel, acc, self.params,
                                        self.query)
        result = self.solver.solve(qp)
        return result.ddq, result, qp, pairs
