"""MuJoCo's geom-pair distance as a :class:`~controller.distance.DistanceQuery`: for every link geom of a
:class:`~sim.mujoco_robot.MujocoRobot` and every obstacle geom (on a mocap body), ``mj_geomDistance`` gives the
distance surface to surface and the nearest points; :func:`~controller.surfaces.distance_rates` gives its first and
second derivatives with the nearest points sliding over both surfaces. The safety distance ``d`` is then a
clearance between surfaces.
"""

from __future__ import annotations

import mujoco
import numpy as np

from armsim.controller.distance import DistanceQuery, Pairs
from armsim.controller.errors import InvalidParameterError
from armsim.controller.surfaces import Motion, Primitive, distance_rates, rigid_motion
from armsim.sim.mujoco_robot import MujocoRobot, MujocoRobotState

#: MuJoCo's geom types by this project's primitive names.
KIND = {int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
        int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder", int(mujoco.mjtGeom.mjGEOM_BOX): "box",
        int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid"}


def _primitive(model, data, geom: int) -> Primitive:
    kind = KIND.get(int(model.geom_type[geom]))
    if kind is None:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
        raise InvalidParameterError(f"geom {name!r}: only sphere, capsule, cylinder, box and ellipsoid geoms are "
                                    "supported as links or obstacles")
    return Primitive(kind, tuple(model.geom_size[geom]), data.geom_xpos[geom].copy(),
                     data.geom_xmat[geom].reshape(3, 3).copy())


class MujocoGeomDistance(DistanceQuery):
    """Every link geom of ``robot`` against every geom of ``obstacles`` (names of geoms on mocap bodies).

    The obstacles' centres passed to :meth:`pairs` are their mocap bodies' positions; their orientations and spin
    (angular velocity, (K, 3) [rad/s], default none) are :attr:`orientation` and :attr:`spin`, which a loop with
    spinning obstacles updates. Pairs farther apart than ``detection`` [m] get the material points' second
    derivative, without the sliding term (their rows cannot bind: the barrier's ``k1 k2 (D - d)`` dwarfs it).
    """

    def __init__(self, robot: MujocoRobot, obstacles, spin=None, detection: float = 0.3):
        self.detection = float(detection)
        model = robot.model
        self.robot = robot
        self.geoms = []
        for name in obstacles:
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if g < 0:
                raise InvalidParameterError(f"no obstacle geom named {name!r}")
            if model.body_mocapid[model.geom_bodyid[g]] < 0:
                raise InvalidParameterError(f"obstacle geom {name!r} is not on a mocap body")
            _primitive(model, robot.data, g)  # a supported kind
            self.geoms.append(g)
        for g in robot.link_geoms:
            _primitive(model, robot.data, int(g))
        self.mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in self.geoms]
        self.orientation = np.array([model.body_quat[model.geom_bodyid[g]] for g in self.geoms]).reshape(-1, 4)
        self.spin = np.zeros((len(self.geoms), 3)) if spin is None else np.asarray(spin, dtype=float).reshape(-1, 3)
        self._fromto = np.zeros(6)

    def _link_motion(self, state: MujocoRobotState, link: int) -> Motion:
        return Motion(velocity=lambda x: state.point_jacobian(link, x) @ state.dq,
                      acceleration=lambda x: state.point_jdot_dq(link, x), omega=state.angular_velocity(link))

    def pairs(self, state: MujocoRobotState, centres, vel, acc) -> Pairs:
        robot = self.robot
        m, d = robot.model, robot.data
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        if centres.shape[0] != len(self.geoms):
            raise InvalidParameterError(f"{centres.shape[0]} obstacle centres for {len(self.geoms)} obstacle geoms")
        for k, body in enumerate(self.mocap):
            d.mocap_pos[body] = centres[k]
            d.mocap_quat[body] = self.orientation[k]
        mujoco.mj_kinematics(m, d)  # the obstacles' poses (the arm's are unchanged)
        link_index, obstacle_index, rows = [], [], []
        for link, g_link in enumerate(robot.link_geoms):
            a = _primitive(m, d, int(g_link))
            motion_a = self._link_motion(state, link)
            for k, g in enumerate(self.geoms):
                distance = mujoco.mj_geomDistance(m, d, int(g_link), g, 10.0, self._fromto)
                b = _primitive(m, d, g)
                motion_b = rigid_motion(centres[k], vel[k], acc[k], self.spin[k])
                rows.append(distance_rates(a, b, self._fromto[:3], self._fromto[3:], motion_a, motion_b,
                                           sliding=distance < self.detection))
                link_index.append(link)
                obstacle_index.append(k)
        return Pairs(link=np.array(link_index), obstacle=np.array(obstacle_index),
                     distance=np.array([r.distance for r in rows]), point=np.array([r.point_a for r in rows]),
                     normal=np.array([r.normal for r in rows]), rate=np.array([r.rate for r in rows]),
                     drift=np.array([r.drift for r in rows]), sliding=np.array([r.sliding for r in rows]))
