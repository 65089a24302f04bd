"""The exact QP through qpsolvers (OSQP by default), relaxing what must give when the hard QP is infeasible."""

from __future__ import annotations

import math
import warnings

import numpy as np

from armsim.controller.errors import SolverError, SolverNotFoundError
from armsim.controller.problem import QP
from armsim.controller.solvers.base import Duals, Solver, SolverResult, clip_and_score, residuals
from armsim.controller.solvers.daqp_native import NativeRelaxedDAQP, native_daqp
from armsim.controller.workspace import StepWorkspace, stack_constraints

#: Settings per backend, tight enough for a cross-check against the neural dynamics (OSQP's default is 1e-3).
TIGHT_SETTINGS = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "eps_prim_inf": 1e-7, "max_iter": 200000, "polishing": True,
             "raise_error": False},
    "daqp": {},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "quadprog": {},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "highs": {},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
}

#: A hard QP's answer whose tracking residual is above this [m/s^2] does not count as solved.
EQUALITY_TOLERANCE = 1e-6

#: How much heavier an obstacle-row violation weighs than a tracking-row slack, in the last-resort problem.
OBSTACLE_PRIORITY = 1e3


def installed_qp_solvers() -> list[str]:
    """Names of the qpsolvers backends installed here."""
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


class QPSolver(Solver):
    """Solves the step's QP exactly with a qpsolvers backend, in order of priority:

    1. the hard QP (tracking equalities, obstacle rows, joint bounds);
    2. if it is infeasible: tracking relaxed by a slack ``s`` with ``A x - s = b``, cost ``relax_weight |s|^2/2``;
       obstacle rows and joint bounds hard (status ``"relaxed"``);
    3. if that is infeasible too: obstacle rows softened by ``t >= 0`` with ``G x - t <= h``, weighted
       ``OBSTACLE_PRIORITY`` times heavier than the tracking slack; joint bounds stay hard, so this problem is
       always feasible (status ``"infeasible"``, the violation is reported).

    If the backend itself fails, the command is the braking fallback ``clip(0, lo, hi)`` and the result says
    ``failed``: never a silent zero.

    Args:
        backend: qpsolvers name (``osqp``, ``daqp``, ``proxqp``, ``quadprog``, ...).
        relax_weight: weight of the tracking slack.
        options: backend settings, merged over :data:`TIGHT_SETTINGS`.
    """

    def __init__(self, backend: str = "osqp", relax_weight: float = 1e6, **options):
        installed = installed_qp_solvers()
        if backend not in installed:
            raise SolverNotFoundError(
                f"QP solver {backend!r} is not installed; installed: {', '.join(installed) or 'none'} "
                f"(install more with e.g. `pip install qpsolvers[{backend}]` or `pip install {backend}`)")
        self.backend = backend
        self.name = f"qp:{backend}"
        self.relax_weight = relax_weight
        self.options = {**TIGHT_SETTINGS.get(backend, {}), **options}

    def _solve(self, H, c, G, h, A, b, lo, hi):
        """One QP through the backend: the solution, or None when it found none (infeasible or failed)."""
        import qpsolvers

        problem = qpsolvers.Problem(H, c, G if G.size else None, h if h.size else None,
                                    A if A.size else None, b if b.size else None, lo, hi)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # status chatter ("primal infeasible"): the result says it
                solution = qpsolvers.solve_problem(problem, solver=self.backend, **self.options)
        except Exception:  # noqa: BLE001 - a backend error must become a recorded failure, not a crash
            return None
        if not solution.found or solution.x is None or not np.all(np.isfinite(solution.x)):
            return None
        self._multipliers = (solution.y, solution.z, solution.z_box)
        return solution.x

    def _duals(self, n: int, m: int, r: int) -> Duals | None:
        """The multipliers of the last problem solved, cut to the QP's own rows and variables (a relaxed problem's
        rows are the QP's rows, its first ``n`` variables the QP's)."""
        eq, ineq, box = getattr(self, "_multipliers", (None, None, None))
        if (m and eq is None) or (r and ineq is None) or box is None:
            return None
        return Duals(eq=np.array(eq[:m] if m else np.zeros(0), dtype=float),
                     ineq=np.array(ineq[:r] if r else np.zeros(0), dtype=float),
                     box=np.array(box[:n], dtype=float))

    def solve(self, qp: QP) -> SolverResult:
        n, m, r = qp.c.size, qp.b.size, qp.h.size
        self._multipliers = (None, None, None)
        x = self._solve(qp.H, qp.c, qp.G, qp.h, qp.A, qp.b, qp.lo, qp.hi)
        status = "optimal"
        if x is not None and residuals(qp, x)[0] > EQUALITY_TOLERANCE:
            x = None  # reported found but does not meet the equalities: treat as infeasible
        if x is None and m:
            status = "relaxed"
            H = np.zeros((n + m, n + m))
            H[:n, :n] = qp.H
            H[n:, n:] = self.relax_weight * np.eye(m)
            c = np.concatenate([qp.c, np.zeros(m)])
            A = np.hstack([qp.A, -np.eye(m)])
            G = np.hstack([qp.G, np.zeros((r, m))])
            lo = np.concatenate([qp.lo, np.full(m, -np.inf)])
            hi = np.concatenate([qp.hi, np.full(m, np.inf)])
            z = self._solve(H, c, G, qp.h, A, qp.b, lo, hi)
            x = None if z is None else z[:n]
        if x is None and r:
            status = "infeasible"
            size = n + m + r
            H = np.zeros((size, size))
            H[:n, :n] = qp.H
            H[n:n + m, n:n + m] = self.relax_weight * np.eye(m)
            H[n + m:, n + m:] = self.relax_weight * OBSTACLE_PRIORITY * np.eye(r)
            c = np.concatenate([qp.c, np.zeros(m + r)])
            A = np.hstack([qp.A, -np.eye(m), np.zeros((m, r))])
            G = np.hstack([qp.G, np.zeros((r, m)), -np.eye(r)])
            lo = np.concatenate([qp.lo, np.full(m, -np.inf), np.zeros(r)])
            hi = np.concatenate([qp.hi, np.full(m + r, np.inf)])
            z = self._solve(H, c, G, qp.h, A, qp.b, lo, hi)
            x = None if z is None else z[:n]
        if x is None:
            fallback = np.clip(np.zeros(n), qp.lo, qp.hi)
            tracking, violation = residuals(qp, fallback)
            return SolverResult(fallback, "failed", tracking, violation, relaxed=True, failed=True)
        # Clipping removes the backend's tolerance-sized bound excess.
        x = np.array(x, dtype=float)
        tracking, violation = clip_and_score(x, qp.lo, qp.hi, qp.A, qp.b, qp.G, qp.h, x)
        return SolverResult(ddq=x, status=status, tracking_residual=tracking, obstacle_violation=violation,
                            relaxed=status != "optimal", infeasible=status == "infeasible", duals=self._duals(n, m, r))


