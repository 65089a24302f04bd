"""The compiled twin of :func:`~controller.surfaces.distance_rates`: the same distance, rates and sliding
correction for many pairs in one call, without a Python call per pair. ``tests/test_surfaces.py`` checks the two
agree on every pair kind it tests.

Each body's motion is rigid and given as a (5, 3) array ``(origin, velocity, acceleration, omega, alpha)``:
the velocity of the material point at ``x`` is ``velocity + omega x (x - origin)``, its acceleration
``acceleration + alpha x r + omega x (omega x r)`` with ``r = x - origin``. Kinds are indices into
:data:`~controller.surfaces.KINDS` (sphere, capsule, cylinder, box, ellipsoid, mesh); sizes and frames are
MuJoCo's, and a mesh comes with its hull's face planes (empty (0, 4) for the others).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from armsim.controller.hull import MESH_TOLERANCE, mesh_feature
from armsim.controller.surfaces import FEATURE_TOLERANCE, KINDS

SPHERE, CAPSULE, CYLINDER, BOX, ELLIPSOID, MESH = (KINDS.index(k) for k in
                                                   ("sphere", "capsule", "cylinder", "box", "ellipsoid", "mesh"))
#: The planes argument of a geom that is not a mesh.
NO_PLANES = np.zeros((0, 4))


@njit(cache=True)
def cross(a, b):  # pragma: no cover - compiled
    """The cross product of two 3-vectors, in compiled code."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _rotate_back_into(rot, v0, v1, v2, out):  # pragma: no cover - compiled
    """``out = rot.T @ (v0, v1, v2)`` for a 3x3 rotation, without a BLAS call or an allocation."""
    for i in range(3):
        out[i] = rot[0, i] * v0 + rot[1, i] * v1 + rot[2, i] * v2


@njit(cache=True)
def symmetric_lstsq(S, b, rcond):  # pragma: no cover - compiled
    """``np.linalg.lstsq(S, b, rcond)[0]`` for a small symmetric ``S`` (k, k): see :func:`symmetric_lstsq_into`."""
    k = b.size
    x = np.zeros(k)
    symmetric_lstsq_into(S, b, k, rcond, np.zeros((k, k)), np.zeros((k, k)), x)
    return x


@njit(cache=True)
def symmetric_lstsq_into(S, b, k, rcond, a, v, x):  # pragma: no cover - compiled
    """The minimum-norm least-squares solution of ``S[:k, :k] x = b[:k]`` for a symmetric ``S``, as
    ``np.linalg.lstsq(S, b, rcond)`` gives it, into ``x[:k]``; ``a`` and ``v`` are (>= k, >= k) scratch. By
    Jacobi's eigenvalue method: the singular values of a symmetric matrix are its eigenvalues' magnitudes, and
    those below ``rcond`` times the largest are dropped, as lstsq drops them. The features' parameters are few (k
    <= 6), and such tiny systems cost far less this way than through LAPACK."""
    for i in range(k):
        x[i] = 0.0
        for j in range(k):
            a[i, j] = S[i, j]
            v[i, j] = 1.0 if i == j else 0.0
    for _ in range(60):
        off, scale = 0.0, 0.0
        for i in range(k):
            scale += a[i, i] * a[i, i]
            for j in range(i + 1, k):
                off += a[i, j] * a[i, j]
        if off <= 1e-32 * scale or off == 0.0:
            break
        for i in range(k):
            for j in range(i + 1, k):
                if a[i, j] == 0.0:
                    continue
                theta = (a[j, j] - a[i, i]) / (2.0 * a[i, j])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for m in range(k):  # a <- a J (columns i, j)
                    ami, amj = a[m, i], a[m, j]
                    a[m, i], a[m, j] = c * ami - s * amj, s * ami + c * amj
                for m in range(k):  # a <- J^T a (rows i, j)
                    aim, ajm = a[i, m], a[j, m]
                    a[i, m], a[j, m] = c * aim - s * ajm, s * aim + c * ajm
                for m in range(k):
                    vmi, vmj = v[m, i], v[m, j]
                    v[m, i], v[m, j] = c * vmi - s * vmj, s * vmi + c * vmj
    largest = 0.0
    for i in range(k):
        largest = max(largest, abs(a[i, i]))
    for i in range(k):
        if largest == 0.0 or abs(a[i, i]) <= rcond * largest:
            continue
        proj = 0.0
        for m in range(k):
            proj += v[m, i] * b[m]
        proj /= a[i, i]
        for m in range(k):
            x[m] += proj * v[m, i]


#: The length of :func:`pair_rates`' scratch array (:func:`pair_scratch`).
SCRATCH_SIZE = 246


def pair_scratch() -> np.ndarray:
    """A scratch array for :func:`pair_rates` (reuse one across pairs and steps)."""
    return np.zeros(SCRATCH_SIZE)


