"""Any MJCF arm as the controllers see it (:class:`MujocoArm`), and the plan's kinematics at its knots from MuJoCo.

:class:`MujocoLinearizer` is the :class:`~controller.predictive.Linearizer` of a
:class:`~sim.mujoco_robot.MujocoRobot`: at each knot's joint angles, the tip and its Jacobian (``mj_kinematics``,
``mj_jac``), and for every link geom and obstacle geom closer than asked, ``mj_geomDistance`` (surface to surface,
negative when they overlap) and its gradient ``n^T J_p`` at the link's nearest point, ``n`` pointing from the
obstacle's surface to the link's. Over the horizon each obstacle keeps its orientation of now (a spinning
obstacle's turn is not predicted); its centre is the predictor's.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from armsim.controller.arm import Arm, make_controller
from armsim.controller.generic import DEFAULT_TERMS, BarrierTerm, GenericController, JointLimitTerm, TrackingTerm
from armsim.controller.predictive import (
    ArmFollower,
    FollowPlanTerm,
    Linearization,
    Linearizer,
    SampledPath,
    _plan_state,
    _tracking_step,
)
from armsim.controller.records import build, record_class, record_type
from armsim.sim import mjc
from armsim.sim.mujoco_distance import MujocoGeomDistance
from armsim.sim.mujoco_step import CompiledArmController


class MujocoLinearizer(Linearizer):
    """Args: robot (a :class:`~sim.mujoco_robot.MujocoRobot`), query (its
    :class:`~sim.mujoco_distance.MujocoGeomDistance`: the obstacle geoms, their mocap bodies and orientations)."""

    def __init__(self, robot, query):
        self.robot, self.query, self.n = robot, query, robot.n
        model, data = robot.model, robot.data
        L, K = robot.n_links, len(query.geoms)
        # The kernel's fixed arguments (MjData's arrays are views of buffers that stay put).
        # The arm and obstacles' placement (_pose_and_obstacles), then what each kernel reads besides.
        arm = (mjc.FUNCTIONS, *mjc.addresses(model, data), data.qpos, data.qvel, model.qpos0,
               np.stack([robot.qpos, robot.dofs]).astype(np.int64))
        self._scene = (*arm, data.mocap_pos, data.mocap_quat, np.array(query.mocap, dtype=np.int64))
        self._links = np.stack([np.asarray(robot.link_geoms), np.asarray(robot.link_bodies)]).astype(np.int32)
        self._obstacles = np.array(query.geoms, dtype=np.int32)
        self._fromto = np.zeros(6)
        # The scene's static geoms and the arm's own pairs, in the 1 kHz QP's order: per pair the link geom, the
        # other geom, the link, its obstacle column (K + the scene geom, or first_self + the other link) and the
        # other geom's body where it moves with the arm (else -1).
        links, bodies = [int(g) for g in robot.link_geoms], [int(b) for b in robot.link_bodies]
        scene, own = getattr(query, "scene", ()), getattr(query, "self_collision", ())
        first_self = int(getattr(query, "first_self", K))
        self._extra = np.array([(links[link], g, link, K + query.scene_geoms.index(g), -1) for link, g in scene]
                               + [(links[a], links[b], a, first_self + b, bodies[b]) for a, b in own],
                               dtype=np.int64).reshape(-1, 5)
        #: the plan's obstacle columns: the K moving obstacles, then the scene's geoms and the arm's own links
        self.columns = first_self + L if self._extra.shape[0] else K
        # The tip: where it is read, on which body, along which axes, and the Jacobians' buffer.
        self._tip_frame = (data.xpos, data.site_xpos, int(robot.ee_site), int(robot.ee_body),
                           np.array(robot.tip_axes, dtype=np.int64))
        jac = np.zeros((2, 3, model.nv))
        self._jac = (jac, np.zeros((2, 3, model.nv)))
        self._fields = self._plan_fields()
        m = len(robot.tip_axes)
        self._tip_args = (*arm, *self._tip_frame, jac, np.empty(m), np.empty((m, robot.n)), np.empty(m))
        self._follow_out = (np.empty((3, m)), np.empty(robot.n))
        names = ("functions", "model", "data", "qpos", "qvel", "qpos0", "index", "xpos", "site_xpos", "ee_site",
                 "ee_body", "axes", "jac", "tip", "tip_jac", "tip_jdot_dq")
        self._follow_fields = build(_follow_fields, FollowFields, tracking=self._follow_out[0],
                                    pull=self._follow_out[1], **dict(zip(names, self._tip_args, strict=True)))
        self._capacity = 0  # the rows' buffers (none yet)
        self._index, self._distance = np.zeros((0, 3), dtype=np.int64), np.zeros(0)
        self._gradient = np.zeros((0, robot.n))
        self._L, self._K = L, K
        # A held pose's arm is placed once and only its obstacles move: exact where each obstacle geom sits at its
        # mocap body's origin, unturned (its pose is then the body's, which the plan holds at its orientation now).
        self._obstacles_at_origin = bool(np.all(model.geom_pos[self._obstacles] == 0.0) and np.all(
            model.geom_quat[self._obstacles] == np.array([1.0, 0.0, 0.0, 0.0])))

    def _plan_fields(self):
        """The plan kernels' record (:class:`PlanFields`) of this arm's buffers, pairs and scene."""
        names = ("functions", "model", "data", "qpos", "qvel", "qpos0", "index", "mocap_pos", "mocap_quat", "mocap")
        data, model = self.robot.data, self.robot.model
        return build(_plan_fields, PlanFields, **dict(zip(names, self._scene, strict=True)), xpos=self._tip_frame[0],
                     site_xpos=self._tip_frame[1], ee_site=self._tip_frame[2], ee_body=self._tip_frame[3],
                     axes=self._tip_frame[4], links=self._links, obstacles=self._obstacles, extra=self._extra,
                     jac=self._jac[0], jac_other=self._jac[1], fromto=self._fromto, geom_xpos=data.geom_xpos,
                     rbound=model.geom_rbound)

    def linearize(self, qbar, centres, within) -> Linearization:
        robot, query = self.robot, self.query
        qbar = np.ascontiguousarray(qbar, dtype=float)
        N, n = qbar.shape
        m, K = len(robot.tip_axes), self._K
        centres = np.ascontiguousarray(centres, dtype=float).reshape(N, K, 3)
        tip, tip_jac = np.empty((N, m)), np.empty((N, m, n))
        self._rows(N)
        count = _linearize_of(qbar, centres, np.ascontiguousarray(query.orientation, dtype=float), float(within),
                              self._fields, tip, tip_jac, self._index, self._distance, self._gradient)
        index = self._index[:count]
        return Linearization(tip, tip_jac, index[:, 0].copy(), index[:, 1].copy(), index[:, 2].copy(),
                             self._distance[:count].copy(), self._gradient[:count].copy())

    def _rows(self, knots: int) -> None:
        """The rows' buffers for ``knots`` poses, reused from plan to plan."""
        need = knots * (self._L * self._K + self._extra.shape[0])
        if self._capacity < need:
            self._capacity = need
            self._index, self._distance = np.zeros((need, 3), dtype=np.int64), np.zeros(need)
            self._gradient = np.zeros((need, self.robot.n))

    def track(self, q, targets, centres, want, lower, upper, most):
        """As :meth:`~controller.predictive.Linearizer.track`, in one compiled call (:func:`_track`): each step's
        linearisation and tracking step as the base class's, the same poses to the bit."""
        n, m = self.robot.n, len(self.robot.tip_axes)
        targets = np.ascontiguousarray(targets, dtype=float)
        centres = np.ascontiguousarray(centres, dtype=float).reshape(targets.shape[0], self._K, 3)
        self._rows(1)
        out = np.empty((targets.shape[0], n))
        _track(np.ascontiguousarray(q, dtype=float), targets, centres,
               np.ascontiguousarray(self.query.orientation, dtype=float), float(want),
               np.ascontiguousarray(lower, dtype=float), np.ascontiguousarray(upper, dtype=float),
               np.ascontiguousarray(most, dtype=float), self._fields, np.empty((1, m)), np.empty((1, m, n)),
               self._index, self._distance, self._gradient, out)
        return out

    def tip_motion(self, q, dq):
        """As :meth:`~controller.predictive.Linearizer.tip_motion`, in one compiled call (:func:`_tip_motion`):
        ``mj_kinematics``, ``mj_comPos``, ``mj_comVel``, then ``mj_jac`` and ``mj_jacDot`` at the tip. The arrays
        are reused by the next call."""
        _tip_motion(np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(dq, dtype=float), *self._tip_args)
        return self._tip_args[-3:]

    def pair_columns(self, n_obstacles: int) -> int:
        return self.columns

    def follow_targets(self, plan, s, w, kp, kd, q, dq, target):
        """As :meth:`~controller.predictive.Linearizer.follow_targets`, in one compiled call
        (:func:`_follow_targets`); the same values to the bit. The arrays are reused by the next call."""
        tracking, pull = self._follow_out
        if w > 0.0:
            _follow_targets_of(plan.q, plan.dq, plan.acc, plan.tau, s, w, kp, kd, q, dq, target, self._follow_fields)
            return tracking, pull
        _plan_pull(plan.q, plan.dq, plan.acc, plan.tau, s, kp, kd, q, dq, pull)
        return target, pull

    def least_distances_held(self, poses, centres, far=1.0, keep=0):
        """As :meth:`~controller.predictive.Linearizer.least_distances_held`, in one compiled call that places
        each held pose's arm once (:func:`_least_distances_held`); the same distances as the base class's, but
        that with ``keep`` a pose is left at its first time nearer than the ``keep``-th clearest so far."""
        if not self._obstacles_at_origin:
            return super().least_distances_held(poses, centres, far, keep)
        poses = np.ascontiguousarray(poses, dtype=float)
        out = np.empty(poses.shape[0])
        centres = np.ascontiguousarray(centres, dtype=float).reshape(-1, self._K, 3)
        keep = int(keep) if keep < poses.shape[0] else 0  # ranking all of them: nothing to leave early
        _least_distances_held_of(poses, centres, np.ascontiguousarray(self.query.orientation, dtype=float),
                                 float(far), keep, self._fields, out)
        return out

    def least_distances(self, poses, centres, far=1.0, floor=-np.inf, rising=False):
        """As :meth:`~controller.predictive.Linearizer.least_distances`, in one compiled call: the arm's geom
        distances only (no tip, no Jacobians); a motion is left at its first time nearer than the floor."""
        poses = np.ascontiguousarray(poses, dtype=float)
        out = np.empty(poses.shape[0])
        centres = np.ascontiguousarray(centres, dtype=float).reshape(poses.shape[1], self._K, 3)
        _least_distances_of(poses, centres, np.ascontiguousarray(self.query.orientation, dtype=float), float(far),
                            float(floor), bool(rising), self._fields, out)
        return out


