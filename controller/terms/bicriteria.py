"""Bi-criteria objective: minimum acceleration norm plus repetitive motion (DESIGN section 1)."""

from __future__ import annotations

import numpy as np

from controller.params import Params


def bicriteria_objective(q: np.ndarray, q_home: np.ndarray, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """``w1 |ddq|^2 / 2 + w2 |ddq + eta|^2 / 2`` with ``eta = d1 (q - q(0))``; MAN alone is ``w2 = 0``.

    Returns:
        (H, c): Hessian (n, n) ``(w1 + w2) I`` and linear term (n,) ``w2 eta`` of ``1/2 x^T H x + c^T x``.
    """
    eta = params.d1 * (q - q_home)
    return (params.w1 + params.w2) * _identity(q.size), params.w2 * eta


_IDENTITIES: dict[int, np.ndarray] = {}


def _identity(n: int) -> np.ndarray:
    """A shared read-only (n, n) identity (the Hessian's shape never changes within a run)."""
    eye = _IDENTITIES.get(n)
    if eye is None:
        eye = _IDENTITIES[n] = np.eye(n)
        eye.setflags(write=False)
    return eye
