"""A run of any MJCF arm (:class:`~sim.mujoco_robot.MujocoRobot`) under its controller, on the one plant
(:class:`~sim.physics.ServoPlant`) and the one loop (:func:`~sim.physics.plant_loop`) the paper arm's runs take too:
the tip follows a path given as a function of time, the obstacles move by theirs (:func:`timeline` computes both
for the whole run before it). :func:`run_physics` runs MuJoCo in the loop (physics or kinematic mode) and logs the
arm's own columns (:class:`PhysicsLog`); :func:`run_kinematic` is its plant-free reference (a double integrator).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from armsim.controller.flags import STATUS, STATUS_CODES
from armsim.controller.generic import GenericController
from armsim.controller.surface_kernel import PAIR_DISTANCE
from armsim.sim.loop import closed_loop
from armsim.sim.model import add_joint_sensors, add_obstacles
from armsim.sim.physics import ServoPlant, plant_fields, plant_loop
from armsim.sim.servo import integrate_reference


@dataclass
class GenericLog:
    """Per step (N,): t [s]; q, dq (N, n); tip, tip_des (N, m) along the tip axes [m]; min_distance (N,) [m] over
    every pair (inf without obstacles; at a step where every pair is beyond the query's ``detection``, a pair the
    broadphase left out counts its bounding spheres' lower bound); status (N,) the solver's status."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tip: np.ndarray
    tip_des: np.ndarray
    min_distance: np.ndarray
    status: list


def run_kinematic(controller: GenericController, path, obstacles, duration: float, q0=None,
                  table=None) -> GenericLog:
    """Run ``duration`` [s] in steps of ``controller.params.dt``.

    Args:
        path: ``path(t) -> (r, dr, ddr)`` along the robot's tip axes.
        obstacles: ``obstacles(t) -> (centres, vel, acc)``, each (K, 3), or for spinning obstacles also their
            orientations (K, 4) and angular velocities (K, 3).
        q0: start pose (default the controller's ``q_home``), at rest.
        table: ``table(times)``, the same for all the run's times at once (see :func:`timeline`).

    Every controller takes the same loop (:func:`~sim.loop.closed_loop`, with its ``step_into``): a compiled
    one's step is compiled calls around the solve, a numpy one's
    (:meth:`~controller.generic.GenericController.step_into`) its ``step``. The plant-free reference of
    :func:`run_physics` in kinematic mode (a test holds the two to the bit).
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

    path_rows, obstacle_rows = timeline(path, obstacles, log.t, table)
    log.tip_des[:] = path_rows[0]
    target, motion, quats = _step_inputs(controller, path_rows, obstacle_rows, steps)
    ws, out = controller.loop_buffers(motion.shape[2])
    obstacle_pairs = robot.n_links * motion.shape[2]  # the moving obstacles' pairs, before the scene's
    out, avoid = out[:obstacle_pairs], bool(ws.avoid) and obstacle_pairs > 0
    codes = np.zeros(steps, dtype=np.int64)

    def step(k: int) -> None:
        controller.step_into(q, dq, target[k], motion[k], quats[k])

    def advance(k: int) -> None:
        _record_and_integrate(k, q, dq, ws.x, dt, ws.ee, ws.result[STATUS], avoid, out, log.q, log.dq, log.tip,
                              codes, log.min_distance)

    closed_loop(steps, lambda: None, step, advance)
    log.status = [STATUS_CODES[int(c)] for c in codes]
    return log


@dataclass
class PhysicsLog(GenericLog):
    """A :class:`GenericLog` of a physics run, plus per step: contacts (N,) between the arm's links and the
    obstacles; nearest_link (N,) the link of the controller's nearest pair, and mj_distance (N,) MuJoCo's distance
    of that pair (``mj_geomDistance``, surface to surface) [m] (without obstacle rows, MuJoCo's least distance and
    its link over every pair); servo_error (N,) the largest ``|q - q_ref|``
    [rad]; reference_clamped (N,) whether the reference window acted (:mod:`sim.servo`, anti-windup); q_ref (N,
    n) the servo reference at the step's start [rad]."""

    contacts: np.ndarray = None
    nearest_link: np.ndarray = None
    mj_distance: np.ndarray = None
    servo_error: np.ndarray = None
    reference_clamped: np.ndarray = None
    q_ref: np.ndarray = None
    #: where the scene's static geoms are barriers too: per step the link-scene contacts, and the least link-scene
    #: distance the controller measured [m] (inf without obstacle rows); likewise between the arm's own geoms
    scene_contacts: np.ndarray = None
    scene_distance: np.ndarray = None
    self_contacts: np.ndarray = None
    self_distance: np.ndarray = None
    #: the first step's time [s] (it compiles or loads the kernels: a run's summary reports it apart)
    first_step_seconds: float = 0.0
    #: the loop's time from the second step on [s] (:func:`~sim.loop.closed_loop`'s wall time)
    wall_seconds: float = 0.0

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-step columns, as a run folder's ``log.npz`` holds them."""
        return {k: np.asarray(v) for k, v in vars(self).items()
                if v is not None and k not in ("status", "first_step_seconds", "wall_seconds")}


def quaternion(axis_angle) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation by ``|axis_angle|`` [rad] about its direction."""
    q = np.zeros(4)
    angle = float(np.linalg.norm(axis_angle))
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis_angle) / angle if angle > 0 else np.array([1.0, 0.0, 0.0]), angle)
    return q


def spheres_scene(path, centres, radius: float):
    """The MJCF scene at ``path`` with one solid mocap sphere of ``radius`` [m] at each of ``centres`` (K, 3)."""
    return obstacles_scene(path, [("sphere", (radius, 0.0, 0.0), centre, (1.0, 0.0, 0.0, 0.0))
                                  for centre in np.asarray(centres, dtype=float).reshape(-1, 3)])


def obstacles_scene(path, obstacles):
    """The MJCF scene at ``path`` as it is, with one solid mocap body and geom ``obstacle<k>`` per ``(kind, size,
    position, quaternion)`` of ``obstacles`` (:func:`~sim.model.add_obstacles`), and a position and velocity
    sensor on every named joint that has none."""

    spec = mujoco.MjSpec.from_file(str(path))
    add_joint_sensors(spec, spec.compile(), [j.name for j in spec.joints if j.name])
    add_obstacles(spec, [(f"obstacle{k}", *obstacle, True) for k, obstacle in enumerate(obstacles)])
    return spec.compile()


def timeline(path, obstacles, times, table=None):
    """The run's inputs at every control step, computed before the loop: ``(r, dr, ddr)`` (N, m) of ``path``
    (its ``trajectory(times)`` where it has one) and the obstacles' ``(centres, vel, acc, quats, spins)``, (N, K,
    3) and (N, K, 4), (N, K, 3) (quats and spins None where ``obstacles`` gives neither), from ``table(times)``
    where given, else from ``obstacles(t)`` at each time. The controller still sees only each step's row."""
    trajectory = getattr(path, "trajectory", None)
    if trajectory is not None:
        r, dr, ddr = (np.asarray(x, dtype=float) for x in trajectory(times))
    else:
        rows = [path(float(t)) for t in times]
        r, dr, ddr = (np.array([row[i] for row in rows], dtype=float) for i in range(3))
    if table is not None:
        moving = tuple(None if x is None else np.asarray(x, dtype=float) for x in table(times))
    else:
        rows = [obstacles(float(t)) for t in times]
        moving = tuple(np.array([np.asarray(row[i], dtype=float) for row in rows]) if len(rows[0]) > i else None
                       for i in range(5))
    return (r, dr, ddr), moving