class DAQPSolver(QPSolver):
    """:class:`QPSolver` with DAQP called directly (same problem, same relaxations), without qpsolvers' per-call
    conversions: the benchmark's fast exact path. ``make_solver("qp", params, "daqp")`` uses it."""

    def __init__(self, relax_weight: float = 1e6, **options):
        super().__init__("daqp", relax_weight=relax_weight, **options)
        self.reset()

    def _solve(self, H, c, G, h, A, b, lo, hi):
        n, r, m = lo.size, h.size, b.size
        rows, upper, lower = np.empty((r + m, n)), np.empty(n + r + m), np.empty(n + r + m)
        stack_constraints(G, h, A, b, lo, hi, rows, upper, lower)
        sense = np.zeros(n + r + m, dtype=np.intc)
        sense[n + r:] = 5  # equality rows
        return self._daqp(H, c, rows, upper, lower, sense)

    def _daqp(self, H, c, rows, upper, lower, sense):
        """DAQP on the stacked form: the solution, or None when it found none."""
        import daqp

        n, m = c.size, int(np.count_nonzero(sense == 5))  # before the call: DAQP may write into ``sense``
        r = rows.shape[0] - m
        try:
            x, _, exitflag, info = daqp.solve(H, c, rows, upper, lower, sense, **self.options)
        except Exception:  # noqa: BLE001 - a backend error must become a recorded failure, not a crash
            return None
        if exitflag <= 0 or not math.isfinite(x.dot(x)):
            return None
        # DAQP's multipliers, H x + c + M^T lam = 0 over its stacked rows M: the bounds, then G, then A.
        lam = np.asarray(info.get("lam", ()), dtype=float)
        self._multipliers = (lam[n + r:], lam[n:n + r], lam[:n]) if lam.size == n + r + m else (None, None, None)
        return x

    def reset(self) -> None:
        # DAQP's C entry point bound to the loop's workspace, for its QP and its relaxed QP (daqp_native)
        self._bound = self._native = self._relaxed = self._soft = None

    def solve_into(self, ws: StepWorkspace) -> None:
        # The hard QP straight from the workspace's stacked form through DAQP's C entry point, when it passed its
        # self-check; otherwise, and for the relaxations (rare), through solve().
        # The relaxed QP (no solution with exact tracking) and the fully relaxed one (obstacle rows too: an arm
        # that cannot keep every row, as after a contact) go the same native way; the wrapper's path is left for a
        # native call that found nothing.
        if self._bound is not ws:
            self._bound, self._native = ws, native_daqp(ws)
            native = self._native is not None and ws.b.size and not self.options
            self._relaxed = NativeRelaxedDAQP(self._native.function, ws, self.relax_weight) if native else None
            self._soft = (NativeRelaxedDAQP(self._native.function, ws, self.relax_weight, OBSTACLE_PRIORITY)
                          if native and ws.h.size else None)
        if self._native is not None and self._native.solve(EQUALITY_TOLERANCE):
            return
        if self._relaxed is not None and self._relaxed.solve():
            return
        if self._soft is not None and self._soft.solve():
            return
        super().solve_into(ws)


def minimum_obstacle_violation(qp: QP) -> float:
    """The smallest largest obstacle-row violation [m/s^2] any acceleration within the joint bounds can reach.

    0 when the obstacle rows and the bounds are jointly feasible (tracking ignored). Solved as
    ``min |t|^2 / 2 + 1e-9 |x|^2 / 2`` subject to ``G x - t <= h``, ``t >= 0``, ``lo <= x <= hi``.
    """
    n, r = qp.c.size, qp.h.size
    if r == 0:
        return 0.0
    solver = DAQPSolver() if "daqp" in installed_qp_solvers() else QPSolver("osqp")
    H = np.diag(np.concatenate([np.full(n, 1e-9), np.ones(r)]))
    G = np.hstack([qp.G, -np.eye(r)])
    lo = np.concatenate([qp.lo, np.zeros(r)])
    hi = np.concatenate([qp.hi, np.full(r, np.inf)])
    z = solver._solve(H, np.zeros(n + r), G, qp.h, np.zeros((0, n + r)), np.zeros(0), lo, hi)
    if z is None:
        raise SolverError("the minimum-violation problem failed (it is always feasible: a backend error)")
    x = np.minimum(np.maximum(z[:n], qp.lo), qp.hi)
    return residuals(qp, x)[1]
