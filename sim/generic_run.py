"""A kinematic run of any :class:`~controller.robot.Robot` under the :class:`~controller.generic.GenericController`:
the joints integrate the commanded acceleration exactly (a double integrator), the tip follows a path given as a
function of time, the obstacles move by theirs. The planar arm's full loop (MuJoCo physics, logs, video) is
``armsim.sim.run``; this is the generic path's first loop, kept small until it joins that one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armsim.controller.generic import GenericController


@dataclass
class GenericLog:
    """Per step (N,): t [s]; q, dq (N, n); tip, tip_des (N, m) along the tip axes [m]; min_distance (N,) [m] over
    every pair (inf without obstacles); status (N,) the solver's status."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tip: np.ndarray
    tip_des: np.ndarray
    min_distance: np.ndarray
    status: list


def run_kinematic(controller: GenericController, path, obstacles, duration: float, q0=None) -> GenericLog:
    """Run ``duration`` [s] in steps of ``controller.params.dt``.

    Args:
        path: ``path(t) -> (r, dr, ddr)`` along the robot's tip axes.
        obstacles: ``obstacles(t) -> (centres, vel, acc)``, each (K, 3), or for spinning obstacles also their
            orientations (K, 4) and angular velocities (K, 3).
        q0: start pose (default the controller's ``q_home``), at rest.
    """
    robot, dt = controller.robot, controller.params.dt
    steps = int(round(duration / dt)) + 1
    q = np.array(controller.q_home if q0 is None else q0, dtype=float)
    dq = np.zeros(robot.n)
    m = len(robot.tip_axes)
    log = GenericLog(t=np.arange(steps) * dt, q=np.zeros((steps, robot.n)), dq=np.zeros((steps, robot.n)),
                     tip=np.zeros((steps, m)), tip_des=np.zeros((steps, m)), min_distance=np.full(steps, np.inf),
                     status=[])
    controller.reset()
    axes = list(robot.tip_axes)
    for k in range(steps):
        t = k * dt
        r, dr, ddr = path(t)
        centres, vel, acc = _obstacles_now(controller, obstacles, t)
        ddq, result, _, pairs = controller.step(q, dq, r, dr, ddr, centres, vel, acc)
        log.q[k], log.dq[k] = q, dq
        log.tip[k] = controller.state.tip()[axes]
        log.tip_des[k] = r
        if pairs is not None:
            log.min_distance[k] = float(pairs.distance.min())
        log.status.append(result.status)
        q = q + dq * dt + 0.5 * ddq * dt * dt
        dq = dq + ddq * dt
    return log


def _obstacles_now(controller: GenericController, obstacles, t: float):
    """``(centres, vel, acc)`` of ``obstacles(t)``; where it also gives orientations (K, 4) and angular velocities
    (K, 3), they are handed to the controller's distance query (one that knows the obstacles' shapes)."""
    centres, vel, acc, *turning = obstacles(t)
    query = controller.query
    if turning and hasattr(query, "orientation"):
        query.orientation, query.spin = (np.asarray(x, dtype=float) for x in turning)
    return centres, vel, acc


@dataclass
class PhysicsLog(GenericLog):
    """A :class:`GenericLog` of a physics run, plus per step: contacts (N,) between the arm's links and the
    obstacles; nearest_link (N,) the link of the controller's nearest pair, and mj_distance (N,) MuJoCo's distance
    of that pair (``mj_geomDistance``, surface to surface) [m]; servo_error (N,) the largest ``|q - q_ref|``
    [rad]."""

    contacts: np.ndarray = None
    nearest_link: np.ndarray = None
    mj_distance: np.ndarray = None
    servo_error: np.ndarray = None


def quaternion(axis_angle) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation by ``|axis_angle|`` [rad] about its direction."""
    import mujoco

    q = np.zeros(4)
    angle = float(np.linalg.norm(axis_angle))
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis_angle) / angle if angle > 0 else np.array([1.0, 0.0, 0.0]), angle)
    return q


def _servos(model, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The position and the velocity servo of each joint (:func:`~sim.arm_model.joint_servos`), one of each."""
    import mujoco

    from armsim.controller.errors import InvalidParameterError
    from armsim.sim.arm_model import joint_servos

    position, velocity = [], []
    for j in joints:
        pos, vel = joint_servos(model, int(j))
        if len(pos) != 1 or len(vel) != 1:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j))
            raise InvalidParameterError(f"joint {name!r} needs one position and one velocity servo; has "
                                        f"{len(pos)} and {len(vel)}")
        position.append(pos[0])
        velocity.append(vel[0])
    return np.array(position), np.array(velocity)


def spheres_scene(path, centres, radius: float):
    """The MJCF scene at ``path`` with one mocap sphere of ``radius`` [m] at each of ``centres`` (K, 3),
    colliding with the arm's links (contype 2 / conaffinity 1)."""
    return obstacles_scene(path, [("sphere", (radius, 0.0, 0.0), centre, (1.0, 0.0, 0.0, 0.0))
                                  for centre in np.asarray(centres, dtype=float).reshape(-1, 3)])


