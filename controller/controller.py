"""The controller: builds the step's QP from its pieces, hands it to a solver, returns ddq and diagnostics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from controller.errors import InvalidParameterError
from controller.geometry import NearestPoints, _nearest_points
from controller.kinematics import ChainState, PlanarChain, point_jacobian_into
from controller.params import Params
from controller.problem import QP, ObstacleState, PathSample
from controller.solvers.base import Solver, SolverResult
from controller.terms.bicriteria import bicriteria_objective
from controller.terms.joint_bounds import _bounds
from controller.terms.obstacle import _barrier_rows
from controller.terms.tracking import _feedback


def build_qp(state: ChainState, q_home: np.ndarray, target: PathSample, obstacles: ObstacleState,
             params: Params) -> tuple[QP, NearestPoints, bool]:
    """Assemble the step's QP from its terms, without solving it.

    The terms are the functions of :mod:`controller.terms` (each usable on its own); this calls their compiled
    kernels in one go (:func:`_assemble`), which is what the 1 ms loop needs.

    Returns:
        (qp, near, bounds_crossed): the QP; nearest points of every link to every obstacle (computed even with
        avoidance off, for the log); whether a joint's bounds crossed and were resolved (see
        :func:`~controller.terms.acceleration_bounds`).
    """
    p = params
    avoid = p.avoidance and obstacles.pos.shape[0] > 0
    H, c = bicriteria_objective(state.q, q_home, params)
    (A, b, G, h, lo, hi, crossed, lam, point, distance, normal) = _assemble(
        state.points, state.direction, state.omega, state.centripetal, state.q, state.dq, target.r, target.dr,
        target.ddr, np.ascontiguousarray(obstacles.pos, dtype=float).reshape(-1, 2),
        np.ascontiguousarray(obstacles.vel, dtype=float).reshape(-1, 2),
        np.ascontiguousarray(obstacles.acc, dtype=float).reshape(-1, 2), avoid, p.beta, p.gamma,
        p.q_limit, p.dq_limit, p.ddq_limit, p.kappa1, p.kappa2, p.vartheta, p.angle_damping, p.safety_distance,
        p.k1, p.k2, p.barrier == "exact")
    near = NearestPoints(lam=lam, point=point, distance=distance, normal=normal)
    return QP(H=H, c=c, A=A, b=b, G=G, h=h, lo=lo, hi=hi), near, bool(crossed)


@njit(cache=True)
def _assemble(points, direction, omega, centripetal, q, dq, r, dr, ddr, pos, vel, acc, avoid, beta, gamma, q_limit,
              dq_limit, ddq_limit, kappa1, kappa2, vartheta, damping, safety, k1, k2,
              sliding):  # pragma: no cover - compiled
    """The compiled terms' kernels in one call: tracking rows, bounds, nearest points, barriers."""
    n = q.size
    A = np.empty((2, n))
    point_jacobian_into(points, n - 1, 1.0, A)
    b = _feedback(A, dq, points[n], centripetal, r, dr, ddr, beta, gamma)
    lo, hi, crossed = _bounds(q, dq, q_limit, dq_limit, ddq_limit, kappa1, kappa2, vartheta, damping)
    lam, point, distance, normal = _nearest_points(points, pos)
    if avoid:
        G, h = _barrier_rows(points, centripetal, direction, omega, dq, lam, normal, distance, vel, acc, safety,
                             k1, k2, sliding)
    else:
        G, h = np.zeros((0, n)), np.zeros(0)
    return A, b, G, h, lo, hi, crossed, lam, point, distance, normal


@dataclass(frozen=True)
class ControlOutput:
    """One control step's command and diagnostics.

    Attributes:
        ddq: (n,) commanded joint accelerations [rad/s^2].
        result: the solver's result (status, residuals, relaxed/infeasible/failed flags).
        near: nearest point and distance of every link to every obstacle.
        qp: the QP that was solved.
        active_rows: (L*K,) obstacle rows holding with equality (within 1e-6), empty with avoidance off.
        bounds_crossed: a joint's acceleration bounds crossed (state past a limit) and were resolved.
        ee: (2,) measured tip position [m].
    """

    ddq: np.ndarray
    result: SolverResult
    near: NearestPoints
    qp: QP
    active_rows: np.ndarray
    bounds_crossed: bool
    ee: np.ndarray


class Controller:
    """Acceleration-level, obstacle-avoiding controller of a planar redundant arm.

    Args:
        chain: the arm's kinematics.
        params: parameters (paper's defaults).
        solver: any :class:`~controller.solvers.Solver`.
        q_home: (n,) the pose repetitive motion returns to, ``q(0)`` [rad].
    """

    def __init__(self, chain: PlanarChain, params: Params, solver: Solver, q_home):
        self.chain = chain
        self.params = params
        self.solver = solver
        self.q_home = np.asarray(q_home, dtype=float)
        if self.q_home.shape != (chain.n,):
            raise InvalidParameterError(f"q_home must have shape ({chain.n},); got {self.q_home.shape}")

    def reset(self) -> None:
        """Start a new run (clears the solver's carried state)."""
        self.solver.reset()

    def step(self, q, dq, target: PathSample, obstacles: ObstacleState) -> ControlOutput:
        """The command for measured ``q`` [rad], ``dq`` [rad/s] (n,), the path sample and the obstacles."""
        state = self.chain.state(q, dq)
        qp, near, crossed = build_qp(state, self.q_home, target, obstacles, self.params)
        result = self.solver.solve(qp)
        active = (qp.G @ result.ddq >= qp.h - 1e-6) if qp.h.size else np.zeros(0, dtype=bool)
        return ControlOutput(ddq=result.ddq, result=result, near=near, qp=qp, active_rows=active,
                             bounds_crossed=crossed, ee=state.ee.copy())