@record_type
class PlanFieldsType(types.StructRef):
    """The numba type of :class:`PlanFields`."""


@record_class(PlanFieldsType, (
    "functions", "model", "data", "qpos", "qvel", "qpos0", "index", "mocap_pos", "mocap_quat", "mocap", "xpos",
    "site_xpos", "ee_site", "ee_body", "axes", "links", "obstacles", "extra", "jac", "jac_other", "fromto",
    "geom_xpos", "rbound"))
class PlanFields(structref.StructRefProxy):
    """What the plan's kernels read of an arm, by name (:mod:`controller.records`): MuJoCo's buffers, the tip, the
    link and obstacle geoms, the scene's and own pairs (``extra``)."""


@njit(cache=True)
def _plan_fields(*fields):  # pragma: no cover - compiled
    return PlanFields(*fields)


@njit(cache=True)
def _linearize_of(qbar, centres, orientation, within, f, tip, tip_jac, row_index, row_distance,
                  row_gradient):  # pragma: no cover - compiled
    """:func:`_linearize` with the arm's buffers in the record ``f`` (:class:`PlanFields`)."""
    return _linearize(qbar, centres, orientation, within, f.functions, f.model, f.data, f.qpos, f.qvel, f.qpos0,
                      f.index, f.mocap_pos, f.mocap_quat, f.mocap, f.xpos, f.site_xpos, f.ee_site, f.ee_body, f.axes,
                      f.links, f.obstacles, f.extra, f.jac, f.jac_other, f.fromto, tip, tip_jac, row_index,
                      row_distance, row_gradient)


