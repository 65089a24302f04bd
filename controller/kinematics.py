"""Kinematics of a planar chain of revolute joints about z: the only place forward kinematics is computed.

Frame: the base joint sits at the world origin, joint ``i`` turns about z, the absolute angle of link ``i``
is ``phi_i = q_0 + ... + q_i``. Link ``i`` is the segment from joint point ``P_i`` to ``P_{i+1}``; a material
point on it is named by ``lam`` in [0, 1]: ``A = P_i + lam (P_{i+1} - P_i)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from armsim.controller.errors import InvalidParameterError


class PlanarChain:
    """A planar serial arm with ``n`` revolute joints.

    Args:
        link_lengths: (n,) link lengths [m], all > 0.
    """

    def __init__(self, link_lengths):
        lengths = np.asarray(link_lengths, dtype=float)
        if lengths.ndim != 1 or lengths.size < 1 or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise InvalidParameterError(f"link_lengths={list(np.atleast_1d(lengths))} must be a list of lengths > 0")
        self.link_lengths = lengths
        self.n = lengths.size

    def state(self, q, dq) -> ChainState:
        """Kinematics at joint angles ``q`` [rad] and velocities ``dq`` [rad/s], both (n,)."""
        return ChainState(self, np.asarray(q, dtype=float), np.asarray(dq, dtype=float))


class ChainState:
    """Joint points, link directions and velocity terms of a chain at one ``(q, dq)``; computed once."""

    __slots__ = ("chain", "q", "dq", "points", "direction", "segment", "omega", "centripetal")

    def __init__(self, chain: PlanarChain, q: np.ndarray, dq: np.ndarray):
        n = chain.n
        if q.shape != (n,) or dq.shape != (n,):
            raise InvalidParameterError(f"q and dq must have shape ({n},); got {q.shape} and {dq.shape}")
        self.chain = chain
        self.q = q
        self.dq = dq
        # direction (n, 2): unit vector of each link; segment (n, 2): P_{i+1} - P_i; points (n+1, 2): joint
        # centres, points[n] the tip; omega (n,): absolute angular velocity of each link; centripetal (n, 2):
        # acceleration of each segment vector when ddq = 0, -omega_i^2 (P_{i+1} - P_i).
        self.direction, self.segment, self.points, self.omega, self.centripetal = _forward(
            q, dq, chain.link_lengths)

    @property
    def ee(self) -> np.ndarray:
        """(2,) end-effector (tip) position [m]."""
        return self.points[-1]

    def material_points(self, links, lam) -> np.ndarray:
        """(M, 2) positions of the material points ``(links[m], lam[m])`` [m]."""
        return self.points[links] + np.asarray(lam)[:, None] * self.segment[links]

    def point_jacobian(self, links, lam) -> np.ndarray:
        """(M, 2, n) Jacobians of the material points ``(links[m], lam[m])``: dA/dq [m/rad].

        Column j is ``z x (A - P_j)`` for joints j <= link, zero beyond.
        """
        links = np.asarray(links, dtype=np.int64).reshape(-1)
        lam = np.asarray(lam, dtype=float).reshape(-1)
        out = np.empty((links.size, 2, self.chain.n))
        for i in range(links.size):
            point_jacobian_into(self.points, links[i], lam[i], out[i])
        return out

    def point_jdot_dq(self, links, lam) -> np.ndarray:
        """(M, 2) the term ``dJ/dt dq`` of the material points ``(links[m], lam[m])`` [m/s^2]."""
        links = np.asarray(links, dtype=np.int64).reshape(-1)
        lam = np.asarray(lam, dtype=float).reshape(-1)
        out = np.empty((links.size, 2))
        for i in range(links.size):
            out[i] = point_jdot_dq(self.centripetal, links[i], lam[i])
        return out

    def ee_jacobian(self) -> np.ndarray:
        """(2, n) Jacobian of the tip [m/rad]."""
        out = np.empty((2, self.chain.n))
        point_jacobian_into(self.points, self.chain.n - 1, 1.0, out)
        return out

    def ee_jdot_dq(self) -> np.ndarray:
        """(2,) ``dJ/dt dq`` of the tip [m/s^2]."""
        return self.centripetal.sum(axis=0)


@njit(cache=True)
def _forward(q, dq, lengths):  # pragma: no cover - compiled
    """Link directions, segments, joint points, link angular velocities and centripetal terms (see ChainState)."""
    n = q.size
    direction = np.empty((n, 2))
    segment = np.empty((n, 2))
    points = np.zeros((n + 1, 2))
    omega = np.empty(n)
    centripetal = np.empty((n, 2))
    phi = 0.0
    w = 0.0
    for i in range(n):
        phi += q[i]
        w += dq[i]
        direction[i, 0] = np.cos(phi)
        direction[i, 1] = np.sin(phi)
        segment[i, 0] = lengths[i] * direction[i, 0]
        segment[i, 1] = lengths[i] * direction[i, 1]
        points[i + 1, 0] = points[i, 0] + segment[i, 0]
        points[i + 1, 1] = points[i, 1] + segment[i, 1]
        omega[i] = w
        centripetal[i, 0] = -w * w * segment[i, 0]
        centripetal[i, 1] = -w * w * segment[i, 1]
    return direction, segment, points, omega, centripetal


@njit(cache=True)
def point_jacobian_into(points, link, lam, out):  # pragma: no cover - compiled
    """Write the (2, n) Jacobian of material point ``(link, lam)`` into ``out``: column j is z x (A - P_j)."""
    n = out.shape[1]
    ax = points[link, 0] + lam * (points[link + 1, 0] - points[link, 0])
    ay = points[link, 1] + lam * (points[link + 1, 1] - points[link, 1])
    for j in range(n):
        if j <= link:
            out[0, j] = -(ay - points[j, 1])
            out[1, j] = ax - points[j, 0]
        else:
            out[0, j] = 0.0
            out[1, j] = 0.0


@njit(cache=True)
def point_jdot_dq(centripetal, link, lam):  # pragma: no cover - compiled
    """(2,) ``dJ/dt dq`` of material point ``(link, lam)``: the links before it plus ``lam`` of its own."""
    out = np.zeros(2)
    for i in range(link):
        out[0] += centripetal[i, 0]
        out[1] += centripetal[i, 1]
    out[0] += lam * centripetal[link, 0]
    out[1] += lam * centripetal[link, 1]
    return out
