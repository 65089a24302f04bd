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
    """

    ddq: np.ndarray
    status: str
    tracking_residual: float
    obstacle_violation: float
    relaxed: bool = False
    infeasible: bool = False
    failed: bool = False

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