@njit(cache=True)
def _track(q, targets, centres, orientation, want, lower, upper, most, f, tip, tip_jac, row_index, row_distance,
           row_gradient, out):  # pragma: no cover - compiled
    """:meth:`MujocoLinearizer.track`: from ``q``, for each of ``targets`` (T, m), the pose linearised with the
    obstacles at ``centres[k]`` (:func:`_linearize`, rows nearer than ``want``), then its tracking step
    (:func:`~controller.predictive._tracking_step`), into ``out[k]``."""
    for k in range(targets.shape[0]):
        count = _linearize_of(q.reshape((1, q.size)), centres[k:k + 1], orientation, want, f, tip, tip_jac,
                              row_index, row_distance, row_gradient)
        q = _tracking_step(q, targets[k] - tip[0], tip_jac[0], row_distance[:count], row_gradient[:count], want,
                           lower, upper, most)
        out[k] = q


@njit(cache=True)
def _least_distances_of(poses, centres, orientation, far, floor, rising, f, out):  # pragma: no cover - compiled
    """:func:`_least_distances` with the arm's buffers in the record ``f`` (:class:`PlanFields`)."""
    _least_distances(poses, centres, orientation, far, floor, rising, f.functions, f.model, f.data, f.qpos, f.qvel,
                     f.qpos0, f.index, f.mocap_pos, f.mocap_quat, f.mocap, f.links, f.obstacles, f.extra, f.fromto,
                     f.geom_xpos, f.rbound, out)


