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

Each is a term object (:class:`TrackingTerm`, :class:`JointLimitTerm`, :class:`BicriteriaTerm`,
:class:`BarrierTerm`) that adds its part to one :class:`QPStack`: objectives add up, rows stack in order, bounds
intersect. :data:`DEFAULT_TERMS` is the paper's QP; a user's own term is any object with ``add_to(stack, ctx)``
(``GenericController(..., terms=(*DEFAULT_TERMS, mine))``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armsim.controller.distance import DistanceQuery, Pairs, SegmentPointDistance
from armsim.controller.errors import InvalidParameterError
from armsim.controller.params import Params
from armsim.controller.problem import QP
from armsim.controller.robot import Robot, RobotState
from armsim.controller.surface_kernel import PAIR_COLUMNS, PAIR_DISTANCE
from armsim.controller.terms.bicriteria import bicriteria_objective
from armsim.controller.terms.joint_bounds import joint_acceleration_bounds
from armsim.controller.terms.obstacle import brake_early
from armsim.controller.workspace import StepWorkspace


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


@dataclass
class StepContext:
    """What the terms of one control step read: the robot and its state, the start pose, the path sample along the
    tip axes, the obstacles' (K, 3) centres [m], velocities [m/s] and accelerations [m/s^2], the parameters and
    the distance query. A term may leave results for the step's caller (``pairs``, ``bounds_crossed``)."""

    robot: Robot
    state: RobotState
    q_home: np.ndarray
    r: np.ndarray
    dr: np.ndarray
    ddr: np.ndarray
    centres: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    params: Params
    query: DistanceQuery
    pairs: Pairs | None = None
    bounds_crossed: bool = False


class QPStack:
    """The QP being stacked: objective parts are added up, equality and inequality rows stacked in the order the
    terms add them, bounds intersected. :meth:`qp` is the result."""

    def __init__(self, n: int):
        self.n = n
        self.H, self.c = None, None
        self._eq, self._ineq = [], []
        self.lo, self.hi = np.full(n, -np.inf), np.full(n, np.inf)

    def objective(self, H: np.ndarray, c: np.ndarray) -> None:
        """Add ``1/2 x^T H x + c^T x``."""
        if self.H is None:
            self.H, self.c = H, c
        else:
            self.H, self.c = self.H + H, self.c + c

    def equality(self, A: np.ndarray, b: np.ndarray) -> None:
        """Add the rows ``A x = b``."""
        self._eq.append((A, b))

    def inequality(self, G: np.ndarray, h: np.ndarray) -> None:
        """Add the rows ``G x <= h``."""
        self._ineq.append((G, h))

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Intersect the bounds with ``lo <= x <= hi``."""
        self.lo, self.hi = np.maximum(self.lo, lo), np.minimum(self.hi, hi)

    @staticmethod
    def _stack(rows, n):
        if not rows:
            return np.zeros((0, n)), np.zeros(0)
        if len(rows) == 1:
            return rows[0]
        return np.vstack([m for m, _ in rows]), np.concatenate([v for _, v in rows])

    def qp(self) -> QP:
        H = np.zeros((self.n, self.n)) if self.H is None else self.H
        c = np.zeros(self.n) if self.c is None else self.c
        (A, b), (G, h) = self._stack(self._eq, self.n), self._stack(self._ineq, self.n)
        return QP(H=H, c=c, A=A, b=b, G=G, h=h, lo=self.lo, hi=self.hi)


class TrackingTerm:
    """The tip's rows along the robot's tip axes (:func:`tracking_rows`)."""

    def add_to(self, stack: QPStack, ctx: StepContext) -> None:
        stack.equality(*tracking_rows(ctx.robot, ctx.state, ctx.r, ctx.dr, ctx.ddr, ctx.params))


class JointLimitTerm:
    """Each joint's angle, speed and acceleration limits as acceleration bounds
    (:func:`~controller.terms.joint_bounds.joint_acceleration_bounds`)."""

    def add_to(self, stack: QPStack, ctx: StepContext) -> None:
        lo, hi, crossed = joint_acceleration_bounds(ctx.state.q, ctx.state.dq, ctx.robot.limits, ctx.params)
        ctx.bounds_crossed = ctx.bounds_crossed or bool(crossed)
        stack.bounds(lo, hi)


class BicriteriaTerm:
    """Minimum acceleration norm and repetitive motion (:func:`~controller.terms.bicriteria_objective`)."""

    def add_to(self, stack: QPStack, ctx: StepContext) -> None:
        stack.objective(*bicriteria_objective(ctx.state.q, ctx.q_home, ctx.params))


class BarrierTerm:
    """One row per link-obstacle pair the query finds (:func:`barrier_rows`), braking early with the deceleration the
    bounds stacked so far allow (add it after the joint limits). Leaves the pairs in ``ctx.pairs``."""

    def add_to(self, stack: QPStack, ctx: StepContext) -> None:
        params = ctx.params
        centres = np.asarray(ctx.centres, dtype=float).reshape(-1, 3)
        if not (params.avoidance and ctx.query.pair_count(ctx.robot, centres.shape[0])):
            return
        vel = np.asarray(ctx.vel, dtype=float).reshape(-1, 3)
        acc = np.asarray(ctx.acc, dtype=float).reshape(-1, 3)
        pairs = ctx.pairs = ctx.query.pairs(ctx.state, centres, vel, acc, bounds=(stack.lo, stack.hi, params))
        G, h, rate = barrier_rows(ctx.state, pairs, vel, acc, params)
        if params.obstacle_rows == "brakeable":
            brake_early(G, h, rate, pairs.distance - params.safety_distance, stack.lo, stack.hi, params.k1,
                        params.k2, params.braking_gain, params.braking_band)
        stack.inequality(G, h)


#: The step's terms, in the order they are stacked: the paper's QP.
DEFAULT_TERMS = (TrackingTerm(), JointLimitTerm(), BicriteriaTerm(), BarrierTerm())


def stack_qp(ctx: StepContext, terms=DEFAULT_TERMS) -> QP:
    """The QP of ``terms`` (objects with ``add_to(stack, ctx)``), stacked in order by one :class:`QPStack`."""
    stack = QPStack(ctx.state.q.size)
    for term in terms:
        term.add_to(stack, ctx)
    return stack.qp()


def build_generic_qp(robot: Robot, state: RobotState, q_home, r, dr, ddr, centres, vel, acc, params: Params,
                     query: DistanceQuery, terms=DEFAULT_TERMS) -> tuple[QP, Pairs | None, bool]:
    """The step's QP (see the module's description), :data:`DEFAULT_TERMS` stacked by :func:`stack_qp`.
    ``centres, vel, acc``: (K, 3) obstacle centres [m], velocities [m/s], accelerations [m/s^2].

    Returns:
        (qp, pairs, bounds_crossed): pairs is None with avoidance off or no obstacle.
    """
    ctx = StepContext(robot, state, np.asarray(q_home, dtype=float), r, dr, ddr, centres, vel, acc, params, query)
    qp = stack_qp(ctx, terms)
    return qp, ctx.pairs, ctx.bounds_crossed


class GenericController:
    """The one-step controller on any :class:`~controller.robot.Robot`: builds :func:`build_generic_qp` and hands
    it to a solver. (The paper's arm keeps its compiled :class:`~controller.Controller` as the fast path.)

    Args:
        robot: the arm. params: gains, safety distance, the fold and barrier forms (its angle, speed and
            acceleration limits are the robot's, not ``params``'). solver: any :class:`~controller.solvers.Solver`.
        q_home: (n,) the pose repetitive motion returns to [rad]. query: how distances are computed (default the
            paper's centre line to each obstacle's centre). terms: the QP's terms, stacked in order
            (:data:`DEFAULT_TERMS`; add your own: any object with ``add_to(stack, ctx)``).
    """

    def __init__(self, robot: Robot, params: Params, solver, q_home, query: DistanceQuery | None = None,
                 terms=DEFAULT_TERMS):

        self.robot, self.params, self.solver = robot, params, solver
        self.q_home = np.asarray(q_home, dtype=float)
        if self.q_home.shape != (robot.n,):
            raise InvalidParameterError(f"q_home must have shape ({robot.n},); got {self.q_home.shape}")
        outside = robot.limits.outside(self.q_home)
        if outside:
            raise InvalidParameterError(f"start pose outside the joint ranges at joint(s) {[i + 1 for i in outside]}")
        self.query = query or SegmentPointDistance()
        self.terms = tuple(terms)
        self.state = None  # the robot state of the last step

    def reset(self) -> None:
        self.solver.reset()

    def step(self, q, dq, r, dr, ddr, centres, vel, acc):
        """(ddq, result, qp, pairs) for the measured ``q, dq``, the path sample along the robot's tip axes and the
        obstacles' (K, 3) centres [m], velocities [m/s], accelerations [m/s^2]."""
        state = self.state = self.robot.state(q, dq)  # kept: the loop logs its tip without computing it again
        qp, pairs, _ = build_generic_qp(self.robot, state, self.q_home, r, dr, ddr, centres, vel, acc, self.params,
                                        self.query, self.terms)
        result = self.solver.solve(qp)
        return result.ddq, result, qp, pairs

    def loop_buffers(self, n_obstacles: int):
        """``(ws, pair_out)``: where :meth:`step_into` leaves each step's command, tip and verdict (``ws.x``,
        ``ws.ee``, ``ws.result``, ``ws.avoid``) and every pair's distance (``pair_out[:, 0]``, link-major), for
        ``n_obstacles`` obstacles. A loop asks for them once, before its first step."""

        robot = self.robot
        pairs = self.query.pair_count(robot, n_obstacles)
        self.ws = StepWorkspace(robot.n, n_obstacles, self.params.avoidance, tracking=len(robot.tip_axes),
                                links=robot.n_links, pairs=pairs)
        self._pair_out = np.full((pairs, PAIR_COLUMNS), np.inf)
        self._tip_axes = list(robot.tip_axes)
        return self.ws, self._pair_out

    def step_into(self, q, dq, target, motion, orientation) -> None:
        """The loops' step (as a compiled controller's, :class:`~sim.mujoco_step.CompiledArmController`): :meth:`step`
        with ``target`` (3, m) its ``r, dr, ddr`` and ``motion`` (4, K, 3) the obstacles' centres, velocities,
        accelerations and spins, ``orientation`` (K, 4) their quaternions (given to a query that knows them); the
        outputs into :meth:`loop_buffers`'."""
        query = self.query
        if hasattr(query, "orientation"):
            query.orientation, query.spin = orientation, motion[3]
        ddq, result, _, pairs = self.step(q, dq, target[0], target[1], target[2], motion[0], motion[1], motion[2])
        ws = self.ws
        ws.x[:] = ddq
        ws.ee[:] = self.state.tip()[self._tip_axes]
        ws.result[:] = result.flags()
        if pairs is not None:
            self._pair_out[:, PAIR_DISTANCE] = pairs.distance
