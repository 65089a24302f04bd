"""Any MJCF arm as a :class:`~controller.robot.Robot`: kinematics from MuJoCo (``mj_kinematics``, ``mj_comPos``,
``mj_comVel``, then ``mj_jac`` and ``mj_jacDot`` at each body's origin, once per state).

The arm is the chain of hinge and slide joints from the end effector (a site or a body) up to the world; every
other joint of the model keeps its value of the model's reference pose (``qpos0``). Its collision links are the
geoms of the bodies the chain's joints move (for capsules, their centre lines are the segments the paper's distance
uses; any primitive works with the geom-pair distance).
"""

from __future__ import annotations

import mujoco
import numpy as np

from armsim.controller.errors import InvalidParameterError
from armsim.controller.params import Params
from armsim.controller.robot import JointLimits, Robot, RobotState
from armsim.controller.surfaces import cross, skew

_ARM_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def hangs_from(model, body: int, first: int) -> bool:
    """Whether ``body`` is ``first`` or hangs from it."""
    b = body
    while b > 0 and b != first:
        b = int(model.body_parentid[b])
    return b == first


def _name(model, kind, index) -> str:
    return mujoco.mj_id2name(model, kind, index) or f"#{index}"


class MujocoRobot(Robot):
    """The chain of ``model`` that ends at ``ee`` (a site or a body name).

    Args:
        model: the compiled MjModel.
        ee: name of the end-effector site or body.
        tip_axes: world axes the tip is tracked along (default all three).
        velocity, acceleration: each joint's speed [rad/s] and acceleration [rad/s^2] limit, a number or (n,)
            (default: the paper's, 2 and 2). Angle limits are the model's joint ranges (infinite where a joint has
            none).
        geoms: names of the arm's collision geoms (default: every geom of every body the arm's joints move).

    Raises:
        InvalidParameterError: no site or body of that name, no arm joint on its chain, a joint on the chain
            that is neither a hinge nor a slide, or a named geom that does not exist.
    """

    def __init__(self, model: mujoco.MjModel, ee: str, tip_axes: tuple[int, ...] = (0, 1, 2),
                 velocity=None, acceleration=None, geoms=None):
        self.model = model
        self.data = mujoco.MjData(model)
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, ee)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ee)
        if site < 0 and body < 0:
            raise InvalidParameterError(f"--ee {ee!r}: the model has no site or body of that name")
        self.ee_site = site
        self.ee_body = int(model.site_bodyid[site]) if site >= 0 else body
        chain_bodies, joints = [], []
        b = self.ee_body
        while b > 0:
            chain_bodies.append(b)
            for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
                if model.jnt_type[j] not in _ARM_JOINTS:
                    raise InvalidParameterError(f"--ee {ee!r}: joint {_name(model, mujoco.mjtObj.mjOBJ_JOINT, j)!r} "
                                                "on the chain is neither a hinge nor a slide")
                joints.append(j)
            b = int(model.body_parentid[b])
        if not joints:
            raise InvalidParameterError(f"--ee {ee!r}: no hinge or slide joint between it and the world")
        joints.reverse()
        self.joints = np.array(joints, dtype=int)
        self.qpos = model.jnt_qposadr[self.joints]
        self.dofs = model.jnt_dofadr[self.joints]
        self.n = self.joints.size
        first = int(model.jnt_bodyid[self.joints[0]])
        if geoms is None:  # every geom of every body the arm's joints move
            link_geoms = [g for g in range(model.ngeom) if self._below(int(model.geom_bodyid[g]), first)]
        else:
            link_geoms = []
            for name in geoms:
                g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
                if g < 0:
                    raise InvalidParameterError(f"no geom named {name!r}")
                link_geoms.append(g)
        if not link_geoms:
            raise InvalidParameterError(f"--ee {ee!r}: the arm has no geom to keep away from obstacles")
        geoms = link_geoms
        self.link_geoms = np.array(geoms, dtype=int)
        self.link_bodies = model.geom_bodyid[self.link_geoms]
        self.n_links = self.link_geoms.size
        self.tip_axes = tuple(tip_axes)
        limited = model.jnt_limited[self.joints].astype(bool)
        ranges = model.jnt_range[self.joints]
        paper = Params()
        self.limits = JointLimits(
            lower=np.where(limited, ranges[:, 0], -np.inf), upper=np.where(limited, ranges[:, 1], np.inf),
            velocity=np.broadcast_to(paper.dq_limit if velocity is None else velocity, (self.n,)),
            acceleration=np.broadcast_to(paper.ddq_limit if acceleration is None else acceleration, (self.n,)))

    def _below(self, body: int, first: int) -> bool:
        return hangs_from(self.model, body, first)

    def state(self, q, dq) -> MujocoRobotState:
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (self.n,) or dq.shape != (self.n,):
            raise InvalidParameterError(f"q and dq must have shape ({self.n},); got {q.shape} and {dq.shape}")
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qpos[self.qpos] = q
        d.qvel[self.dofs] = dq
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        return MujocoRobotState(self, q, dq)