@njit(cache=True)
def _least_distances_held_of(poses, centres, orientation, far, keep, f, out):  # pragma: no cover - compiled
    """:func:`_least_distances_held` with the arm's buffers in the record ``f`` (:class:`PlanFields`)."""
    _least_distances_held(poses, centres, orientation, far, keep, f.functions, f.model, f.data, f.qpos, f.qvel,
                          f.qpos0, f.index, f.mocap_pos, f.mocap_quat, f.mocap, f.links, f.obstacles, f.extra,
                          f.fromto, f.geom_xpos, f.rbound, out)


@njit(cache=True)
def _least_distances_held(poses, centres, orientation, far, keep, functions, model, data, qpos, qvel, qpos0,
                          index, mocap_pos, mocap_quat, mocap, links, obstacles, extra, fromto, geom_xpos, rbound,
                          out):  # pragma: no cover - compiled
    """:func:`_least_distances` for poses (C, n) each held at every time of ``centres`` (T, K, 3): each pose's
    kinematics once, its scene and own pairs once, then only the obstacle geoms' positions move (geoms at their
    mocap bodies' origins, whose orientation the plan holds), so the same distances as placing the whole scene at
    every time. With ``keep`` > 0, a pose is left as soon as it is nearer than the ``keep``-th clearest pose so far
    (its value then below it, as it would be at the end): the ``keep`` clearest are the same, with the same values."""
    T = centres.shape[0]
    clearest = np.full(max(keep, 1), -np.inf)  # the keep clearest so far; the least of them is the cut
    cut = -np.inf
    for c in range(poses.shape[0]):
        best = far
        _pose_and_obstacles(poses[c], centres[0], orientation, qpos, qvel, qpos0, index, mocap_pos, mocap_quat,
                            mocap)
        mjc.call(functions[mjc.KINEMATICS], model, data)
        best = _nearest_extra(functions, model, data, extra, fromto, geom_xpos, rbound, best)
        for t in range(T):
            if best < cut:
                break
            for o in range(obstacles.size):
                for a in range(3):
                    geom_xpos[obstacles[o], a] = centres[t, o, a]
            best = _nearest_pair(functions, model, data, links, obstacles, fromto, geom_xpos, rbound, best)
        out[c] = best
        if keep > 0 and best >= cut:
            least = int(np.argmin(clearest))
            clearest[least] = best
            if c + 1 >= keep:
                cut = clearest.min()


@njit(cache=True)
def _nearest_pair(functions, model, data, links, obstacles, fromto, geom_xpos, rbound,
                  best):  # pragma: no cover - compiled
    """The least of ``best`` and every pair's ``mj_geomDistance`` now; a pair whose bounding spheres (``geom_rbound``
    about ``geom_xpos``) are at least ``best`` apart cannot lower it and is skipped (a plane, ``rbound`` 0, is
    always queried)."""
    for link in range(links.shape[1]):
        a = links[0, link]
        for o in range(obstacles.size):
            b = obstacles[o]
            if rbound[a] > 0.0 and rbound[b] > 0.0:
                g0 = geom_xpos[a, 0] - geom_xpos[b, 0]
                g1 = geom_xpos[a, 1] - geom_xpos[b, 1]
                g2 = geom_xpos[a, 2] - geom_xpos[b, 2]
                if np.sqrt(g0 * g0 + g1 * g1 + g2 * g2) - rbound[a] - rbound[b] >= best:
                    continue
            distance = mjc.geom_distance(functions[mjc.GEOM_DISTANCE], model, data, a, b, best, fromto.ctypes.data)
            if distance < best:
                best = distance
    return best


