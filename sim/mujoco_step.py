"""The generic path's compiled step on a MuJoCo arm: the one-step controller of :mod:`controller.generic` with
:class:`~sim.mujoco_robot.MujocoRobot` kinematics and :class:`~sim.mujoco_distance.MujocoGeomDistance` pairs, built
in one compiled call into a :class:`~controller.workspace.StepWorkspace`, then solved in place by the solver's
``solve_into`` (the network and DAQP have compiled paths there).

It computes what :func:`~controller.generic.build_generic_qp` does with :data:`~controller.generic.DEFAULT_TERMS`,
calling the same MuJoCo functions from compiled code (:mod:`sim.mjc`): ``mj_kinematics``, ``mj_comPos``,
``mj_comVel``, then ``mj_jac`` and ``mj_jacDot`` once per body, ``mj_geomDistance`` once per pair. The numpy path
stays the reference, and any term list other than the default takes it; ``tests/test_compiled_arm_step.py`` checks
that both build the same QP. A MuJoCo arm's reactive and paper controllers use this one
(:func:`~sim.mujoco_plan.arm_controller`, ``compiled=False`` for the numpy one).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from armsim.controller.errors import InvalidParameterError
from armsim.controller.generic import DEFAULT_TERMS, GenericController
from armsim.controller.records import build, record_class, record_type
from armsim.controller.solvers.base import SolverResult
from armsim.controller.surface_kernel import (
    PAIR_COLUMNS,
    PAIR_DISTANCE,
    PAIR_DRIFT,
    PAIR_LINK,
    PAIR_OBSTACLE,
    PAIR_RATE,
    PAIR_SLIDING,
    PAIR_TOUCHING,
    cross,
)
from armsim.controller.terms.bicriteria import _objective
from armsim.controller.terms.joint_bounds import _joint_bounds
from armsim.controller.terms.obstacle import brake_early, broadphase_reach
from armsim.controller.workspace import (
    ANGLE_DAMPING,
    BETA,
    BRAKEABLE,
    BRAKING_BAND,
    BRAKING_GAIN,
    D1,
    DT,
    GAMMA,
    K1,
    K2,
    KAPPA1,
    KAPPA2,
    SAFETY_DISTANCE,
    SLIDING,
    VARTHETA,
    VIABLE,
    W1,
    W2,
    StepWorkspace,
    parameter_vector,
    stack_constraints,
)
from armsim.sim import mjc
from armsim.sim.mujoco_distance import MujocoGeomDistance, _name, _pair_rows, pairs_of
from armsim.sim.mujoco_robot import MujocoRobot, MujocoRobotState


@record_type
class ArmStepFieldsType(types.StructRef):
    """The numba type of :class:`ArmStepFields`."""


#: What :func:`_arm_step` reads or writes besides the step's inputs (see its arguments).
ARM_STEP_FIELDS = (
    "functions", "model", "data", "qpos", "qvel", "qpos0", "index", "mocap_pos",
    "mocap_quat", "mocap", "xpos", "site_xpos", "bodies", "ee_site", "tip_frame", "link_frame",
    "jac", "frames", "frame_jac", "axes", "q_home", "limits", "p", "avoid",
    "pairs", "geom_type", "geom_size", "geom_xpos", "geom_xmat", "geom_reach", "planes", "plane_range",
    "detection", "reach", "first_self", "motions", "link_jo", "link_jw", "out", "pair_rows", "rate", "H",
    "c", "A", "b", "G", "h", "lo", "hi", "rows",
    "upper", "lower", "tip_out",
)


@record_class(ArmStepFieldsType, ARM_STEP_FIELDS)
class ArmStepFields(structref.StructRefProxy):
    """Everything :func:`_arm_step` reads or writes but the step's inputs, by name (:mod:`controller.records`)."""


@njit(cache=True)
def _arm_step_fields(*fields):  # pragma: no cover - compiled
    return ArmStepFields(*fields)


