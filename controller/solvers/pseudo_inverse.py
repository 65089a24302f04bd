"""The paper's baseline: ``ddq = pinv(J) b`` (minimum acceleration norm; ignores bounds and obstacles)."""

from __future__ import annotations

import numpy as np

from armsim.controller.problem import QP
from armsim.controller.solvers.base import Solver, SolverResult, residuals


class PseudoInverseSolver(Solver):
    """Least-norm solution of the tracking rows alone."""

    name = "pinv"

    def solve(self, qp: QP) -> SolverResult:
        # pinv(J) b = J^T (J J^T)^-1 b for a full-row-rank J; the pseudo-inverse itself at a singularity.
        A = qp.A
        try:
            x = A.T @ np.linalg.solve(A @ A.T, qp.b)
        except np.linalg.LinAlgError:
            x = np.linalg.pinv(A) @ qp.b
        tracking, violation = residuals(qp, x)
        return SolverResult(ddq=x, status="optimal", tracking_residual=tracking, obstacle_violation=violation)