@njit(cache=True)
def _nearest_extra(functions, model, data, extra, fromto, geom_xpos, rbound, best):  # pragma: no cover - compiled
    """As :func:`_nearest_pair` over the scene's and the arm's own pairs ``extra`` (E, 5): geoms ``extra[e, 0]``
    and ``extra[e, 1]``. (The two loops' common test is not one compiled function: so written, measured, the refuge
    search took five times as long.)"""
    for e in range(extra.shape[0]):
        a, b = extra[e, 0], extra[e, 1]
        if rbound[a] > 0.0 and rbound[b] > 0.0:
            g0 = geom_xpos[a, 0] - geom_xpos[b, 0]
            g1 = geom_xpos[a, 1] - geom_xpos[b, 1]
            g2 = geom_xpos[a, 2] - geom_xpos[b, 2]
            if np.sqrt(g0 * g0 + g1 * g1 + g2 * g2) - rbound[a] - rbound[b] >= best:
                continue
        distance = mjc.geom_distance(functions[mjc.GEOM_DISTANCE], model, data, np.int32(a), np.int32(b), best,
                                     fromto.ctypes.data)
        if distance < best:
            best = distance
    return best


@njit(cache=True)
def _pose(q, qpos, qvel, qpos0, index):  # pragma: no cover - compiled
    """The arm at rest at ``q`` (its other joints at ``qpos0``), into MjData's ``qpos`` and ``qvel``."""
    for i in range(qpos.size):
        qpos[i] = qpos0[i]
    for i in range(qvel.size):
        qvel[i] = 0.0
    for i in range(q.size):
        qpos[index[0, i]] = q[i]


@njit(cache=True)
def _pose_and_obstacles(q, centres, orientation, qpos, qvel, qpos0, index, mocap_pos, mocap_quat,
                        mocap):  # pragma: no cover - compiled
    """The arm at rest at ``q`` (its other joints at ``qpos0``) and the obstacles' mocap bodies at ``centres`` (K, 3)
    in ``orientation`` (K, 4), into MjData's arrays (``mj_kinematics`` to follow)."""
    _pose(q, qpos, qvel, qpos0, index)
    for o in range(mocap.size):
        for a in range(3):
            mocap_pos[mocap[o], a] = centres[o, a]
        for a in range(4):
            mocap_quat[mocap[o], a] = orientation[o, a]


@record_type
class FollowFieldsType(types.StructRef):
    """The numba type of :class:`FollowFields`."""


@record_class(FollowFieldsType, ("tracking", "pull", "functions", "model", "data", "qpos", "qvel", "qpos0", "index",
                                 "xpos", "site_xpos", "ee_site", "ee_body", "axes", "jac", "tip", "tip_jac",
                                 "tip_jdot_dq"))
class FollowFields(structref.StructRefProxy):
    """:func:`_follow_targets`'s outs and MuJoCo's buffers, by name (:mod:`controller.records`)."""


@njit(cache=True)
def _follow_fields(*fields):  # pragma: no cover - compiled
    return FollowFields(*fields)


@njit(cache=True)
def _follow_targets_of(plan_q, plan_dq, plan_acc, tau, s, w, kp, kd, q, dq, target, f):  # pragma: no cover - compiled
    """:func:`_follow_targets` with its outs and MuJoCo's buffers in the record ``f`` (:class:`FollowFields`)."""
    _follow_targets(plan_q, plan_dq, plan_acc, tau, s, w, kp, kd, q, dq, target, f.tracking, f.pull, f.functions,
                    f.model, f.data, f.qpos, f.qvel, f.qpos0, f.index, f.xpos, f.site_xpos, f.ee_site, f.ee_body,
                    f.axes, f.jac, f.tip, f.tip_jac, f.tip_jdot_dq)