def run_physics(controller: GenericController, model, path, obstacles, duration: float, table=None,
                mode: str = "physics", progress: str | None = None) -> PhysicsLog:
    """Run ``duration`` [s] with MuJoCo in the loop: every 1 ms control step moves the mocap obstacles, reads the
    arm's measured ``q, dq`` from its joint sensors, asks the controller for ``ddq``, advances the servo references
    ``(q_ref, dq_ref)`` (:func:`~sim.servo.advance_reference`: anti-windup, clipped to the joint limits, one
    command per physics sub-step) and steps physics. ``obstacles(t)`` gives ``(centres, vel, acc)`` (K, 3), or for
    spinning obstacles also their orientations (K, 4) and angular velocities (K, 3); ``table(times)``, where given,
    gives the same for all the run's times at once (see :func:`timeline`). ``model`` is the compiled scene with
    obstacle geoms named ``obstacle<k>`` on mocap bodies (:func:`obstacles_scene` or
    :func:`~sim.model.prepare_arm`); ``controller.robot`` is a :class:`~sim.mujoco_robot.MujocoRobot` of it.

    Each step is MuJoCo's first half-step (positions, velocities, sensors, collisions: the contacts counted), the
    controller, then the second half-step with the new servo references (``mj_step1``, ``mj_step2``), and
    ``mj_step`` for any further physics sub-steps; with the RK4 integrator, which cannot be split, ``mj_forward``
    then ``mj_step``.

    ``mode="kinematic"``: the paper's ideal double integrator on the same scene, as the paper arm's plant has it:
    MuJoCo holds the state (the joints integrate ``ddq`` exactly) and measures the geometry each step (kinematics
    and collision detection: the contacts counted, MuJoCo's distance logged); no servo, no physics. It takes the
    controller's ``step_into`` (every controller has one: a numpy one's runs its ``step``).
    ``progress``: a progress bar on stderr with this label (none by default).
    """
    robot, dt = controller.robot, controller.params.dt
    obstacle_geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle{k}") for k in range(model.nmocap)]
    limits = robot.limits
    scene = list(getattr(controller.query, "scene_geoms", ()))
    plant = ServoPlant(model, robot.joints, robot.link_geoms, obstacle_geoms,
                       (limits.lower, limits.upper, limits.velocity), mode, dt, scene_geoms=scene)
    steps = int(round(duration / dt)) + 1
    m = len(robot.tip_axes)
    log = PhysicsLog(t=np.arange(steps) * dt, q=np.zeros((steps, robot.n)), dq=np.zeros((steps, robot.n)),
                     tip=np.zeros((steps, m)), tip_des=np.zeros((steps, m)), min_distance=np.full(steps, np.inf),
                     status=[], contacts=np.zeros(steps, dtype=int), nearest_link=np.full(steps, -1),
                     mj_distance=np.full(steps, np.inf), servo_error=np.zeros(steps),
                     reference_clamped=np.zeros(steps, dtype=bool), q_ref=np.zeros((steps, robot.n)))
    if scene:
        log.scene_contacts, log.scene_distance = np.zeros(steps, dtype=int), np.full(steps, np.inf)
    if getattr(controller.query, "self_collision", ()):
        log.self_contacts, log.self_distance = np.zeros(steps, dtype=int), np.full(steps, np.inf)
    controller.reset()
    plant.reset(controller.q_home, np.zeros(robot.n))
    (r_all, dr_all, ddr_all), (pos_all, vel_all, acc_all, quat_all, spin_all) = timeline(path, obstacles, log.t,
                                                                                          table)
    pos_all, vel_all, acc_all = (x.reshape(steps, len(plant.mocap), 3) for x in (pos_all, vel_all, acc_all))
    log.tip_des[:] = r_all
    _plant_loop(controller, plant, log, (r_all, dr_all, ddr_all), (pos_all, vel_all, acc_all, quat_all, spin_all),
                progress)
    return log


