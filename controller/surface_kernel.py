"""The compiled twin of :func:`~controller.surfaces.distance_rates`: the same distance, rates and sliding
correction for many pairs in one call, without a Python call per pair. ``tests/test_surfaces.py`` checks the two
agree on every pair kind it tests.

Each body's motion is rigid and given as a (5, 3) array ``(origin, velocity, acceleration, omega, alpha)``:
the velocity of the material point at ``x`` is ``velocity + omega x (x - origin)``, its acceleration
``acceleration + alpha x r + omega x (omega x r)`` with ``r = x - origin``. Kinds are indices into
:data:`~controller.surfaces.KINDS` (sphere, capsule, cylinder, box, ellipsoid); sizes and frames are MuJoCo's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from armsim.controller.surfaces import FEATURE_TOLERANCE, KINDS

SPHERE, CAPSULE, CYLINDER, BOX, ELLIPSOID = (KINDS.index(k) for k in
                                             ("sphere", "capsule", "cylinder", "box", "ellipsoid"))


@njit(cache=True)
def cross(a, b):  # pragma: no cover - compiled
    """The cross product of two 3-vectors, in compiled code."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _point_motion(motion, x):  # pragma: no cover - compiled
    """(velocity, acceleration) of the material point at ``x``."""
    r = x - motion[0]
    w = motion[3]
    return motion[1] + cross(w, r), motion[2] + cross(motion[4], r) + cross(w, cross(w, r))


@njit(cache=True)
def _feature(kind, size, p, d1, d2):  # pragma: no cover - compiled
    """Fill ``d1`` (3, 3) and ``d2`` (3, 3, 3) with the derivatives of the feature's parametrisation at the local
    core point ``p`` (see :func:`~controller.surfaces._feature`); returns its number of free parameters."""
    tol = FEATURE_TOLERANCE
    d1[:] = 0.0
    d2[:] = 0.0
    if kind == SPHERE:
        return 0
    if kind == CAPSULE:
        if abs(p[2]) >= size[1] - tol:
            return 0
        d1[2, 0] = 1.0
        return 1
    if kind == BOX:
        k = 0
        for i in range(3):
            if abs(abs(p[i]) - size[i]) >= tol:
                d1[i, k] = 1.0
                k += 1
        return k
    if kind == CYLINDER:
        radius, half = size[0], size[1]
        on_side = abs(np.hypot(p[0], p[1]) - radius) < tol
        on_cap = abs(abs(p[2]) - half) < tol
        if not on_side:
            d1[0, 0] = 1.0
            d1[1, 1] = 1.0
            return 2
        theta = np.arctan2(p[1], p[0])
        c, s = np.cos(theta), np.sin(theta)
        d1[0, 0], d1[1, 0] = -radius * s, radius * c
        d2[0, 0, 0], d2[1, 0, 0] = -radius * c, -radius * s
        if on_cap:
            return 1
        d1[2, 1] = 1.0
        return 2
    # ellipsoid
    u0 = p / size
    u0 = u0 / np.sqrt(u0 @ u0)
    helper = np.array([1.0, 0.0, 0.0]) if abs(u0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = cross(u0, helper)
    e1 = e1 / np.sqrt(e1 @ e1)
    e2 = cross(u0, e1)
    for i in range(3):
        d1[i, 0] = size[i] * e1[i]
        d1[i, 1] = size[i] * e2[i]
        d2[i, 0, 0] = -size[i] * u0[i]
        d2[i, 1, 1] = -size[i] * u0[i]
    return 2


@njit(cache=True)
def pair_rates(kind_a, size_a, pos_a, rot_a, kind_b, size_b, pos_b, rot_b, surface_a, surface_b, motion_a,
               motion_b, sliding, out):  # pragma: no cover - compiled
    """One pair: writes ``out`` (14,) = ``distance, rate, drift, sliding correction, normal (3), core point of a
    (3), core point of b (3), status`` (status 0, or 1 where the surfaces touch: no rates)."""
    gap = surface_a - surface_b
    surface = np.sqrt(gap @ gap)
    out[:] = 0.0
    if surface <= 0.0:
        out[13] = 1.0
        return
    n = gap / surface
    rho_a = size_a[0] if kind_a == SPHERE or kind_a == CAPSULE else 0.0
    rho_b = size_b[0] if kind_b == SPHERE or kind_b == CAPSULE else 0.0
    core_a, core_b = surface_a + rho_a * n, surface_b - rho_b * n
    between = core_a - core_b
    f = np.sqrt(between @ between)
    va, aa = _point_motion(motion_a, core_a)
    vb, ab = _point_motion(motion_b, core_b)
    dv = va - vb
    rate = n @ dv
    across = dv - rate * n
    f_tt = n @ (aa - ab) + (across @ across) / f
    correction = 0.0
    if sliding:
        da1, da2 = np.zeros((3, 3)), np.zeros((3, 3, 3))
        db1, db2 = np.zeros((3, 3)), np.zeros((3, 3, 3))
        ka = _feature(kind_a, size_a, rot_a.T @ (core_a - pos_a), da1, da2)
        kb = _feature(kind_b, size_b, rot_b.T @ (core_b - pos_b), db1, db2)
        k = ka + kb
        if k > 0:
            ds = np.zeros((3, k))
            dts = np.zeros((3, k))
            wa, wb = rot_a @ da1, rot_b @ db1
            for j in range(ka):
                ds[:, j] = wa[:, j]
                dts[:, j] = cross(motion_a[3], wa[:, j])
            for j in range(kb):
                ds[:, ka + j] = -wb[:, j]
                dts[:, ka + j] = -cross(motion_b[3], wb[:, j])
            nds = n @ ds
            f_ts = n @ dts + (across @ ds) / f
            f_ss = (ds.T @ ds - np.outer(nds, nds)) / f
            na, nb = rot_a.T @ n, rot_b.T @ n
            for i in range(ka):
                for j in range(ka):
                    f_ss[i, j] += na[0] * da2[0, i, j] + na[1] * da2[1, i, j] + na[2] * da2[2, i, j]
            for i in range(kb):
                for j in range(kb):
                    f_ss[ka + i, ka + j] -= nb[0] * db2[0, i, j] + nb[1] * db2[1, i, j] + nb[2] * db2[2, i, j]
            correction = f_ts @ np.linalg.lstsq(f_ss, f_ts, 1e-10)[0]
    out[0], out[1], out[2], out[3] = surface, rate, f_tt - correction, correction
    out[4:7] = n
    out[7:10] = core_a
    out[10:13] = core_b