@njit(cache=True)
def _follow_targets(plan_q, plan_dq, plan_acc, tau, s, w, kp, kd, q, dq, target, tracking, pull, functions, model,
                    data, qpos, qvel, qpos0, index, xpos, site_xpos, ee_site, ee_body, axes, jac, tip, tip_jac,
                    tip_jdot_dq):  # pragma: no cover - compiled
    """:meth:`MujocoLinearizer.follow_targets` with ``w`` > 0: the plan's state at ``s``, its tip motion
    (:func:`_tip_motion`), the tracking rows blended towards it into ``tracking`` (3, m), and the pull into ``pull``
    (n,), each operation as the numpy base class's (``np.dot`` for its matrix products)."""
    q_p, dq_p, a_p = _plan_state(plan_q, plan_dq, plan_acc, tau, s)
    _tip_motion(q_p, dq_p, functions, model, data, qpos, qvel, qpos0, index, xpos, site_xpos, ee_site, ee_body, axes,
                jac, tip, tip_jac, tip_jdot_dq)
    velocity, acceleration = np.dot(tip_jac, dq_p), np.dot(tip_jac, a_p)
    keep = 1 - w
    for a in range(tip.size):
        tracking[0, a] = keep * target[0, a] + w * tip[a]
        tracking[1, a] = keep * target[1, a] + w * velocity[a]
        tracking[2, a] = keep * target[2, a] + w * (acceleration[a] + tip_jdot_dq[a])
    _pull(q_p, dq_p, a_p, kp, kd, q, dq, pull)


@njit(cache=True)
def _plan_pull(plan_q, plan_dq, plan_acc, tau, s, kp, kd, q, dq, pull):  # pragma: no cover - compiled
    q_p, dq_p, a_p = _plan_state(plan_q, plan_dq, plan_acc, tau, s)
    _pull(q_p, dq_p, a_p, kp, kd, q, dq, pull)


@njit(cache=True)
def _pull(q_p, dq_p, a_p, kp, kd, q, dq, pull):  # pragma: no cover - compiled
    """The plan's acceleration plus the pull towards its trajectory, into ``pull``."""
    for i in range(q.size):
        pull[i] = a_p[i] + kp * (q_p[i] - q[i]) + kd * (dq_p[i] - dq[i])


@njit(cache=True)
def _tip_motion(q, dq, functions, model, data, qpos, qvel, qpos0, index, xpos, site_xpos, ee_site, ee_body, axes, jac,
                tip, tip_jac, tip_jdot_dq):  # pragma: no cover - compiled
    """The arm at ``(q, dq)`` (its other joints at ``qpos0``, at rest): the tip, its Jacobian and ``Jdot dq`` along
    ``axes``, into ``tip``, ``tip_jac`` and ``tip_jdot_dq``."""
    _pose(q, qpos, qvel, qpos0, index)
    for i in range(q.size):
        qvel[index[1, i]] = dq[i]
    mjc.call(functions[mjc.KINEMATICS], model, data)
    mjc.call(functions[mjc.COM_POS], model, data)
    mjc.call(functions[mjc.COM_VEL], model, data)
    point = np.empty(3)
    _tip_and_jacobian(functions, model, data, xpos, site_xpos, ee_site, ee_body, axes, index, jac, point, tip,
                      tip_jac)
    jacp, jacr = jac[0], jac[1]
    mjc.jacobian(functions[mjc.JAC_DOT], model, data, jacp.ctypes.data, jacr.ctypes.data, point.ctypes.data,
                 np.int32(ee_body))
    for row in range(axes.size):
        total = 0.0
        for i in range(q.size):
            total += jacp[axes[row], index[1, i]] * dq[i]
        tip_jdot_dq[row] = total


@njit(cache=True)
def _tip_and_jacobian(functions, model, data, xpos, site_xpos, ee_site, ee_body, axes, index, jac, point, tip,
                      tip_jac):  # pragma: no cover - compiled
    """The tip now (the end-effector site's position, else its body's) into ``point`` (3,), and along ``axes`` into
    ``tip`` (m,), with its Jacobian in the arm's joints (``mj_jac``, into ``jac``) into ``tip_jac`` (m, n)."""
    for a in range(3):
        point[a] = site_xpos[ee_site, a] if ee_site >= 0 else xpos[ee_body, a]
    jacp, jacr = jac[0], jac[1]
    mjc.jacobian(functions[mjc.JAC], model, data, jacp.ctypes.data, jacr.ctypes.data, point.ctypes.data,
                 np.int32(ee_body))
    for row in range(axes.size):
        tip[row] = point[axes[row]]
        for i in range(tip_jac.shape[1]):
            tip_jac[row, i] = jacp[axes[row], index[1, i]]


