"""Convex polyhedra (MuJoCo's mesh geoms, which it collides as their convex hull) as the distance code needs them:
the hull's face planes, and the feature of the hull a surface point lies on.

A convex polyhedron is flat wherever it is smooth, so its features are a face (two free parameters along the
face), an edge (one, along the edge) or a vertex (none), each with no curvature: the second derivatives of the
feature's parametrisation are zero (see :mod:`controller.surfaces` for the role of features).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: A surface point is on a face plane when within this of it [m]. Looser than the primitives' tolerance: MuJoCo
#: finds a mesh's nearest point with its convex solver, to about ``ccd_tolerance`` (1e-6 by default).
MESH_TOLERANCE = 1e-5


def hull_planes(vertices, faces) -> np.ndarray:
    """The face planes of a convex hull given by its ``vertices`` (V, 3) and triangles ``faces`` (F, 3) (indices
    into ``vertices``): (P, 4) rows ``(n, o)``, ``n`` the unit outward normal and ``o`` the offset, so that the
    hull is ``n . x <= o`` for every row. Coplanar triangles give one plane: the first of them, in the order of
    ``faces``. The triangles' planes are computed at once; the merge of coplanar ones is compiled (a mesh of a
    few thousand faces takes milliseconds, where a loop in Python took seconds)."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if f.size == 0:
        return np.zeros((0, 4))
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    length = np.linalg.norm(n, axis=1)
    keep = length >= 1e-12  # degenerate triangles give no plane
    n, a = n[keep] / length[keep, None], a[keep]
    inward = np.einsum("ij,ij->i", n, v.mean(axis=0) - a) > 0.0
    n[inward] = -n[inward]
    planes = np.column_stack([n, np.einsum("ij,ij->i", n, a)])
    return planes[_first_of_each_plane(planes)]


#: Two triangles lie in one plane when their normals' dot product is within this of 1 and their offsets within
#: this [m] of each other.
COPLANAR = 1e-9


def _first_of_each_plane(planes: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``planes`` (F, 4) that match no earlier kept row (:data:`COPLANAR`), in order."""
    order = np.argsort(planes[:, 3], kind="stable")
    return _merge_coplanar(planes, order, planes[order, 3])


@njit(cache=True)
def _merge_coplanar(planes, order, sorted_offset):  # pragma: no cover - compiled
    """:func:`_first_of_each_plane`: each row is compared only with the earlier kept rows whose offsets lie within
    :data:`COPLANAR` of its own (found in the rows sorted by offset), so a mesh costs about one pass over its
    triangles, and the result is the one of comparing every row with every kept row before it."""
    kept = np.zeros(planes.shape[0], dtype=np.bool_)
    for i in range(planes.shape[0]):
        o = planes[i, 3]
        lo = np.searchsorted(sorted_offset, o - COPLANAR, side="left")
        hi = np.searchsorted(sorted_offset, o + COPLANAR, side="right")
        new = True
        for s in range(lo, hi):
            j = order[s]
            if j >= i or not kept[j]:
                continue
            dot = planes[j, 0] * planes[i, 0] + planes[j, 1] * planes[i, 1] + planes[j, 2] * planes[i, 2]
            if abs(dot - 1.0) < COPLANAR and abs(planes[j, 3] - o) < COPLANAR:
                new = False
                break
        kept[i] = new
    return np.nonzero(kept)[0]


@njit(cache=True)
def mesh_feature(planes, p, tol, d1):  # pragma: no cover - compiled
    """The feature of the hull ``planes`` (P, 4) at the local surface point ``p`` (3,): writes its directions into
    the columns of ``d1`` (3, >= 2) and returns their number (2 on a face, 1 on an edge, 0 at a vertex). A point
    on no plane within ``tol`` (the solver's rounding) is taken to be on the plane it is nearest to."""
    first, second, count = -1, -1, 0
    best, nearest = -np.inf, 0
    for i in range(planes.shape[0]):
        s = planes[i, 0] * p[0] + planes[i, 1] * p[1] + planes[i, 2] * p[2] - planes[i, 3]
        if s > best:
            best, nearest = s, i
        if abs(s) >= tol:
            continue
        if count == 0:
            first, count = i, 1
        elif count == 1:
            c0 = planes[first, 1] * planes[i, 2] - planes[first, 2] * planes[i, 1]
            c1 = planes[first, 2] * planes[i, 0] - planes[first, 0] * planes[i, 2]
            c2 = planes[first, 0] * planes[i, 1] - planes[first, 1] * planes[i, 0]
            if c0 * c0 + c1 * c1 + c2 * c2 > 1e-12:
                second, count = i, 2
        else:
            a, b = first, second
            c0 = planes[a, 1] * planes[b, 2] - planes[a, 2] * planes[b, 1]
            c1 = planes[a, 2] * planes[b, 0] - planes[a, 0] * planes[b, 2]
            c2 = planes[a, 0] * planes[b, 1] - planes[a, 1] * planes[b, 0]
            if abs(c0 * planes[i, 0] + c1 * planes[i, 1] + c2 * planes[i, 2]) > 1e-6:
                return 0  # three independent planes: a vertex
    if count == 2:  # an edge, along the two planes' line
        a, b = first, second
        e0 = planes[a, 1] * planes[b, 2] - planes[a, 2] * planes[b, 1]
        e1 = planes[a, 2] * planes[b, 0] - planes[a, 0] * planes[b, 2]
        e2 = planes[a, 0] * planes[b, 1] - planes[a, 1] * planes[b, 0]
        length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        d1[0, 0], d1[1, 0], d1[2, 0] = e0 / length, e1 / length, e2 / length
        return 1
    face = first if count == 1 else nearest
    n0, n1, n2 = planes[face, 0], planes[face, 1], planes[face, 2]
    h0, h1, h2 = (1.0, 0.0, 0.0) if abs(n0) < 0.9 else (0.0, 1.0, 0.0)
    t0, t1, t2 = n1 * h2 - n2 * h1, n2 * h0 - n0 * h2, n0 * h1 - n1 * h0
    length = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    t0, t1, t2 = t0 / length, t1 / length, t2 / length
    d1[0, 0], d1[1, 0], d1[2, 0] = t0, t1, t2
    d1[0, 1], d1[1, 1], d1[2, 1] = n1 * t2 - n2 * t1, n2 * t0 - n0 * t2, n0 * t1 - n1 * t0
    return 2