def _plant_loop(controller, plant: ServoPlant, log: PhysicsLog, path_rows, obstacle_rows,
                progress: str | None = None) -> None:
    """:func:`run_physics`'s loop: :func:`~sim.physics.plant_loop` with the controller's ``step_into`` (compiled
    but for its solve where it is :class:`~sim.mujoco_step.CompiledArmController`) and the arm's log columns."""

    steps = log.t.size
    target, motion, quats = _step_inputs(controller, path_rows, obstacle_rows, steps)
    codes = np.zeros(steps, dtype=np.int64)
    ws, out = controller.loop_buffers(len(plant.mocap))
    # The moving obstacles' pairs come first in the controller's (link-major, as the plant's), then the scene's.
    n_obstacle_pairs = plant.pairs.shape[0]
    n_scene = getattr(controller.query, "scene_pairs", 0)
    obstacle_out = out[:n_obstacle_pairs]
    scene, own = out[n_obstacle_pairs:n_obstacle_pairs + n_scene], out[n_obstacle_pairs + n_scene:]
    scene_rows, own_rows = bool(ws.avoid) and scene.shape[0] > 0, bool(ws.avoid) and own.shape[0] > 0
    columns = dict(log_q=log.q, log_dq=log.dq, log_tip=log.tip, servo_error=log.servo_error, log_q_ref=log.q_ref,
                   codes=codes, min_distance=log.min_distance, nearest_link=log.nearest_link,
                   mj_distance=log.mj_distance, clamped=log.reference_clamped)
    if scene_rows:
        columns["scene_distance"] = log.scene_distance
    if own_rows:
        columns["self_distance"] = log.self_distance
    fields, q, dq = plant_fields(plant, ws, motion, quats, columns, avoid=bool(ws.avoid) and n_obstacle_pairs > 0,
                                 out=obstacle_out, scene=scene if scene_rows else None,
                                 own=own if own_rows else None)
    counts = [(log.contacts, plant.contacts)]
    if log.scene_contacts is not None:
        counts.append((log.scene_contacts, plant.scene_contacts))
    if log.self_contacts is not None:
        counts.append((log.self_contacts, plant.self_contacts))

    def step(k: int) -> None:
        controller.step_into(q, dq, target[k], motion[k], quats[k])

    log.wall_seconds, log.first_step_seconds = plant_loop(plant, fields, steps, step, counts, progress)
    log.status = [STATUS_CODES[int(c)] for c in codes]


