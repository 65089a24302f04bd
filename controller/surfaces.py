"""The distance between two moving convex primitives, and its first and second time derivatives, with the nearest
points sliding over both surfaces.

Each primitive is a *core* swept by a ball of radius ``rho``: a sphere is a point (``rho`` its radius), a capsule a
segment; a box, a cylinder, an ellipsoid and a mesh (its convex hull, as MuJoCo collides it) are their own core
(``rho = 0``). The distance of two primitives is the distance of their cores less both radii, so it has the cores'
derivatives. At the nearest points each core is on a *feature* with ``k`` free parameters ``s``: a point, a
segment's end or a hull's vertex (0), a segment's inside, a box or hull edge or a cylinder's rim (1), a box or hull
face, a cylinder's side or cap, an ellipsoid (2). With ``f(s, t)`` the distance of the two material points named by
``s`` (``s = (s_A, s_B)``), the true distance is ``D(t) = min_s f(s, t)``, and at the
minimum (envelope theorem)::

    D' = f_t = n . (v_A - v_B)
    D'' = f_tt - f_ts^T f_ss^-1 f_st

where ``f_tt = n . (a_A - a_B) + |P (v_A - v_B)|^2 / D`` is the material points' own second derivative
(``P = I - n n^T``) and the second term is what the sliding of the nearest points takes off. The feature
parametrisations and their first and second derivatives in ``s`` are analytic (never a difference of a
distance).

The materials' motion comes from callables, so the same code serves a robot's link (velocity ``J dq``, acceleration
``Jdot dq`` at ``ddq = 0``: the row's ``n^T J ddq`` part is added by the caller) and a rigid obstacle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from armsim.controller.errors import InvalidParameterError
from armsim.controller.hull import MESH_TOLERANCE, mesh_feature

#: Kinds of primitive, MuJoCo's sizes: sphere (r), capsule (r, half length), cylinder (r, half height),
#: box (three half sizes), ellipsoid (three radii); a mesh by its hull's face planes (``Primitive.planes``). Local
#: frames as MuJoCo's: capsule and cylinder along z, a mesh in its geom's frame.
KINDS = ("sphere", "capsule", "cylinder", "box", "ellipsoid", "mesh")

#: A point is on a face, an edge or a rim when within this of it [m] (MuJoCo's nearest points on its analytic
#: pairs are exact to rounding; on its convex solver to its tolerance).
FEATURE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Primitive:
    """A primitive of ``kind`` with MuJoCo's ``size``, at ``position`` (3,) with ``rotation`` (3, 3) (columns:
    local axes in the world); a mesh also has ``planes``, its convex hull's (P, 4) face planes in its local frame
    (:func:`~controller.hull.hull_planes`)."""

    kind: str
    size: tuple
    position: np.ndarray
    rotation: np.ndarray
    planes: np.ndarray | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidParameterError(f"primitive kind {self.kind!r}; allowed: {', '.join(KINDS)}")
        if self.kind == "mesh" and (self.planes is None or np.shape(self.planes)[0] < 4):
            raise InvalidParameterError("a mesh primitive needs the face planes of its hull (at least 4)")

    @property
    def rho(self) -> float:
        """Radius of the ball that sweeps the core."""
        return float(self.size[0]) if self.kind in ("sphere", "capsule") else 0.0


@dataclass(frozen=True)
class Motion:
    """How a primitive's material points move now: ``velocity(x)`` [m/s] and ``acceleration(x)`` [m/s^2] of the
    point at world ``x``, and the body's angular velocity ``omega`` (3,) [rad/s]."""

    velocity: Callable[[np.ndarray], np.ndarray]
    acceleration: Callable[[np.ndarray], np.ndarray]
    omega: np.ndarray