class MujocoRobotState(RobotState):
    """A :class:`MujocoRobot` at one ``(q, dq)``; valid until the robot's next :meth:`~MujocoRobot.state`.

    Each body's motion is read from MuJoCo once (``mj_jac`` and ``mj_jacDot`` at its frame's origin) and every
    material point's follows from the rigid-body formulas, ``J_p = J_o - [p - o]x J_w`` and
    ``Jdot_p dq = Jdot_o dq + alpha x r + w x (w x r)`` with ``r = p - o``, ``alpha = Jdot_w dq``.
    """

    def __init__(self, robot: MujocoRobot, q: np.ndarray, dq: np.ndarray):
        self.robot, self.q, self.dq = robot, q, dq
        self.tip_link = -1  # the tip is on the end effector's body, not necessarily a link's
        self._frames = {}

    def _body(self, link: int) -> int:
        r = self.robot
        return r.ee_body if link == -1 else int(r.link_bodies[link])

    def link_frame(self, link: int):
        """The motion of ``link``'s body (``-1``: the end effector's) now: ``(origin, J_o, J_w, Jdot_o dq, alpha,
        w)``, its frame's origin (3,) [m], the origin's linear and the body's angular Jacobian (3, n), the origin's
        acceleration and the body's angular acceleration at ``ddq = 0`` (3,), and its angular velocity (3,). Read
        from MuJoCo once per body and state (the arrays are shared: do not write to them)."""
        body = self._body(link)
        frame = self._frames.get(body)
        if frame is None:
            r = self.robot
            origin = r.data.xpos[body].copy()
            jacp, jacr = np.zeros((3, r.model.nv)), np.zeros((3, r.model.nv))
            mujoco.mj_jac(r.model, r.data, jacp, jacr, origin, body)
            jo, jw = jacp[:, r.dofs], jacr[:, r.dofs]
            mujoco.mj_jacDot(r.model, r.data, jacp, jacr, origin, body)
            frame = self._frames[body] = (origin, jo, jw, jacp[:, r.dofs] @ self.dq, jacr[:, r.dofs] @ self.dq,
                                          jw @ self.dq)
        return frame

    def tip(self) -> np.ndarray:
        r = self.robot
        return (r.data.site_xpos[r.ee_site] if r.ee_site >= 0 else r.data.xpos[r.ee_body]).copy()

    def point_jacobian(self, link, point) -> np.ndarray:
        origin, jo, jw, _, _, _ = self.link_frame(link)
        return jo - skew(np.asarray(point, dtype=float) - origin) @ jw

    def point_jdot_dq(self, link, point) -> np.ndarray:
        origin, _, _, acc, alpha, w = self.link_frame(link)
        arm = np.asarray(point, dtype=float) - origin
        return acc + cross(alpha, arm) + cross(w, cross(w, arm))

    def angular_velocity(self, link) -> np.ndarray:
        return self.link_frame(link)[5].copy()

    def segments(self) -> np.ndarray:
        r = self.robot
        d, g = r.data, r.link_geoms
        capsule = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
        if np.any(r.model.geom_type[g] != capsule):
            raise InvalidParameterError("centre-line segments need capsule links; use the geom-pair distance "
                                        "(armsim.sim.mujoco_distance) for other shapes")
        centre = d.geom_xpos[g]  # (L, 3)
        axis = d.geom_xmat[g].reshape(-1, 3, 3)[:, :, 2]  # the capsule's z axis
        half = r.model.geom_size[g, 1][:, None]
        ends = np.stack([centre - half * axis, centre + half * axis], axis=1)  # (L, 2, 3)
        # Each segment starts at the end nearer its body's frame (the joint, for a link drawn from it).
        origin = d.xpos[r.link_bodies][:, None]
        flip = np.linalg.norm(ends[:, 0] - origin[:, 0], axis=1) > np.linalg.norm(ends[:, 1] - origin[:, 0], axis=1)
        ends[flip] = ends[flip, ::-1]
        return ends
