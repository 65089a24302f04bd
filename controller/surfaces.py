"""The distance between two moving convex primitives, and its first and second time derivatives, with the nearest
points sliding over both surfaces.

Each primitive is a *core* swept by a ball of radius ``rho``: a sphere is a point (``rho`` its radius), a capsule a
segment; a box, a cylinder and an ellipsoid are their own core (``rho = 0``). The distance of two primitives is the
distance of their cores less both radii, so it has the cores' derivatives. At the nearest points each core is on a
*feature* with ``k`` free parameters ``s``: a point or a segment's end (0), a segment's inside, a box edge or a
cylinder's rim (1), a box face, a cylinder's side or cap, an ellipsoid (2). With ``f(s, t)`` the distance of the two
material points named by ``s`` (``s = (s_A, s_B)``), the true distance is ``D(t) = min_s f(s, t)``, and at the
minimum (envelope theorem)::

    D' = f_t = n . (v_A - v_B)
    D'' = f_tt - f_ts^T f_ss^-1 f_st

where ``f_tt = n . (a_A - a_B) + |P (v_A - v_B)|^2 / D`` is the material points' own second derivative
(``P = I - n n^T``) and the second term is what the sliding of the nearest points takes off. The feature
parametrisations are analytic; their first and second derivatives in ``s`` are taken by central differences of
the parametrisation (smooth: accurate to about 1e-9), never of a distance.

The materials' motion comes from callables, so the same code serves a robot's link (velocity ``J dq``, acceleration
``Jdot dq`` at ``ddq = 0``: the row's ``n^T J ddq`` part is added by the caller) and a rigid obstacle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from armsim.controller.errors import InvalidParameterError

#: Kinds of primitive, MuJoCo's sizes: sphere (r), capsule (r, half length), cylinder (r, half height),
#: box (three half sizes), ellipsoid (three radii). Local frames as MuJoCo's: capsule and cylinder along z.
KINDS = ("sphere", "capsule", "cylinder", "box", "ellipsoid")

#: A point is on a face, an edge or a rim when within this of it [m] (MuJoCo's nearest points on its analytic
#: pairs are exact to rounding; on its convex solver to its tolerance).
FEATURE_TOLERANCE = 1e-6
_STEP = 1e-5  # for the parametrisations' derivatives [m or rad]


@dataclass(frozen=True)
class Primitive:
    """A primitive of ``kind`` with MuJoCo's ``size``, at ``position`` (3,) with ``rotation`` (3, 3) (columns:
    local axes in the world)."""

    kind: str
    size: tuple
    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidParameterError(f"primitive kind {self.kind!r}; allowed: {', '.join(KINDS)}")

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


def rigid_motion(origin, velocity, acceleration, omega, alpha=(0.0, 0.0, 0.0)) -> Motion:
    """A rigid body's motion from its origin's velocity and acceleration and its angular velocity and
    acceleration (world frame)."""
    origin, v, a = (np.asarray(x, dtype=float) for x in (origin, velocity, acceleration))
    w, al = np.asarray(omega, dtype=float), np.asarray(alpha, dtype=float)
    return Motion(velocity=lambda x: v + np.cross(w, x - origin),
                  acceleration=lambda x: a + np.cross(al, x - origin) + np.cross(w, np.cross(w, x - origin)),
                  omega=w)


def _feature(shape: Primitive, core_local: np.ndarray):
    """The feature of ``shape``'s core at the local point ``core_local``: ``x(s) -> local point`` with
    ``x(0) = core_local``, and its number of free parameters."""
    p = np.asarray(core_local, dtype=float)
    kind, size = shape.kind, np.asarray(shape.size, dtype=float)
    tol = FEATURE_TOLERANCE
    if kind == "sphere":
        return (lambda s: np.zeros(3)), 0
    if kind == "capsule":
        half = size[1]
        if abs(p[2]) >= half - tol:
            return (lambda s: np.array([0.0, 0.0, np.sign(p[2]) * half])), 0
        return (lambda s: np.array([0.0, 0.0, p[2] + s[0]])), 1
    if kind == "box":
        on = [abs(abs(p[i]) - size[i]) < tol for i in range(3)]
        free = [i for i in range(3) if not on[i]]
        corner = np.where(on, np.sign(p) * size, p)

        def box_point(s, free=free, corner=corner):
            x = corner.copy()
            for j, axis in enumerate(free):
                x[axis] += s[j]
            return x

        return box_point, len(free)
    if kind == "cylinder":
        radius, half = size[0], size[1]
        on_side = abs(np.hypot(p[0], p[1]) - radius) < tol
        on_cap = abs(abs(p[2]) - half) < tol
        theta = np.arctan2(p[1], p[0])
        if on_side and on_cap:  # the rim
            z = np.sign(p[2]) * half
            return (lambda s: np.array([radius * np.cos(theta + s[0]), radius * np.sin(theta + s[0]), z])), 1
        if on_side:
            return (lambda s: np.array([radius * np.cos(theta + s[0]), radius * np.sin(theta + s[0]),
                                        p[2] + s[1]])), 2
        return (lambda s: np.array([p[0] + s[0], p[1] + s[1], p[2]])), 2
    # ellipsoid: the surface point along a direction u, moved in the plane normal to u0
    radii = size[:3]
    u0 = p / radii
    u0 = u0 / np.linalg.norm(u0)
    e1 = np.cross(u0, [1.0, 0.0, 0.0] if abs(u0[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u0, e1)

    def ellipsoid_point(s):
        u = u0 + s[0] * e1 + s[1] * e2
        return radii * u / np.linalg.norm(u)

    return ellipsoid_point, 2


def _derivatives(x, k: int):
    """(dx/ds (3, k), d2x/ds2 (3, k, k)) at s = 0 by central differences."""
    h = _STEP
    d1 = np.zeros((3, k))
    d2 = np.zeros((3, k, k))
    zero = np.zeros(k)
    x0 = x(zero)
    for i in range(k):
        ei = np.zeros(k)
        ei[i] = h
        d1[:, i] = (x(ei) - x(-ei)) / (2 * h)
        d2[:, i, i] = (x(ei) - 2 * x0 + x(-ei)) / (h * h)
        for j in range(i):
            ej = np.zeros(k)
            ej[j] = h
            d2[:, i, j] = d2[:, j, i] = (x(ei + ej) - x(ei - ej) - x(-ei + ej) + x(-ei - ej)) / (4 * h * h)
    return d1, d2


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
                   sliding: bool = True) -> DistanceRates:
    """Rates of the distance between ``a`` and ``b`` whose nearest surface points are ``surface_a``,
    ``surface_b`` (world, e.g. MuJoCo's ``mj_geomDistance`` ``fromto``), moving by ``motion_a``, ``motion_b``.

    ``motion_a.acceleration`` is the acceleration of A's material points without the part the caller adds; for
    a rigid obstacle ``b`` it is the whole acceleration. Penetrating pairs (a negative distance) are refused.
    With ``sliding`` False the drift is the material points' own (``f_tt``), which skips the features: for a
    pair so far apart that its row cannot bind.
    """
    surface_a, surface_b = np.asarray(surface_a, dtype=float), np.asarray(surface_b, dtype=float)
    gap = surface_a - surface_b
    surface = float(np.linalg.norm(gap))
    if surface <= 0.0:
        raise InvalidParameterError("the primitives touch or overlap: no distance rates")
    n = gap / surface
    core_a, core_b = surface_a + a.rho * n, surface_b - b.rho * n
    f = float(np.linalg.norm(core_a - core_b))
    P = np.eye(3) - np.outer(n, n)
    dv = motion_a.velocity(core_a) - motion_b.velocity(core_b)
    rate = float(n @ dv)
    f_tt = float(n @ (motion_a.acceleration(core_a) - motion_b.acceleration(core_b))) + float(dv @ P @ dv) / f
    correction = 0.0
    xa, ka = _feature(a, a.rotation.T @ (core_a - a.position)) if sliding else (None, 0)
    xb, kb = _feature(b, b.rotation.T @ (core_b - b.position)) if sliding else (None, 0)
    if ka + kb:
        k = ka + kb
        da1, da2 = _derivatives(xa, ka) if ka else (np.zeros((3, 0)), np.zeros((3, 0, 0)))
        db1, db2 = _derivatives(xb, kb) if kb else (np.zeros((3, 0)), np.zeros((3, 0, 0)))
        # Columns of dDelta/ds (world): A's parameters with +, B's with -.
        ds = np.hstack([a.rotation @ da1, -(b.rotation @ db1)])  # (3, k)
        dts = np.hstack([np.cross(motion_a.omega, (a.rotation @ da1).T).T,
                         -np.cross(motion_b.omega, (b.rotation @ db1).T).T])  # d/ds of dDelta/dt
        dss = np.zeros((3, k, k))
        dss[:, :ka, :ka] = np.einsum("ij,jkl->ikl", a.rotation, da2)
        dss[:, ka:, ka:] = -np.einsum("ij,jkl->ikl", b.rotation, db2)
        f_ts = n @ dts + (P @ dv) @ ds / f  # (k,)
        f_ss = ds.T @ P @ ds / f + np.einsum("i,ikl->kl", n, dss)  # (k, k)
        correction = float(f_ts @ np.linalg.lstsq(f_ss, f_ts, rcond=1e-10)[0])
    return DistanceRates(distance=surface, rate=rate, drift=f_tt - correction, normal=n, point_a=core_a,
                         point_b=core_b, sliding=correction)