@njit(cache=True)
def _least_distances(poses, centres, orientation, far, floor, rising, functions, model, data, qpos, qvel, qpos0,
                     index, mocap_pos, mocap_quat, mocap, links, obstacles, extra, fromto, geom_xpos, rbound,
                     out):  # pragma: no cover - compiled
    """``out[c]``: the least ``mj_geomDistance`` (at most ``far``) of every pair ``(links[0, l], obstacles[o])``
    over the arm at rest at ``poses[c, t]`` (C, T, n) with the obstacles at ``centres[t]`` (T, K, 3); a motion is
    left at its first time nearer than ``floor`` (its ``out`` then below the floor), and with ``rising`` the floor
    rises to each motion's least distance above it.

    Pairs too far apart to lower the least so far are skipped (:func:`_nearest_pair`): the same result."""
    C, T = poses.shape[:2]
    for c in range(C):
        best = far
        for t in range(T):
            _pose_and_obstacles(poses[c, t], centres[t], orientation, qpos, qvel, qpos0, index, mocap_pos,
                                mocap_quat, mocap)
            mjc.call(functions[mjc.KINEMATICS], model, data)
            best = _nearest_pair(functions, model, data, links, obstacles, fromto, geom_xpos, rbound, best)
            best = _nearest_extra(functions, model, data, extra, fromto, geom_xpos, rbound, best)
            if best < floor:
                break
        out[c] = best
        if rising and best > floor:
            floor = best


@njit(cache=True)
def _linearize(qbar, centres, orientation, within, functions, model, data, qpos, qvel, qpos0, index, mocap_pos,
               mocap_quat, mocap, xpos, site_xpos, ee_site, ee_body, axes, links, obstacles, extra, jac, jac_other,
               fromto, tip, tip_jac, row_index, row_distance, row_gradient):  # pragma: no cover - compiled
    """:meth:`MujocoLinearizer.linearize` at every knot: the arm at rest at ``qbar[k]`` and the obstacles at
    ``centres[k]`` in ``orientation``, then ``mj_kinematics``, ``mj_comPos``, the tip and its Jacobian along
    ``axes``, and every pair ``(links[0, l], obstacles[o])``, then every scene and own pair of ``extra``, nearer
    than ``within``: its row (:func:`_distance_row`). Returns the number of rows."""
    N = qbar.shape[0]
    point = np.zeros(3)
    count = 0
    for k in range(N):
        _pose_and_obstacles(qbar[k], centres[k], orientation, qpos, qvel, qpos0, index, mocap_pos, mocap_quat,
                            mocap)
        mjc.call(functions[mjc.KINEMATICS], model, data)
        mjc.call(functions[mjc.COM_POS], model, data)
        _tip_and_jacobian(functions, model, data, xpos, site_xpos, ee_site, ee_body, axes, index, jac, point, tip[k],
                          tip_jac[k])
        if not np.isfinite(within):
            continue
        for link in range(links.shape[1]):
            for o in range(obstacles.size):
                count = _distance_row(functions, model, data, links[0, link], obstacles[o], links[1, link], -1,
                                      within, fromto, jac, jac_other, point, index, k, link, o, row_index,
                                      row_distance, row_gradient, count)
        for e in range(extra.shape[0]):  # the scene's and the arm's own pairs
            count = _distance_row(functions, model, data, extra[e, 0], extra[e, 1], links[1, extra[e, 2]],
                                  extra[e, 4], within, fromto, jac, jac_other, point, index, k, extra[e, 2],
                                  extra[e, 3], row_index, row_distance, row_gradient, count)
    return count


