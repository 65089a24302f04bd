"""The predictive controller's plan on any MJCF arm: its kinematics at the plan's knots from MuJoCo.

:class:`MujocoLinearizer` is the :class:`~controller.predictive.Linearizer` of a
:class:`~sim.mujoco_robot.MujocoRobot`: at each knot's joint angles, the tip and its Jacobian (``mj_kinematics``,
``mj_jac``), and for every link geom and obstacle geom closer than asked, ``mj_geomDistance`` (surface to surface,
negative when they overlap) and its gradient ``n^T J_p`` at the link's nearest point, ``n`` pointing from the
obstacle's surface to the link's. Over the horizon each obstacle keeps its orientation of now (a spinning
obstacle's turn is not predicted); its centre is the predictor's.
"""

from __future__ import annotations

import mujoco
import numpy as np

from armsim.controller.predictive import Linearization, Linearizer


class MujocoLinearizer(Linearizer):
    """Args: robot (a :class:`~sim.mujoco_robot.MujocoRobot`), query (its
    :class:`~sim.mujoco_distance.MujocoGeomDistance`: the obstacle geoms, their mocap bodies and orientations)."""

    def __init__(self, robot, query):
        self.robot, self.query, self.n = robot, query, robot.n
        self._fromto = np.zeros(6)

    def linearize(self, qbar, centres, within) -> Linearization:
        robot, query = self.robot, self.query
        model, data = robot.model, robot.data
        N, n = qbar.shape
        axes = list(robot.tip_axes)
        tip, tip_jac = np.empty((N, len(axes))), np.empty((N, len(axes), n))
        rows: list[tuple[int, int, int, float, np.ndarray]] = []
        K = len(query.geoms)
        centres = np.asarray(centres, dtype=float).reshape(N, K, 3)
        zero, fromto = np.zeros(n), self._fromto
        for k in range(N):
            for o, body in enumerate(query.mocap):
                data.mocap_pos[body] = centres[k, o]
                data.mocap_quat[body] = query.orientation[o]
            state = robot.state(qbar[k], zero)  # the arm's and the obstacles' poses at the knot
            tip[k] = state.tip()[axes]
            tip_jac[k] = state.tip_jacobian()[axes]
            if not np.isfinite(within):
                continue
            for link, g_link in enumerate(robot.link_geoms):
                for o, g_obstacle in enumerate(query.geoms):
                    distance = mujoco.mj_geomDistance(model, data, int(g_link), int(g_obstacle), within, fromto)
                    if distance >= within:
                        continue
                    point, gap = fromto[:3].copy(), fromto[:3] - fromto[3:]
                    norm = float(np.linalg.norm(gap))
                    if norm < 1e-12:  # touching at one point: no direction to move away along
                        continue
                    normal = np.sign(distance) * gap / norm if distance != 0 else gap / norm
                    rows.append((k, link, o, distance, normal @ state.point_jacobian(link, point)))
        if not rows:
            empty = np.zeros(0, dtype=np.int64)
            return Linearization(tip, tip_jac, empty, empty, empty, np.zeros(0), np.zeros((0, n)))
        knot, link, obstacle, distance, gradient = zip(*rows, strict=True)
        return Linearization(tip, tip_jac, np.array(knot), np.array(link), np.array(obstacle), np.array(distance),
                             np.array(gradient))


def arm_controller(name: str, robot, params, solver, q_home, query, path, predictor=None, settings=None,
                   compiled: bool = True):
    """The generic path's controller ``name`` (``--controller`` with ``--ee``) on ``robot`` with the distance
    ``query``; ``path(t) -> (r, dr, ddr)`` along its tip axes (the predictive controller plans along it, with the
    ``predictor`` and horizon ``settings`` given, else its defaults). The one-step controllers with MuJoCo's
    geom-pair distance build their QP in one compiled call (:class:`~sim.mujoco_step.CompiledArmController`) unless
    ``compiled`` is False (the numpy :class:`~controller.generic.GenericController`, the same QP)."""
    from armsim.controller.generic import GenericController
    from armsim.controller.predictive import PREDICTIVE_CONTROLLERS, GenericPredictiveController
    from armsim.sim.mujoco_distance import MujocoGeomDistance

    if name in PREDICTIVE_CONTROLLERS:
        return GenericPredictiveController(robot, params, solver, q_home, path, MujocoLinearizer(robot, query), query,
                                           settings=settings, predictor=predictor)
    if compiled and isinstance(query, MujocoGeomDistance):
        from armsim.sim.mujoco_step import CompiledArmController

        return CompiledArmController(robot, params, solver, q_home, query)
    return GenericController(robot, params, solver, q_home, query)
