"""Primal-dual neural dynamics (the paper's recurrent network, DESIGN eq. 21), run in the robot's time."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controller.errors import InvalidParameterError
from controller.problem import QP
from controller.solvers.base import Solver, SolverResult, residuals


class NeuralDynamicsSolver(Solver):
    """State ``(x, lam1, lam2)``, carried over from one control step to the next:

    - ``eps dx/dt    = -x + P_box((-c + A^T lam1 - G^T lam2) / s)``  (``H = s I``; ``P_box`` clips to [lo, hi])
    - ``eps dlam1/dt = b - A x``  (stable sign; the paper prints ``A x - b``, which diverges)
    - ``eps dlam2/dt = max(G x - h + lam2, 0) - lam2``

    Each control step of length ``dt`` is integrated in ``substeps`` sub-steps with the QP held fixed: ``x``
    relaxes exactly towards its target (``x <- u + (x - u) exp(-h / eps)``), then the multipliers take an Euler
    step with the new ``x``. The discrete map has the same fixed points as the ODE (the QP's KKT points).

    Args:
        dt: control step [s].
        eps: network time constant [s].
        substeps: sub-steps per control step.
        relaxed_tolerance: a tracking residual above this counts as relaxed tracking [m/s^2].
        lam1_sign: ``"stable"`` (``b - A x``) or ``"printed"`` (the paper's ``A x - b``, kept to show it diverges).
    """

    name = "rnn"

    def __init__(self, dt: float = 1e-3, eps: float = 0.002, substeps: int = 4,
                 relaxed_tolerance: float = 5e-2, lam1_sign: str = "stable"):
        if lam1_sign not in ("stable", "printed"):
            raise InvalidParameterError(f"lam1_sign={lam1_sign!r}; allowed: 'stable', 'printed'")
        if not (dt > 0 and eps > 0 and int(substeps) == substeps and substeps >= 1):
            raise InvalidParameterError(f"dt={dt!r}, eps={eps!r} must be > 0 and substeps={substeps!r} >= 1")
        self.dt = dt
        self.eps = eps
        self.substeps = int(substeps)
        self.relaxed_tolerance = relaxed_tolerance
        self.sign = 1.0 if lam1_sign == "stable" else -1.0
        self._gain = dt / self.substeps / eps  # sub-step length over eps
        self._decay = math.exp(-self._gain)
        self.reset()

    def reset(self) -> None:
        self.x = None
        self.lam1 = None
        self.lam2 = None

    def _ensure_state(self, qp: QP) -> None:
        n, m, r = qp.c.size, qp.b.size, qp.h.size
        if self.x is None or self.x.size != n or self.lam1.size != m or self.lam2.size != r:
            self.x = np.clip(np.zeros(n), qp.lo, qp.hi)
            self.lam1 = np.zeros(m)
            self.lam2 = np.zeros(r)

    def solve(self, qp: QP) -> SolverResult:
        self._ensure_state(qp)
        scale = 1.0 / qp.H[0, 0]
        lo, hi = qp.lo, qp.hi
        _integrate(self.x, self.lam1, self.lam2, -qp.c * scale, qp.A, qp.b, qp.G, qp.h, lo, hi, scale,
                   self._gain, self._decay, self.sign, self.substeps)
        x = self.x
        if not np.all(np.isfinite(x)):
            # Only the printed (diverging) sign gets here; report it rather than hand back NaN.
            self.reset()
            fallback = np.clip(np.zeros_like(qp.c), lo, hi)
            tracking, violation = residuals(qp, fallback)
            return SolverResult(fallback, "failed", tracking, violation, failed=True)
        ddq = np.minimum(np.maximum(x, lo), hi)  # the network's output, inside this step's physical bounds
        tracking, violation = residuals(qp, ddq)
        relaxed = tracking > self.relaxed_tolerance
        return SolverResult(ddq=ddq, status="settling" if relaxed else "optimal",
                            tracking_residual=tracking, obstacle_violation=violation, relaxed=relaxed)


@njit(cache=True)
def _integrate(x, lam1, lam2, neg_c, A, b, G, h, lo, hi, scale, gain, decay, sign, substeps):  # pragma: no cover
    """Advance the network state (x, lam1, lam2) in place by ``substeps`` sub-steps of ``gain = step / eps``."""
    n, m, r = x.size, b.size, h.size
    for _ in range(substeps):
        for i in range(n):
            drive = neg_c[i]
            for j in range(m):
                drive += scale * A[j, i] * lam1[j]
            for j in range(r):
                drive -= scale * G[j, i] * lam2[j]
            target = min(max(drive, lo[i]), hi[i])  # P_box
            x[i] = target + (x[i] - target) * decay
        for j in range(m):
            error = b[j]
            for i in range(n):
                error -= A[j, i] * x[i]
            lam1[j] += sign * gain * error
        for j in range(r):
            slack = lam2[j] - h[j]
            for i in range(n):
                slack += G[j, i] * x[i]
            lam2[j] += gain * (max(slack, 0.0) - lam2[j])
