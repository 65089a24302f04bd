"""Distance queries: for a robot state and the obstacles, the pairs (link, obstacle) with their distance, nearest
point on the link and unit normal. The barrier rows (:mod:`controller.generic`) are built from these pairs and the
robot's point Jacobians, whatever computed them.

:class:`SegmentPointDistance` is the paper's convention: the distance from each link's centre line (a segment) to
each obstacle's centre. MuJoCo's geom-pair distance (``mj_geomDistance``) lives in ``armsim.sim``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from armsim.controller.robot import RobotState


@dataclass(frozen=True)
class Pairs:
    """P link-obstacle pairs.

    Attributes:
        link, obstacle: (P,) indices. distance: (P,) [m]. point: (P, 3) nearest point on the link [m].
        normal: (P, 3) unit vector from the obstacle's nearest point to the link's.
        sliding: (P,) whether the nearest point is inside the link's segment (it then slides along the link as the
            arm moves: the barrier's second derivative accounts for it). direction: (P, 3) the link's unit
            direction at that point. (Both for the segment-point query, whose rates the builder computes; a query
            that gives ``rate`` and ``drift`` gives in ``sliding`` the correction its drift contains [m/s^2].)
        rate, drift: (P,) ``D'`` [m/s] and ``D''`` less ``n^T J ddq`` [m/s^2], where the query computed them
            itself (a query of any primitive shapes, :mod:`controller.surfaces`); None otherwise.
        row: (P, n) ``n^T J`` of each pair's nearest link point, where the query computed it (else the builder
            takes the robot's point Jacobian); None otherwise.
    """

    link: np.ndarray
    obstacle: np.ndarray
    distance: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    sliding: np.ndarray | None = None
    direction: np.ndarray | None = None
    rate: np.ndarray | None = None
    drift: np.ndarray | None = None
    row: np.ndarray | None = None


class DistanceQuery(ABC):
    """Computes the :class:`Pairs` of a robot state and the obstacles' centres."""

    @abstractmethod
    def pairs(self, state: RobotState, centres: np.ndarray, vel: np.ndarray, acc: np.ndarray,
              bounds=None) -> Pairs:
        """The pairs of ``state`` with obstacles centred at ``centres`` (K, 3) [m], moving at ``vel`` [m/s] with
        ``acc`` [m/s^2] (K, 3). ``bounds``: ``(lo, hi, params)``, the step's acceleration bounds and the
        controller's parameters, for a query with a broadphase (it may then leave out a pair whose rows are
        redundant over the bounds); None: every pair."""

    def pair_count(self, robot, n_obstacles: int) -> int:
        """How many pairs :meth:`pairs` gives with ``n_obstacles`` obstacles: one per link per obstacle (a query
        that also keeps the arm from its scene gives those pairs too)."""
        return robot.n_links * n_obstacles


class SegmentPointDistance(DistanceQuery):
    """Every link's segment against every obstacle's centre, pair ``l * K + k`` for link l and obstacle k."""

    def pairs(self, state: RobotState, centres: np.ndarray, vel=None, acc=None, bounds=None) -> Pairs:
        seg = state.segments()  # (L, 2, 3)
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        start, span = seg[:, 0], seg[:, 1] - seg[:, 0]  # (L, 3)
        length_sq = np.einsum("la,la->l", span, span)
        lam = np.einsum("lka,la->lk", centres[None] - start[:, None], span) / length_sq[:, None]
        clipped = np.clip(lam, 0.0, 1.0)
        point = start[:, None] + clipped[..., None] * span[:, None]  # (L, K, 3)
        offset = point - centres[None]
        distance = np.linalg.norm(offset, axis=-1)
        normal = offset / np.maximum(distance, 1e-12)[..., None]
        L, K = lam.shape
        direction = np.broadcast_to((span / np.sqrt(length_sq)[:, None])[:, None], (L, K, 3))
        return Pairs(link=np.repeat(np.arange(L), K), obstacle=np.tile(np.arange(K), L),
                     distance=distance.ravel(), point=point.reshape(-1, 3), normal=normal.reshape(-1, 3),
                     sliding=((lam > 0.0) & (lam < 1.0)).ravel(), direction=direction.reshape(-1, 3).copy())