def _step_inputs(controller, path_rows, obstacle_rows, steps: int):
    """The compiled step's inputs for every step: ``target`` (N, 3, m), ``motion`` (N, 4, K, 3) and ``quats`` (N,
    K, 4) (see :meth:`~sim.mujoco_step.CompiledArmController.step_into`); obstacles that do not turn keep the
    query's orientations."""
    query = controller.query
    pos, vel, acc, quats, spins = obstacle_rows
    K = np.reshape(pos, (steps, -1, 3)).shape[1]
    if quats is None:  # the query's orientations (unturned where it has none)
        quats = np.broadcast_to(getattr(query, "orientation", np.array([1.0, 0.0, 0.0, 0.0])), (steps, K, 4))
        spins = np.broadcast_to(getattr(query, "spin", np.zeros(3)), (steps, K, 3))
    pos, vel, acc = (np.reshape(x, (steps, K, 3)) for x in (pos, vel, acc))
    target = np.ascontiguousarray(np.stack(path_rows, axis=1), dtype=float)
    motion = np.ascontiguousarray(np.stack([pos, vel, acc, np.reshape(spins, (steps, K, 3))], axis=1), dtype=float)
    return target, motion, np.ascontiguousarray(np.reshape(quats, (steps, K, 4)), dtype=float)


@njit(cache=True)
def _record_and_integrate(k, q, dq, ddq, dt, ee, status, avoid, out, log_q, log_dq, log_tip, codes,
                          min_distance):  # pragma: no cover - compiled
    """Kinematic mode: step ``k``'s log row, then the joints integrate ``ddq`` exactly over ``dt``, in place."""
    for i in range(q.size):
        log_q[k, i], log_dq[k, i] = q[i], dq[i]
    for a in range(ee.size):
        log_tip[k, a] = ee[a]
    codes[k] = int(status)
    if avoid:
        best = out[0, PAIR_DISTANCE]
        for p in range(1, out.shape[0]):
            best = min(best, out[p, PAIR_DISTANCE])
        min_distance[k] = best
    q_next, dq_next = integrate_reference(q, dq, ddq, dt)
    q[:] = q_next
    dq[:] = dq_next
