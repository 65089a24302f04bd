"""Plain data passed between the QP builders, the solvers and the controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathSample:
    """Desired end-effector motion at one instant.

    Attributes:
        r: (2,) position [m]. dr: (2,) velocity [m/s]. ddr: (2,) acceleration [m/s^2].
    """

    r: np.ndarray
    dr: np.ndarray
    ddr: np.ndarray


@dataclass(frozen=True)
class ObstacleState:
    """Centres of K sphere obstacles and their motion at one instant.

    Attributes:
        pos: (K, 2) centres [m]. vel: (K, 2) velocities [m/s]. acc: (K, 2) accelerations [m/s^2].
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


@dataclass
class QP:
    """``min 1/2 x^T H x + c^T x  s.t.  A x = b,  G x <= h,  lo <= x <= hi`` in the joint accelerations x.

    Shapes: H (n, n), c (n,), A (m, n), b (m,), G (r, n), h (r,), lo (n,), hi (n,).
    The equality rows are the tracking task, the inequality rows the obstacle barriers.
    """

    H: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