class CompiledArmController(GenericController):
    """:class:`~controller.generic.GenericController` with the default terms, MuJoCo kinematics and the geom-pair
    distance, its step built by one compiled kernel. ``step`` returns what the numpy controller's does; its ``qp``
    is the workspace's (valid until the next step). With ``follow`` (a
    :class:`~controller.predictive.FollowPlanTerm`), that term takes the bi-criteria objective's place: the
    predictive controller's 1 kHz QP."""

    def __init__(self, robot: MujocoRobot, params, solver, q_home, query: MujocoGeomDistance, follow=None):
        super().__init__(robot, params, solver, q_home, query, DEFAULT_TERMS)
        # The predictive controller's FollowPlanTerm in the bi-criteria objective's place: the same Hessian, the
        # linear term -H00 target (controller/predictive.py).
        self.follow = follow
        m, d = robot.model, robot.data
        K, L, n, P = len(query.geoms), robot.n_links, robot.n, query._pairs.shape[0]
        S = len(query.scene_geoms)  # the scene's static geoms, after the moving obstacles
        self.ws = ws = StepWorkspace(n, K, params.avoidance, tracking=len(robot.tip_axes), links=L, pairs=P)
        # One frame per body: every link's body, then the end effector's.
        bodies = list(dict.fromkeys([int(b) for b in robot.link_bodies] + [int(robot.ee_body)]))
        F = len(bodies)
        self._out, self._rows = np.zeros((P, PAIR_COLUMNS)), np.zeros((P, n))
        self._link_of_pair = query._pairs[:, PAIR_LINK].copy()
        self._obstacle_of_pair = query._pairs[:, PAIR_OBSTACLE].copy()
        limits = robot.limits
        # Everything the kernel reads or writes but the step's inputs, by name. MjData's arrays are views of
        # its buffers, which stay where they are for the data's life; fetching them once saves the bindings' calls.
        # They go to the kernel as one record (every argument costs numba's dispatcher a type check per call).
        model_address, data_address = mjc.addresses(m, d)
        self._fields = build(
            _arm_step_fields, ArmStepFields, functions=mjc.FUNCTIONS, model=model_address, data=data_address,
            qpos=d.qpos, qvel=d.qvel, qpos0=m.qpos0, index=np.stack([robot.qpos, robot.dofs]).astype(np.int64),
            mocap_pos=d.mocap_pos, mocap_quat=d.mocap_quat, mocap=np.array(query.mocap, dtype=np.int64),
            xpos=d.xpos, site_xpos=d.site_xpos, bodies=np.array(bodies, dtype=np.int32), ee_site=int(robot.ee_site),
            tip_frame=bodies.index(int(robot.ee_body)),
            link_frame=np.array([bodies.index(int(b)) for b in robot.link_bodies], dtype=np.int64),
            jac=np.zeros((2, 3, m.nv)), frames=np.zeros((F, 4, 3)), frame_jac=np.zeros((F, 2, 3, n)),
            axes=np.array(robot.tip_axes, dtype=np.int64), q_home=self.q_home,
            limits=np.ascontiguousarray(np.stack([limits.lower, limits.upper, limits.velocity, limits.acceleration]),
                                        dtype=float),
            p=parameter_vector(params), avoid=bool(ws.avoid), pairs=query._pairs, geom_type=m.geom_type,
            geom_size=m.geom_size, geom_xpos=d.geom_xpos, geom_xmat=d.geom_xmat, geom_reach=query._reach,
            reach=broadphase_reach(params) if query.broadphase else np.zeros(0), planes=query._planes,
            plane_range=query._plane_range, detection=query.detection, first_self=int(query.first_self),
            motions=np.zeros((L + K + S, 5, 3)), link_jo=np.zeros((L, 3, n)), link_jw=np.zeros((L, 3, n)),
            out=self._out, pair_rows=self._rows, rate=np.zeros(P), H=ws.H, c=ws.c, A=ws.A, b=ws.b, G=ws.G, h=ws.h,
            lo=ws.lo, hi=ws.hi, rows=ws.rows, upper=ws.upper, lower=ws.lower, tip_out=ws.ee)
        self.bounds_crossed = False

    def step_into(self, q, dq, target, motion, orientation) -> None:
        """The loop's fast path: the step's QP built and solved in :attr:`ws` (command ``ws.x``, verdict
        ``ws.result``, tip ``ws.ee``); every pair's distance, rates and nearest points in :attr:`pair_out` (P,
        ``PAIR_COLUMNS``), as :func:`~controller.surface_kernel.pair_rates` gives them. ``q, dq`` (n,) float
        arrays; ``target`` (3, m): ``r, dr, ddr`` along the tip axes; ``motion`` (4, K, 3): the obstacles' centres
        [m], velocities [m/s], accelerations [m/s^2] and angular velocities [rad/s]; ``orientation`` (K, 4)
        their quaternions."""
        crossed, touching = _arm_step(q, dq, target, motion, orientation, self._fields)
        if touching >= 0:
            m, bad = self.robot.model, self.query._pairs[touching]
            raise InvalidParameterError(f"link geom {_name(m, int(bad[0]))!r} touches obstacle geom "
                                        f"{_name(m, int(bad[1]))!r}: no distance rates")
        self.bounds_crossed = bool(crossed)
        if self.follow is not None:
            ws = self.ws
            ws.c[:] = -ws.H[0, 0] * self.follow.target
        self.solver.solve_into(self.ws)

    @property
    def pair_out(self) -> np.ndarray:
        return self._out

    def loop_buffers(self, n_obstacles: int):
        """``(ws, pair_out)``, this controller's own (see :meth:`GenericController.loop_buffers`)."""
        return self.ws, self._out

    def step(self, q, dq, r, dr, ddr, centres, vel, acc):
        """(ddq, result, qp, pairs), as :meth:`GenericController.step`."""
        robot, query, ws = self.robot, self.query, self.ws
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (robot.n,) or dq.shape != (robot.n,):
            raise InvalidParameterError(f"q and dq must have shape ({robot.n},); got {q.shape} and {dq.shape}")
        motion = np.array((centres, vel, acc, query.spin), dtype=float).reshape(4, -1, 3)
        if motion.shape[1] != len(query.geoms):
            raise InvalidParameterError(f"{motion.shape[1]} obstacle centres for {len(query.geoms)} obstacle geoms")
        self.step_into(q, dq, np.array((r, dr, ddr), dtype=float), motion,
                       np.ascontiguousarray(query.orientation, dtype=float))
        self.state = MujocoRobotState(robot, q, dq)  # the kernel left MuJoCo's data at this state
        pairs = None
        if ws.avoid:
            out = self._out
            pairs = pairs_of(out, self._rows, self._link_of_pair, self._obstacle_of_pair)
        ddq = ws.x.copy()
        return ddq, SolverResult.from_flags(ddq, ws.result), ws.qp, pairs


