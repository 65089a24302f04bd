"""What the controller needs to know of an arm, declared without MuJoCo: a :class:`Robot` gives, at one joint state,
a :class:`RobotState` with the tip, Jacobians of points on the links, their ``dJ/dt dq`` terms, and the links'
collision segments. Two implementations: :class:`PlanarRobot` here (the analytic planar chain) and the MuJoCo
chain in ``armsim.sim.mujoco_robot`` (any MJCF arm, kinematics from ``mj_jac`` and ``mj_jacDot``).

Everything is in 3D world coordinates [m]; the tip's task space is ``tip_axes`` of it (x, y for a planar arm).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from armsim.controller.errors import InvalidParameterError
from armsim.controller.kinematics import PlanarChain
from armsim.controller.params import Params


@dataclass(frozen=True)
class JointLimits:
    """Each joint's own limits, (n,) arrays: angles ``lower <= q <= upper`` [rad] (asymmetric allowed, infinite for
    an unlimited joint), speeds ``|dq| <= velocity`` [rad/s], accelerations ``|ddq| <= acceleration`` [rad/s^2]."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self):
        arrays = [np.asarray(getattr(self, f), dtype=float).reshape(-1) for f in ("lower", "upper", "velocity",
                                                                                    "acceleration")]
        for name, value in zip(("lower", "upper", "velocity", "acceleration"), arrays, strict=True):
            object.__setattr__(self, name, value)
        n = arrays[0].size
        if any(a.size != n for a in arrays):
            raise InvalidParameterError(f"joint limits of unequal lengths: {[a.size for a in arrays]}")
        bad = [i for i in range(n) if not (self.lower[i] < self.upper[i])]
        if bad:
            raise InvalidParameterError(f"joint limits: lower < upper fails for joint(s) {[i + 1 for i in bad]}")
        for name in ("velocity", "acceleration"):
            value = getattr(self, name)
            if not np.all(np.isfinite(value) & (value > 0)):
                raise InvalidParameterError(f"joint {name} limits {value.tolist()} must be finite and > 0")

    @property
    def n(self) -> int:
        return self.lower.size

    @classmethod
    def symmetric(cls, n: int, params: Params) -> JointLimits:
        """The paper's: ``|q| <= q_limit``, ``|dq| <= dq_limit``, ``|ddq| <= ddq_limit`` on all ``n`` joints."""
        return cls(np.full(n, -params.q_limit), np.full(n, params.q_limit), np.full(n, params.dq_limit),
                   np.full(n, params.ddq_limit))

    def outside(self, q) -> list[int]:
        """Indices of the joints of ``q`` outside their angle range."""
        q = np.asarray(q, dtype=float)
        return [i for i in range(self.n) if not (self.lower[i] <= q[i] <= self.upper[i])]


class RobotState(ABC):
    """One arm at one ``(q, dq)``.

    Attributes:
        q, dq: (n,) joint angles [rad] and velocities [rad/s].
    """

    q: np.ndarray
    dq: np.ndarray

    @abstractmethod
    def tip(self) -> np.ndarray:
        """(3,) tip position [m]."""

    @abstractmethod
    def point_jacobian(self, link: int, point: np.ndarray) -> np.ndarray:
        """(3, n) Jacobian [m/rad] of the point of link ``link`` that is at world position ``point`` now."""

    @abstractmethod
    def point_jdot_dq(self, link: int, point: np.ndarray) -> np.ndarray:
        """(3,) ``dJ/dt dq`` [m/s^2] of that material point: its acceleration when ``ddq = 0``."""

    @abstractmethod
    def angular_velocity(self, link: int) -> np.ndarray:
        """(3,) angular velocity of link ``link`` [rad/s] (world frame)."""

    @abstractmethod
    def segments(self) -> np.ndarray:
        """(L, 2, 3) each link's collision segment (its capsule's centre line), from start to end [m]."""

    def tip_jacobian(self) -> np.ndarray:
        """(3, n) Jacobian of the tip [m/rad]."""
        return self.point_jacobian(self.tip_link, self.tip())

    def tip_jdot_dq(self) -> np.ndarray:
        """(3,) ``dJ/dt dq`` of the tip [m/s^2]."""
        return self.point_jdot_dq(self.tip_link, self.tip())

    #: The link that carries the tip.
    tip_link: int = -1


class Robot(ABC):
    """An arm: ``n`` joints, ``n_links`` collision links, the tip's task axes.

    Attributes:
        n: number of joints. n_links: number of collision links. tip_axes: the world axes the tip is tracked
        along (``(0, 1)`` for an arm in the horizontal plane, ``(0, 1, 2)`` in 3D). limits: each joint's limits.
    """

    n: int
    n_links: int
    tip_axes: tuple[int, ...]
    limits: JointLimits

    @abstractmethod
    def state(self, q: np.ndarray, dq: np.ndarray) -> RobotState:
        """The arm at joint angles ``q`` [rad] and velocities ``dq`` [rad/s]."""


class PlanarRobot(Robot):
    """The analytic planar chain (:class:`~controller.kinematics.PlanarChain`) as a :class:`Robot` in the plane
    ``z = plane_z``; link ``i`` is the segment from joint ``i`` to joint ``i + 1``. Its limits default to the
    paper's (:meth:`JointLimits.symmetric` of the default :class:`~controller.params.Params`)."""

    def __init__(self, chain: PlanarChain, plane_z: float = 0.0, limits: JointLimits | None = None):
        self.chain, self.plane_z = chain, float(plane_z)
        self.n = self.n_links = chain.n
        self.tip_axes = (0, 1)
        self.limits = limits or JointLimits.symmetric(chain.n, Params())
        if self.limits.n != self.n:
            raise InvalidParameterError(f"{self.limits.n} joint limits for a chain of {self.n} joints")

    def state(self, q, dq) -> _PlanarState:
        return _PlanarState(self, np.asarray(q, dtype=float), np.asarray(dq, dtype=float))


class _PlanarState(RobotState):
    def __init__(self, robot: PlanarRobot, q: np.ndarray, dq: np.ndarray):
        self.robot, self.q, self.dq = robot, q, dq
        self.chain_state = robot.chain.state(q, dq)
        self.tip_link = robot.n - 1

    def _lift(self, xy: np.ndarray, z: float = 0.0) -> np.ndarray:
        out = np.zeros(xy.shape[:-1] + (3,))
        out[..., :2] = xy
        out[..., 2] = z
        return out

    def _lam(self, link: int, point: np.ndarray) -> float:
        s = self.chain_state
        segment = s.segment[link]
        return float(np.dot(point[:2] - s.points[link], segment) / np.dot(segment, segment))

    def tip(self) -> np.ndarray:
        return self._lift(self.chain_state.ee, self.robot.plane_z)

    def point_jacobian(self, link, point) -> np.ndarray:
        jac = self.chain_state.point_jacobian([link], [self._lam(link, point)])[0]
        return np.vstack([jac, np.zeros((1, self.robot.n))])

    def point_jdot_dq(self, link, point) -> np.ndarray:
        return self._lift(self.chain_state.point_jdot_dq([link], [self._lam(link, point)])[0])

    def angular_velocity(self, link) -> np.ndarray:
        return np.array([0.0, 0.0, self.chain_state.omega[link]])

    def segments(self) -> np.ndarray:
        p = self._lift(self.chain_state.points, self.robot.plane_z)
        return np.stack([p[:-1], p[1:]], axis=1)