def obstacles_scene(path, obstacles):
    """The MJCF scene at ``path`` with one mocap body and geom ``obstacle<k>`` per ``(kind, size, position,
    quaternion)`` of ``obstacles`` (kind: sphere, capsule, cylinder, box, ellipsoid; MuJoCo's sizes), colliding
    with the arm's links (contype 2 / conaffinity 1)."""
    import mujoco

    types = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
             "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX,
             "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID}
    spec = mujoco.MjSpec.from_file(str(path))
    for k, (kind, size, position, quaternion) in enumerate(obstacles):
        body = spec.worldbody.add_body(name=f"obstacle{k}", mocap=True, pos=list(position), quat=list(quaternion))
        body.add_geom(name=f"obstacle{k}", type=types[kind], size=list(size), contype=2, conaffinity=1,
                      rgba=[0.85, 0.25, 0.2, 1.0])
    return spec.compile()


def run_physics(controller: GenericController, model, path, obstacles, duration: float) -> PhysicsLog:
    """Run ``duration`` [s] with MuJoCo in the loop: every 1 ms control step reads the arm's measured ``q, dq``,
    integrates the command into the servo references ``(q_ref, dq_ref)``, moves the mocap obstacles and steps
    physics. ``obstacles(t)`` gives ``(centres, vel, acc)`` (K, 3), or for spinning obstacles also their
    orientations (K, 4) and angular velocities (K, 3). ``model`` is the compiled scene with obstacle geoms named
    ``obstacle<k>`` on mocap bodies
    (:func:`spheres_scene`); ``controller.robot`` is a :class:`~sim.mujoco_robot.MujocoRobot` of it.
    """
    import mujoco

    from armsim.controller.errors import InvalidParameterError

    robot, dt = controller.robot, controller.params.dt
    substeps = int(round(dt / model.opt.timestep))
    if substeps < 1 or abs(substeps * model.opt.timestep - dt) > 1e-12:
        raise InvalidParameterError(f"the model's timestep {model.opt.timestep:g} s does not divide the control "
                                    f"step {dt:g} s")
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[robot.qpos] = controller.q_home
    position, velocity = _servos(model, robot.joints)
    obstacle_geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle{k}")
                      for k in range(model.nmocap)]
    mocap = [model.body_mocapid[model.geom_bodyid[g]] for g in obstacle_geoms]
    link_geoms = np.asarray(robot.link_geoms)
    q_ref, dq_ref = controller.q_home.copy(), np.zeros(robot.n)
    steps = int(round(duration / dt)) + 1
    m = len(robot.tip_axes)
    log = PhysicsLog(t=np.arange(steps) * dt, q=np.zeros((steps, robot.n)), dq=np.zeros((steps, robot.n)),
                     tip=np.zeros((steps, m)), tip_des=np.zeros((steps, m)), min_distance=np.full(steps, np.inf),
                     status=[], contacts=np.zeros(steps, dtype=int), nearest_link=np.full(steps, -1),
                     mj_distance=np.full(steps, np.inf), servo_error=np.zeros(steps))
    controller.reset()
    axes = list(robot.tip_axes)
    fromto = np.zeros(6)
    query = controller.query
    for k in range(steps):
        t = k * dt
        centres, vel, acc = _obstacles_now(controller, obstacles, t)
        for i, body in enumerate(mocap):
            data.mocap_pos[body] = centres[i]
            if hasattr(query, "orientation"):
                data.mocap_quat[body] = query.orientation[i]
        mujoco.mj_forward(model, data)
        q, dq = data.qpos[robot.qpos].copy(), data.qvel[robot.dofs].copy()
        r, dr, ddr = path(t)
        ddq, result, _, pairs = controller.step(q, dq, r, dr, ddr, centres, vel, acc)
        log.q[k], log.dq[k] = q, dq
        log.tip[k] = controller.state.tip()[axes]
        log.tip_des[k] = r
        log.servo_error[k] = float(np.abs(q - q_ref).max())
        if pairs is not None:
            i = int(np.argmin(pairs.distance))
            log.min_distance[k] = float(pairs.distance[i])
            link, obstacle = int(pairs.link[i]), int(pairs.obstacle[i])
            log.nearest_link[k] = link
            log.mj_distance[k] = mujoco.mj_geomDistance(model, data, int(robot.link_geoms[link]),
                                                        int(obstacle_geoms[obstacle]), 10.0, fromto)
        if data.ncon:
            pair = data.contact.geom[:data.ncon]  # (ncon, 2)
            on_link, on_obstacle = np.isin(pair, link_geoms), np.isin(pair, obstacle_geoms)
            log.contacts[k] = int(np.count_nonzero((on_link[:, 0] & on_obstacle[:, 1])
                                                   | (on_obstacle[:, 0] & on_link[:, 1])))
        log.status.append(result.status)
        q_ref = q_ref + dq_ref * dt + 0.5 * ddq * dt * dt
        dq_ref = dq_ref + ddq * dt
        data.ctrl[position] = q_ref
        data.ctrl[velocity] = dq_ref
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return log