@njit(cache=True)
def _arm_step(q, dq, target, motion, orientation, f):  # pragma: no cover - compiled
    """One step's QP in place (:func:`_arm_step_of`, its arguments but the inputs read from the record ``f``, an
    :class:`ArmStepFields`). Returns ``(crossed, touching)``."""
    return _arm_step_of(q, dq, target, motion, orientation, f.functions, f.model, f.data, f.qpos, f.qvel, f.qpos0,
                        f.index, f.mocap_pos, f.mocap_quat, f.mocap, f.xpos, f.site_xpos, f.bodies, f.ee_site,
                        f.tip_frame, f.link_frame, f.jac, f.frames, f.frame_jac, f.axes, f.q_home, f.limits, f.p,
                        f.avoid, f.pairs, f.geom_type, f.geom_size, f.geom_xpos, f.geom_xmat, f.geom_reach,
                        f.reach, f.planes, f.plane_range, f.detection, f.first_self, f.motions, f.link_jo,
                        f.link_jw, f.out, f.pair_rows, f.rate, f.H, f.c, f.A, f.b, f.G, f.h, f.lo, f.hi, f.rows,
                        f.upper, f.lower, f.tip_out)


@njit(cache=True)
def _arm_step_of(q, dq, target, motion, orientation, functions, model, data, qpos, qvel, qpos0, index, mocap_pos,
              mocap_quat, mocap, xpos, site_xpos, bodies, ee_site, tip_frame, link_frame, jac, frames, frame_jac, axes,
              q_home, limits, p, avoid, pairs, geom_type, geom_size, geom_xpos, geom_xmat, geom_reach, reach, planes,
              plane_range, detection, first_self, motions, link_jo, link_jw, out, pair_rows, rate, H, c, A, b, G, h,
              lo, hi, rows, upper, lower, tip_out):  # pragma: no cover - compiled
    """One step's QP in place (see the module's description).

    Inputs: ``q, dq`` (n,); ``target`` (3, m): ``r, dr, ddr`` along the tip axes; ``motion`` (4, K, 3): the obstacles'
    centres, velocities, accelerations and angular velocities; ``orientation`` (K, 4) their quaternions. ``index``
    (2, n): each joint's qpos and dof address; ``frames`` (F, 4, 3): each body's origin, origin acceleration at
    ``ddq = 0``, angular acceleration and angular velocity; ``frame_jac`` (F, 2, 3, n): its origin's and its angular
    Jacobian; ``limits`` (4, n): lower and upper angle, speed and acceleration limits; ``p``:
    :func:`~controller.workspace.parameter_vector`. Returns ``(crossed, touching)``: whether a joint's bounds crossed
    and were resolved, and the first pair whose geoms touch (-1: none)."""
    _place(q, dq, motion, orientation, functions, model, data, qpos, qvel, qpos0, index, mocap_pos, mocap_quat,
           mocap)
    _body_frames(dq, functions, model, data, xpos, bodies, index, jac, frames, frame_jac)
    _tracking_rows(dq, target, xpos, site_xpos, bodies, ee_site, tip_frame, frames, frame_jac, axes, p, A, b,
                   tip_out)
    # Joint limits as acceleration bounds, then the objective.
    low, high, crossed = _joint_bounds(q, dq, limits[0], limits[1], limits[2], limits[3], p[KAPPA1], p[KAPPA2],
                                       p[VARTHETA], p[ANGLE_DAMPING], p[VIABLE] > 0.5, p[DT])
    lo[:] = low
    hi[:] = high
    _objective(q, q_home, p[W1], p[W2], p[D1], H, c)
    touching = -1
    if avoid:
        touching = _barrier_rows(dq, motion, functions, model, data, link_frame, mocap, frames, frame_jac, p, pairs,
                                 geom_type, geom_size, geom_xpos, geom_xmat, geom_reach, reach, planes,
                                 plane_range, detection, first_self, motions, link_jo, link_jw, out, pair_rows, rate,
                                 G, h, lo, hi)
    stack_constraints(G, h, A, b, lo, hi, rows, upper, lower)
    return crossed, touching


