"""The interface every solver of the acceleration QP implements."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numba import njit

from armsim.controller.flags import (
    IS_FAILED,
    IS_INFEASIBLE,
    IS_RELAXED,
    OBSTACLE_VIOLATION,
    RESULT_FIELDS,
    STATUS,
    STATUS_CODES,
    TRACKING_RESIDUAL,
)
from armsim.controller.problem import QP
from armsim.controller.workspace import StepWorkspace


@dataclass(frozen=True)
class Duals:
    """The multipliers of a QP's rows at a solution ``x``: ``H x + c + A^T eq + G^T ineq + box = 0``, with
    ``ineq >= 0`` (0 on a row that does not hold with equality) and ``box > 0`` where ``x`` is at its upper bound,
    ``< 0`` at its lower, 0 in between. (When the exact QP relaxed a row set, these are the multipliers of the
    relaxed problem, for which the same equation holds in ``x``.)

    Attributes:
        eq: (m,) of the equality rows. ineq: (r,) of the inequality rows. box: (n,) of the bounds.
    """

    eq: np.ndarray
    ineq: np.ndarray
    box: np.ndarray


def kkt_residuals(qp: QP, x: np.ndarray, duals: Duals) -> dict:
    """How far ``(x, duals)`` is from the QP's optimality conditions: ``stationarity``
    ``|H x + c + A^T eq + G^T ineq + box|_inf``, ``dual_sign`` the largest wrong-signed multiplier (an inequality's
    below 0, a bound's against the side ``x`` is nearer), ``complementarity`` ``max |ineq_i (G x - h)_i|``."""
    gradient = qp.H @ x + qp.c + qp.A.T @ duals.eq + qp.G.T @ duals.ineq + duals.box
    middle = 0.5 * (qp.lo + qp.hi)
    wrong_box = np.where(x >= middle, np.maximum(-duals.box, 0.0), np.maximum(duals.box, 0.0))
    wrong = max(float(np.max(-duals.ineq, initial=0.0)), float(np.max(wrong_box, initial=0.0)))
    slack = qp.G @ x - qp.h
    return {"stationarity": float(np.max(np.abs(gradient), initial=0.0)), "dual_sign": wrong,
            "complementarity": float(np.max(np.abs(duals.ineq * slack), initial=0.0))}


@dataclass(frozen=True)
class SolverResult:
    """What a solver returns for one control step.

    Attributes:
        ddq: (n,) joint accelerations [rad/s^2], always finite; within ``[qp.lo, qp.hi]`` for every
            solver but the pseudo-inverse baseline, which ignores bounds.
        status: ``"optimal"`` (all rows held), ``"relaxed"`` (tracking rows relaxed), ``"infeasible"``
            (obstacle rows could not all hold with the joint bounds; their violation was minimised),
            ``"settling"`` (neural dynamics not yet at its equilibrium) or ``"failed"`` (solver error; ``ddq`` is
            the braking fallback).
        tracking_residual: ``|A ddq - b|_inf`` [m/s^2].
        obstacle_violation: ``max(G ddq - h, 0)`` [m/s^2], 0 with no rows.
        relaxed: tracking was relaxed (exact QP) or left a residual above the solver's tolerance (network).
        infeasible: the obstacle rows and the joint bounds could not all hold.
        failed: the backend failed; the fallback command was used.
        duals: the rows' multipliers (:class:`Duals`) where the solver has them: the exact QP and the network
            through :meth:`Solver.solve` (the network's are its state, optimal once it has settled); None for the
            pseudo-inverse, a failed step, and the compiled 1 kHz path (:meth:`Solver.solve_into`).
    """

    ddq: np.ndarray
    status: str
    tracking_residual: float
    obstacle_violation: float
    relaxed: bool = False
    infeasible: bool = False
    failed: bool = False
    duals: Duals | None = None

    @classmethod
    def from_flags(cls, ddq: np.ndarray, flags: np.ndarray) -> SolverResult:
        """The result a compiled path wrote as ``ddq`` and ``flags`` (:data:`~controller.flags.RESULT_FIELDS`)."""
        return cls(ddq=ddq, status=STATUS_CODES[int(flags[STATUS])],
                   tracking_residual=float(flags[TRACKING_RESIDUAL]),
                   obstacle_violation=float(flags[OBSTACLE_VIOLATION]), relaxed=bool(flags[IS_RELAXED]),
                   infeasible=bool(flags[IS_INFEASIBLE]), failed=bool(flags[IS_FAILED]))

    def flags(self) -> tuple:
        """This result as :data:`~controller.flags.RESULT_FIELDS` (the inverse of :meth:`from_flags`)."""
        values = {"status": STATUS_CODES.index(self.status), "relaxed": self.relaxed, "infeasible": self.infeasible,
                  "failed": self.failed, "tracking_residual": self.tracking_residual,
                  "obstacle_violation": self.obstacle_violation}
        return tuple(values[field] for field in RESULT_FIELDS)


def residuals(qp: QP, x: np.ndarray) -> tuple[float, float]:
    """``(|A x - b|_inf, max(G x - h, 0))`` of a candidate acceleration."""
    return _residuals(qp.A, qp.b, qp.G, qp.h, x)


@njit(cache=True)
def _residuals(A, b, G, h, x):  # pragma: no cover - compiled
    tracking = 0.0
    for j in range(b.size):
        row = -b[j]
        for i in range(x.size):
            row += A[j, i] * x[i]
        tracking = max(tracking, abs(row))
    violation = 0.0
    for j in range(h.size):
        row = -h[j]
        for i in range(x.size):
            row += G[j, i] * x[i]
        violation = max(violation, row)
    return tracking, violation


@njit(cache=True)
def clip_and_score(x, lo, hi, A, b, G, h, out):  # pragma: no cover - compiled
    """``out = clip(x, lo, hi)``; returns its ``(|A out - b|_inf, max(G out - h, 0))``."""
    for i in range(x.size):
        out[i] = min(max(x[i], lo[i]), hi[i])
    return _residuals(A, b, G, h, out)


class Solver(ABC):
    """Solves one control step's QP. Stateful solvers (the neural dynamics) carry their state over."""

    #: Name used on the command line and in logs.
    name: str = "solver"

    @abstractmethod
    def solve(self, qp: QP) -> SolverResult:
        """The joint accelerations for this control step."""

    def solve_into(self, ws: StepWorkspace) -> None:
        """Solve the QP built in ``ws`` and write the answer into ``ws.x`` and ``ws.result``.

        This is what the controller calls every step. The default goes through :meth:`solve`; solvers with a
        compiled path (the network, DAQP) work on the workspace's arrays directly, with the same result.
        """
        ws.store(self.solve(ws.qp))

    def reset(self) -> None:  # noqa: B027 - stateless solvers have nothing to forget
        """Forget any state carried between steps (new run)."""