@njit(cache=True)
def _distance_row(functions, model, data, a, b, body_a, body_b, within, fromto, jac, jac_other, point, index, k,
                  link, column, row_index, row_distance, row_gradient, count):  # pragma: no cover - compiled
    """Row ``count`` for the pair of geoms ``a`` (a link's, on ``body_a``) and ``b`` if nearer than ``within``:
    knot ``k``, ``link``, obstacle ``column``, its ``mj_geomDistance`` and gradient ``n^T (J_a - J_b)`` at the
    nearest points, ``n`` from ``b``'s surface to ``a``'s (``J_b`` only where ``body_b`` >= 0: the arm's own geom).
    Returns the rows' count after it."""
    distance = mjc.checked_distance(mjc.geom_distance(functions[mjc.GEOM_DISTANCE], model, data, np.int32(a),
                                                      np.int32(b), within, fromto.ctypes.data), fromto)
    if distance >= within:
        return count
    g0, g1, g2 = fromto[0] - fromto[3], fromto[1] - fromto[4], fromto[2] - fromto[5]
    norm = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if norm < 1e-12:  # touching at one point: no direction to move away along
        return count
    sign = -1.0 if distance < 0.0 else 1.0  # overlapping: MuJoCo's points cross over
    n0, n1, n2 = sign * g0 / norm, sign * g1 / norm, sign * g2 / norm
    jacp, jacr = jac[0], jac[1]
    for i in range(3):
        point[i] = fromto[i]
    mjc.jacobian(functions[mjc.JAC], model, data, jacp.ctypes.data, jacr.ctypes.data, point.ctypes.data,
                 np.int32(body_a))
    row_index[count, 0], row_index[count, 1], row_index[count, 2] = k, link, column
    row_distance[count] = distance
    for i in range(index.shape[1]):
        d = index[1, i]
        row_gradient[count, i] = n0 * jacp[0, d] + n1 * jacp[1, d] + n2 * jacp[2, d]
    if body_b >= 0:
        op, orr = jac_other[0], jac_other[1]
        for i in range(3):
            point[i] = fromto[3 + i]
        mjc.jacobian(functions[mjc.JAC], model, data, op.ctypes.data, orr.ctypes.data, point.ctypes.data,
                     np.int32(body_b))
        for i in range(index.shape[1]):
            d = index[1, i]
            row_gradient[count, i] -= n0 * op[0, d] + n1 * op[1, d] + n2 * op[2, d]
    return count + 1


class MujocoArm(Arm):
    """Any MJCF arm (:class:`~sim.mujoco_robot.MujocoRobot`) with its distance ``query``: its one-step QP built in
    one compiled call where the query is MuJoCo's geom-pair distance (:class:`~sim.mujoco_step.CompiledArmController`)
    unless ``compiled`` is False (the numpy :class:`~controller.generic.GenericController`, the same QP); the plan's
    kinematics MuJoCo's (:class:`MujocoLinearizer`), its limits the robot's."""

    def __init__(self, robot, query, compiled: bool = True):
        self.robot, self.query = robot, query
        self.compiled = compiled and isinstance(query, MujocoGeomDistance)
        self._kinematics = None

    def one_step(self, params, solver, q_home, follow=None):
        if self.compiled:
            return CompiledArmController(self.robot, params, solver, q_home, self.query, follow=follow)
        terms = DEFAULT_TERMS if follow is None else (TrackingTerm(), JointLimitTerm(), follow, BarrierTerm())
        return GenericController(self.robot, params, solver, q_home, self.query, terms=terms)

    def follower(self, params, solver, q_home) -> ArmFollower:
        follow = FollowPlanTerm()
        return ArmFollower(self.one_step(params, solver, q_home, follow), follow, self.linearizer())

    def linearizer(self) -> MujocoLinearizer:
        """The plan's kinematics, made once: the follower's tip motion is the same object's."""
        if self._kinematics is None:
            self._kinematics = MujocoLinearizer(self.robot, self.query)
        return self._kinematics

    def plan_limits(self):
        limits = self.robot.limits
        return limits.lower, limits.upper, limits.velocity, limits.acceleration

    def plan_path(self, path):
        """``path`` itself where it has ``trajectory(times)`` (the same samples as its calls, at every knot in
        one vectorised call), else a :class:`~controller.predictive.SampledPath` of its calls."""
        return path if callable(getattr(path, "trajectory", None)) else SampledPath(path)



def arm_controller(name: str, robot, params, solver, q_home, query, path, predictor=None, settings=None,
                   compiled: bool = True):
    """The controller ``name`` (``--controller`` with ``--ee``) on ``robot`` with the distance ``query``
    (:func:`~controller.arm.make_controller` on the :class:`MujocoArm`); ``path(t) -> (r, dr, ddr)`` along its tip
    axes (the plans look ahead along it, with the ``predictor`` and horizon ``settings`` given)."""
    return make_controller(name, MujocoArm(robot, query, compiled), params, solver, q_home, path, predictor, settings)