@njit(cache=True)
def _point_motion(motion, x0, x1, x2):  # pragma: no cover - compiled
    """(velocity, acceleration) of the material point at ``(x0, x1, x2)``, as six scalars."""
    r0, r1, r2 = x0 - motion[0, 0], x1 - motion[0, 1], x2 - motion[0, 2]
    w0, w1, w2 = motion[3, 0], motion[3, 1], motion[3, 2]
    e0, e1, e2 = motion[4, 0], motion[4, 1], motion[4, 2]
    c0, c1, c2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0  # omega x r
    return (motion[1, 0] + c0, motion[1, 1] + c1, motion[1, 2] + c2,
            motion[2, 0] + e1 * r2 - e2 * r1 + w1 * c2 - w2 * c1,
            motion[2, 1] + e2 * r0 - e0 * r2 + w2 * c0 - w0 * c2,
            motion[2, 2] + e0 * r1 - e1 * r0 + w0 * c1 - w1 * c0)


@njit(cache=True)
def _feature(kind, size, planes, p, d1, d2):  # pragma: no cover - compiled
    """Fill ``d1`` (3, 3) and ``d2`` (3, 3, 3) with the derivatives of the feature's parametrisation at the local
    core point ``p`` (see :func:`~controller.surfaces._feature`); returns its number of free parameters."""
    tol = FEATURE_TOLERANCE
    d1[:] = 0.0
    d2[:] = 0.0
    if kind == SPHERE:
        return 0
    if kind == MESH:
        return mesh_feature(planes, p, MESH_TOLERANCE, d1)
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


#: The columns of a pair's row, as :func:`pair_rates` writes it (``PAIR_COLUMNS`` wide): the distance [m], its
#: rate [m/s], its drift (the second derivative at zero acceleration) [m/s^2], the sliding correction [m/s^2], the
#: unit normal (3, from b to a), the core points of a and of b (3 each) [m], and whether the surfaces touch.
PAIR_DISTANCE, PAIR_RATE, PAIR_DRIFT, PAIR_SLIDING, PAIR_NORMAL, PAIR_POINT_A, PAIR_POINT_B, PAIR_TOUCHING = (
    0, 1, 2, 3, 4, 7, 10, 13)
PAIR_COLUMNS = 14
#: The columns of a distance query's pair index (``MujocoGeomDistance._pairs``): the link's geom, the obstacle's
#: geom, the link, the obstacle.
PAIR_LINK_GEOM, PAIR_OBSTACLE_GEOM, PAIR_LINK, PAIR_OBSTACLE = 0, 1, 2, 3


