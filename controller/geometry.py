"""Nearest point of every link (a segment between two joint centres) to every obstacle centre."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class NearestPoints:
    """Nearest points between L links and K obstacle centres.

    Attributes:
        lam: (L, K) position of the nearest point along each link, in [0, 1].
        point: (L, K, 2) the nearest point on the link's centre line [m].
        distance: (L, K) its distance to the obstacle centre [m].
        normal: (L, K, 2) unit vector from the obstacle centre to the nearest point.
    """

    lam: np.ndarray
    point: np.ndarray
    distance: np.ndarray
    normal: np.ndarray


def nearest_points(joint_points: np.ndarray, centres: np.ndarray) -> NearestPoints:
    """Nearest point on each segment ``joint_points[i] -> joint_points[i+1]`` to each centre.

    ``lam = clamp(((B - P1) . (P2 - P1)) / |P2 - P1|^2, 0, 1)``, ``A = P1 + lam (P2 - P1)``: exact whether the
    projection falls inside the segment, before its start or past its end.

    Args:
        joint_points: (L+1, 2) joint centres [m].
        centres: (K, 2) obstacle centres [m].
    """
    lam, point, distance, normal = _nearest_points(np.ascontiguousarray(joint_points, dtype=float),
                                                   np.ascontiguousarray(centres, dtype=float).reshape(-1, 2))
    return NearestPoints(lam=lam, point=point, distance=distance, normal=normal)


@njit(cache=True)
def _nearest_points(joint_points, centres):  # pragma: no cover - compiled
    n_links, n_obst = joint_points.shape[0] - 1, centres.shape[0]
    lam = np.empty((n_links, n_obst))
    point = np.empty((n_links, n_obst, 2))
    distance = np.empty((n_links, n_obst))
    normal = np.empty((n_links, n_obst, 2))
    for i in range(n_links):
        sx = joint_points[i + 1, 0] - joint_points[i, 0]
        sy = joint_points[i + 1, 1] - joint_points[i, 1]
        seg_sq = sx * sx + sy * sy
        for k in range(n_obst):
            t = ((centres[k, 0] - joint_points[i, 0]) * sx + (centres[k, 1] - joint_points[i, 1]) * sy) / seg_sq
            t = min(max(t, 0.0), 1.0)
            ax = joint_points[i, 0] + t * sx
            ay = joint_points[i, 1] + t * sy
            ox = ax - centres[k, 0]
            oy = ay - centres[k, 1]
            dist = np.sqrt(ox * ox + oy * oy)
            lam[i, k] = t
            point[i, k, 0] = ax
            point[i, k, 1] = ay
            distance[i, k] = dist
            if dist > 1e-12:
                normal[i, k, 0] = ox / dist
                normal[i, k, 1] = oy / dist
            else:  # a centre on the centre line has no direction; any unit vector is a valid sub-gradient
                normal[i, k, 0] = 1.0
                normal[i, k, 1] = 0.0
    return lam, point, distance, normal