@njit(cache=True, inline="always")
def _place(q, dq, motion, orientation, functions, model, data, qpos, qvel, qpos0, index, mocap_pos, mocap_quat,
           mocap):  # pragma: no cover - compiled
    """:func:`_arm_step`'s state: the model's reference pose with the arm at ``(q, dq)`` and the obstacles where they
    are now, then MuJoCo's kinematics, centres of mass and their velocities."""
    n = q.size
    for i in range(qpos.size):
        qpos[i] = qpos0[i]
    for i in range(qvel.size):
        qvel[i] = 0.0
    for i in range(n):
        qpos[index[0, i]] = q[i]
        qvel[index[1, i]] = dq[i]
    for k in range(mocap.size):
        for a in range(3):
            mocap_pos[mocap[k], a] = motion[0, k, a]
        for a in range(4):
            mocap_quat[mocap[k], a] = orientation[k, a]
    mjc.call(functions[mjc.KINEMATICS], model, data)
    mjc.call(functions[mjc.COM_POS], model, data)
    mjc.call(functions[mjc.COM_VEL], model, data)


@njit(cache=True, inline="always")
def _body_frames(dq, functions, model, data, xpos, bodies, index, jac, frames, frame_jac):  # pragma: no cover
    """:func:`_arm_step`'s body motions: each body's origin, its Jacobians and its accelerations at ``ddq = 0``."""
    n = dq.size
    jacp, jacr = jac[0], jac[1]
    for f in range(bodies.size):
        body = bodies[f]
        for a in range(3):
            frames[f, 0, a] = xpos[body, a]
        origin = frames[f, 0]
        mjc.jacobian(functions[mjc.JAC], model, data, jacp.ctypes.data, jacr.ctypes.data, origin.ctypes.data, body)
        for a in range(3):
            for i in range(n):
                frame_jac[f, 0, a, i] = jacp[a, index[1, i]]
                frame_jac[f, 1, a, i] = jacr[a, index[1, i]]
        mjc.jacobian(functions[mjc.JAC_DOT], model, data, jacp.ctypes.data, jacr.ctypes.data, origin.ctypes.data,
                     body)
        for a in range(3):
            s_acc, s_alpha, s_w = 0.0, 0.0, 0.0
            for i in range(n):
                s_acc += jacp[a, index[1, i]] * dq[i]
                s_alpha += jacr[a, index[1, i]] * dq[i]
                s_w += frame_jac[f, 1, a, i] * dq[i]
            frames[f, 1, a], frames[f, 2, a], frames[f, 3, a] = s_acc, s_alpha, s_w