@njit(cache=True, inline="always")
def pair_rates(kind_a, size_a, pos_a, rot_a, kind_b, size_b, pos_b, rot_b, surface_a, surface_b, motion_a,
               motion_b, sliding, out, scratch, planes_a, planes_b, overlap=False):  # pragma: no cover - compiled
    """One pair: writes ``out`` (14,) = ``distance, rate, drift, sliding correction, normal (3), core point of a
    (3), core point of b (3), status`` (status 0, or 1 where the surfaces touch: no rates). ``scratch``: from
    :func:`pair_scratch`, the sliding correction's working arrays (no allocation per pair). ``planes_a``,
    ``planes_b``: a mesh's hull planes (:func:`~controller.hull.hull_planes`), :data:`NO_PLANES` for the others.

    ``overlap``: the surfaces overlap (MuJoCo's distance is negative, and its nearest points have crossed over).
    The normal then points against ``surface_a - surface_b`` (from b into a, the way a must move out), and the
    distance is minus the depth. While the depth is less than the two core radii (spheres', capsules'), the core
    points are still apart and every rate is as for separated surfaces; deeper (or for two shapes without a core)
    the rate holds, and the drift is the material points' relative acceleration along the normal alone."""
    # Scalar arithmetic throughout the common part: the 1 ms loop calls this for every pair, and small arrays'
    # allocations cost more than the arithmetic.
    for i in range(PAIR_COLUMNS):
        out[i] = 0.0
    g0, g1, g2 = surface_a[0] - surface_b[0], surface_a[1] - surface_b[1], surface_a[2] - surface_b[2]
    surface = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if surface <= 0.0:
        out[PAIR_TOUCHING] = 1.0
        return
    n0, n1, n2 = g0 / surface, g1 / surface, g2 / surface
    if overlap:  # the points have crossed over: the normal out of the overlap is the other way
        n0, n1, n2 = -n0, -n1, -n2
    rho_a = size_a[0] if kind_a == SPHERE or kind_a == CAPSULE else 0.0
    rho_b = size_b[0] if kind_b == SPHERE or kind_b == CAPSULE else 0.0
    a0, a1, a2 = surface_a[0] + rho_a * n0, surface_a[1] + rho_a * n1, surface_a[2] + rho_a * n2
    b0, b1, b2 = surface_b[0] - rho_b * n0, surface_b[1] - rho_b * n1, surface_b[2] - rho_b * n2
    f = np.sqrt((a0 - b0) ** 2 + (a1 - b1) ** 2 + (a2 - b2) ** 2)
    crossed = overlap and rho_a + rho_b <= surface  # deeper than the core radii: the core points crossed over too
    if crossed:
        sliding = False
    va0, va1, va2, aa0, aa1, aa2 = _point_motion(motion_a, a0, a1, a2)
    vb0, vb1, vb2, ab0, ab1, ab2 = _point_motion(motion_b, b0, b1, b2)
    dv0, dv1, dv2 = va0 - vb0, va1 - vb1, va2 - vb2
    rate = n0 * dv0 + n1 * dv1 + n2 * dv2
    x0, x1, x2 = dv0 - rate * n0, dv1 - rate * n1, dv2 - rate * n2
    f_tt = n0 * (aa0 - ab0) + n1 * (aa1 - ab1) + n2 * (aa2 - ab2)
    if not crossed:  # the curvature of the core points' separation (none to take where they have crossed over)
        f_tt += (x0 * x0 + x1 * x1 + x2 * x2) / f
    out[PAIR_NORMAL], out[PAIR_NORMAL + 1], out[PAIR_NORMAL + 2] = n0, n1, n2
    out[PAIR_POINT_A], out[PAIR_POINT_A + 1], out[PAIR_POINT_A + 2] = a0, a1, a2
    out[PAIR_POINT_B], out[PAIR_POINT_B + 1], out[PAIR_POINT_B + 2] = b0, b1, b2
    correction = 0.0
    if sliding:
        da1, da2 = scratch[0:9].reshape(3, 3), scratch[9:36].reshape(3, 3, 3)
        db1, db2 = scratch[36:45].reshape(3, 3), scratch[45:72].reshape(3, 3, 3)
        local_a, local_b, na, nb = scratch[234:237], scratch[237:240], scratch[240:243], scratch[243:246]
        _rotate_back_into(rot_a, a0 - pos_a[0], a1 - pos_a[1], a2 - pos_a[2], local_a)
        _rotate_back_into(rot_b, b0 - pos_b[0], b1 - pos_b[1], b2 - pos_b[2], local_b)
        ka = _feature(kind_a, size_a, planes_a, local_a, da1, da2)
        kb = _feature(kind_b, size_b, planes_b, local_b, db1, db2)
        k = ka + kb
        if k > 0:
            # ds: the core points' derivatives by the features' parameters (a's, then b's negated), world frame;
            # dts: their rates as the bodies turn. (k <= 6: a box's inside point has 3 free parameters.)
            ds, dts = scratch[72:90].reshape(3, 6), scratch[90:108].reshape(3, 6)
            nds, f_ts, f_ss = scratch[108:114], scratch[114:120], scratch[120:156].reshape(6, 6)
            w_a, w_b = motion_a[3], motion_b[3]
            for j in range(k):
                rot, d1, w, sign, col = (rot_a, da1, w_a, 1.0, j) if j < ka else (rot_b, db1, w_b, -1.0, j - ka)
                for i in range(3):
                    ds[i, j] = sign * (rot[i, 0] * d1[0, col] + rot[i, 1] * d1[1, col] + rot[i, 2] * d1[2, col])
                dts[0, j] = w[1] * ds[2, j] - w[2] * ds[1, j]
                dts[1, j] = w[2] * ds[0, j] - w[0] * ds[2, j]
                dts[2, j] = w[0] * ds[1, j] - w[1] * ds[0, j]
            for j in range(k):
                nds[j] = n0 * ds[0, j] + n1 * ds[1, j] + n2 * ds[2, j]
                f_ts[j] = (n0 * dts[0, j] + n1 * dts[1, j] + n2 * dts[2, j]
                           + (x0 * ds[0, j] + x1 * ds[1, j] + x2 * ds[2, j]) / f)
            for i in range(k):
                for j in range(k):
                    s_ij = ds[0, i] * ds[0, j] + ds[1, i] * ds[1, j] + ds[2, i] * ds[2, j]
                    f_ss[i, j] = (s_ij - nds[i] * nds[j]) / f
            _rotate_back_into(rot_a, n0, n1, n2, na)
            _rotate_back_into(rot_b, n0, n1, n2, nb)
            for i in range(ka):
                for j in range(ka):
                    f_ss[i, j] += na[0] * da2[0, i, j] + na[1] * da2[1, i, j] + na[2] * da2[2, i, j]
            for i in range(kb):
                for j in range(kb):
                    f_ss[ka + i, ka + j] -= nb[0] * db2[0, i, j] + nb[1] * db2[1, i, j] + nb[2] * db2[2, i, j]
            x = scratch[228:234]
            symmetric_lstsq_into(f_ss, f_ts, k, 1e-10, scratch[156:192].reshape(6, 6),
                                 scratch[192:228].reshape(6, 6), x)
            for j in range(k):
                correction += f_ts[j] * x[j]
    out[PAIR_DISTANCE], out[PAIR_RATE] = -surface if overlap else surface, rate
    out[PAIR_DRIFT], out[PAIR_SLIDING] = f_tt - correction, correction