def cross(a, b) -> np.ndarray:
    """The cross product of two 3-vectors (``np.cross`` is general and several times slower on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def skew(a) -> np.ndarray:
    """(3, 3) matrix of ``x -> a x x``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_motion(origin, velocity, acceleration, omega, alpha=(0.0, 0.0, 0.0)) -> Motion:
    """A rigid body's motion from its origin's velocity and acceleration and its angular velocity and
    acceleration (world frame)."""
    origin, v, a = (np.asarray(x, dtype=float) for x in (origin, velocity, acceleration))
    w, al = np.asarray(omega, dtype=float), np.asarray(alpha, dtype=float)
    if not (w.any() or al.any()):  # a translating body: every point moves alike
        return Motion(velocity=lambda x: v, acceleration=lambda x: a, omega=w)
    return Motion(velocity=lambda x: v + cross(w, x - origin),
                  acceleration=lambda x: a + cross(al, x - origin) + cross(w, cross(w, x - origin)),
                  omega=w)


def _feature(shape: Primitive, core_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The feature of ``shape``'s core at the local point ``core_local``, as the derivatives of its
    parametrisation ``x(s)`` (local frame, ``x(0) = core_local``) at ``s = 0``: ``(dx/ds (3, k), d2x/ds2 (3, k,
    k))`` for its ``k`` free parameters (all analytic)."""
    p = np.asarray(core_local, dtype=float)
    kind, size = shape.kind, shape.size
    tol = FEATURE_TOLERANCE
    if kind == "sphere":
        return _NONE
    if kind == "mesh":  # a face, an edge or a vertex of the hull: flat
        d1 = np.zeros((3, 2))
        k = mesh_feature(np.asarray(shape.planes, dtype=float), p, MESH_TOLERANCE, d1)
        return d1[:, :k], np.zeros((3, k, k))
    if kind == "capsule":  # the segment along z, or one of its ends
        return _NONE if abs(p[2]) >= size[1] - tol else (_AXES[:, 2:], np.zeros((3, 1, 1)))
    if kind == "box":  # free along every axis whose face the point is not on: a face, an edge or a corner
        free = [i for i in range(3) if abs(abs(p[i]) - size[i]) >= tol]
        return _AXES[:, free], np.zeros((3, len(free), len(free)))
    if kind == "cylinder":
        radius, half = size[0], size[1]
        on_side = abs(np.hypot(p[0], p[1]) - radius) < tol
        on_cap = abs(abs(p[2]) - half) < tol
        if not on_side:  # a cap's inside: free in x and y
            return _AXES[:, :2], np.zeros((3, 2, 2))
        theta = np.arctan2(p[1], p[0])
        c, si = np.cos(theta), np.sin(theta)
        around = np.array([-radius * si, radius * c, 0.0])  # d/dtheta of (r cos, r sin, z)
        inward = np.array([-radius * c, -radius * si, 0.0])  # d2/dtheta2
        if on_cap:  # the rim: the angle alone
            return around[:, None], inward[:, None, None]
        d2 = np.zeros((3, 2, 2))
        d2[:, 0, 0] = inward
        return np.column_stack([around, _AXES[:, 2]]), d2  # the side: angle and height
    # ellipsoid: x(s) = radii * u / |u| with u = u0 + s1 e1 + s2 e2 (u0 the unit direction of p / radii, e1, e2
    # unit and normal to it and each other): at s = 0, d(u/|u|)/ds_i = e_i and d2(u/|u|)/ds_i ds_j = -u0 delta_ij.
    radii = np.asarray(size[:3], dtype=float)
    u0 = p / radii
    u0 = u0 / np.sqrt(u0 @ u0)
    e1 = cross(u0, [1.0, 0.0, 0.0] if abs(u0[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.sqrt(e1 @ e1)
    e2 = cross(u0, e1)
    d2 = np.zeros((3, 2, 2))
    d2[:, 0, 0] = d2[:, 1, 1] = -radii * u0
    return np.column_stack([radii * e1, radii * e2]), d2


_AXES = np.eye(3)
_NONE = (np.zeros((3, 0)), np.zeros((3, 0, 0)))


@dataclass(frozen=True)
class DistanceRates:
    """The distance of two primitives now and its rates.

    Attributes:
        distance: surface to surface [m]. rate: its first derivative [m/s]. drift: its second derivative less
            ``n . a_A`` of the part of A's acceleration the caller adds (for a robot link: ``n^T J ddq``) [m/s^2].
        normal: (3,) unit vector from B's nearest point to A's. point_a, point_b: (3,) the cores' nearest points
            (the material points whose Jacobian the caller needs) [m]. sliding: the correction
            ``f_ts^T f_ss^-1 f_st`` that the drift already contains [m/s^2].
    """

    distance: float
    rate: float
    drift: float
    normal: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    sliding: float


def distance_rates(a: Primitive, b: Primitive, surface_a, surface_b, motion_a: Motion, motion_b: Motion,
                   sliding: bool = True, overlap: bool = False) -> DistanceRates:
    """Rates of the distance between ``a`` and ``b`` whose nearest surface points are ``surface_a``,
    ``surface_b`` (world, e.g. MuJoCo's ``mj_geomDistance`` ``fromto``), moving by ``motion_a``, ``motion_b``.

    ``motion_a.acceleration`` is the acceleration of A's material points without the part the caller adds; for
    a rigid obstacle ``b`` it is the whole acceleration. With ``sliding`` False the drift is the material points'
    own (``f_tt``), which skips the features: for a pair so far apart that its row cannot bind. ``overlap``: the
    surfaces overlap (MuJoCo's distance is negative, its points crossed over), as
    :func:`~controller.surface_kernel.pair_rates` takes it: the normal the other way, the distance minus the depth,
    and beyond the core radii no curvature term nor sliding correction.
    """
    surface_a, surface_b = np.asarray(surface_a, dtype=float), np.asarray(surface_b, dtype=float)
    gap = surface_a - surface_b
    surface = float(np.sqrt(gap @ gap))
    if surface <= 0.0:
        raise InvalidParameterError("the primitives touch or overlap: no distance rates")
    n = -gap / surface if overlap else gap / surface
    core_a, core_b = surface_a + a.rho * n, surface_b - b.rho * n
    between = core_a - core_b
    f = float(np.sqrt(between @ between))
    crossed = overlap and a.rho + b.rho <= surface  # the core points have crossed over too
    dv = motion_a.velocity(core_a) - motion_b.velocity(core_b)
    rate = float(n @ dv)
    across = dv - rate * n  # P dv, P = I - n n^T
    f_tt = float(n @ (motion_a.acceleration(core_a) - motion_b.acceleration(core_b)))
    if not crossed:
        f_tt += float(across @ across) / f
    correction = 0.0
    if sliding and not crossed:
        da1, da2 = _feature(a, a.rotation.T @ (core_a - a.position))
        db1, db2 = _feature(b, b.rotation.T @ (core_b - b.position))
        ka, kb = da1.shape[1], db1.shape[1]
        if ka + kb:
            # Columns of dDelta/ds (world): A's parameters with +, B's with -; and their d/dt.
            wa, wb = a.rotation @ da1, b.rotation @ db1
            ds = np.hstack([wa, -wb])  # (3, k)
            dts = np.hstack([skew(motion_a.omega) @ wa, -(skew(motion_b.omega) @ wb)])
            f_ts = n @ dts + across @ ds / f  # (k,)
            f_ss = (ds.T @ ds - np.outer(n @ ds, n @ ds)) / f  # ds^T P ds / f
            f_ss[:ka, :ka] += np.einsum("i,ikl->kl", a.rotation.T @ n, da2)  # n . d2(Delta)/ds2, block by block
            f_ss[ka:, ka:] -= np.einsum("i,ikl->kl", b.rotation.T @ n, db2)
            correction = float(f_ts @ np.linalg.lstsq(f_ss, f_ts, rcond=1e-10)[0])
    return DistanceRates(distance=-surface if overlap else surface, rate=rate, drift=f_tt - correction, normal=n,
                         point_a=core_a, point_b=core_b, sliding=correction)