@njit(cache=True, inline="always")
def _tracking_rows(dq, target, xpos, site_xpos, bodies, ee_site, tip_frame, frames, frame_jac, axes, p, A, b,
                   tip_out):  # pragma: no cover - compiled
    """:func:`_arm_step`'s tracking rows: ``J ddq = ddr - Jdot dq - beta (J dq - dr) - gamma (x - r)`` along the tip
    axes, with the tip's ``J = J_o - [arm]x J_w`` and ``Jdot dq = a_o + alpha x arm + w x (w x arm)``, ``arm`` from
    the body's origin to the tip."""
    n = dq.size
    f = tip_frame
    t0, t1, t2 = ((site_xpos[ee_site, 0], site_xpos[ee_site, 1], site_xpos[ee_site, 2]) if ee_site >= 0 else
                  (xpos[bodies[f], 0], xpos[bodies[f], 1], xpos[bodies[f], 2]))
    tip = np.array([t0, t1, t2])
    arm = tip - frames[f, 0]
    w, alpha = frames[f, 3], frames[f, 2]
    jdot_dq = frames[f, 1] + cross(alpha, arm) + cross(w, cross(w, arm))
    jo, jw = frame_jac[f, 0], frame_jac[f, 1]
    for row in range(axes.size):
        ax = axes[row]
        u, v = (ax + 1) % 3, (ax + 2) % 3
        speed = 0.0
        for i in range(n):
            # (J_o - [arm]x J_w)[ax, i] = J_o[ax, i] + (J_w[:, i] x arm)[ax]
            A[row, i] = jo[ax, i] + jw[u, i] * arm[v] - jw[v, i] * arm[u]
            speed += A[row, i] * dq[i]
        tip_out[row] = tip[ax]
        b[row] = (target[2, row] - jdot_dq[ax] - p[BETA] * (speed - target[1, row])
                  - p[GAMMA] * (tip[ax] - target[0, row]))


@njit(cache=True)
def _barrier_rows(dq, motion, functions, model, data, link_frame, mocap, frames, frame_jac, p, pairs, geom_type,
                  geom_size, geom_xpos, geom_xmat, geom_reach, reach, planes, plane_range, detection, first_self,
                  motions, link_jo, link_jw, out, pair_rows, rate, G, h, lo, hi):  # pragma: no cover - compiled
    """:func:`_arm_step`'s barrier rows: every link's and obstacle's motion, every pair's distance and rates, the
    second-order barrier (and the braking rows) into ``G, h``. Returns the first pair whose geoms touch (-1: none)."""
    n = dq.size
    L, K = link_frame.size, mocap.size
    for link in range(L):
        f = link_frame[link]
        for a in range(3):
            v = 0.0
            for i in range(n):
                link_jo[link, a, i] = frame_jac[f, 0, a, i]
                link_jw[link, a, i] = frame_jac[f, 1, a, i]
                v += frame_jac[f, 0, a, i] * dq[i]
            motions[link, 0, a], motions[link, 1, a], motions[link, 2, a] = frames[f, 0, a], v, frames[f, 1, a]
            motions[link, 3, a], motions[link, 4, a] = frames[f, 3, a], frames[f, 2, a]
    for k in range(K):
        for a in range(3):
            motions[L + k, 0, a], motions[L + k, 1, a] = motion[0, k, a], motion[1, k, a]
            motions[L + k, 2, a], motions[L + k, 3, a], motions[L + k, 4, a] = motion[2, k, a], motion[3, k, a], 0.0
    _pair_rows(functions[mjc.GEOM_DISTANCE], model, data, pairs, geom_type, geom_size, geom_xpos, geom_xmat,
               geom_reach, planes, plane_range, motions, link_jo, link_jw, detection, first_self, reach, dq, lo, hi,
               out, pair_rows)
    k1, k2, safety = p[K1], p[K2], p[SAFETY_DISTANCE]
    touching = -1
    for row in range(out.shape[0]):
        if out[row, PAIR_TOUCHING] != 0.0 and touching < 0:
            touching = row
        rate[row] = out[row, PAIR_RATE]
        h[row] = ((k1 + k2) * out[row, PAIR_RATE] + k1 * k2 * (out[row, PAIR_DISTANCE] - safety)
                  + out[row, PAIR_DRIFT])
        if p[SLIDING] < 0.5:  # the paper's barrier: the material points' own second derivative, no sliding
            h[row] += out[row, PAIR_SLIDING]
        for i in range(n):
            G[row, i] = -pair_rows[row, i]
    if p[BRAKEABLE] > 0.5:
        brake_early(G, h, rate, out[:, PAIR_DISTANCE] - safety, lo, hi, k1, k2, p[BRAKING_GAIN], p[BRAKING_BAND])
    return touching
