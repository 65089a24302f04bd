"""MuJoCo in the loop: one plant for every arm (:class:`ServoPlant`: the arm driven through joint position/velocity
servos, obstacles on mocap bodies, measured through its joint sensors), the one loop every run takes on it
(:func:`plant_loop`: each step the controller, then one compiled call for the log row, the servos and the next
measurement), and the paper arm's plant (:class:`MujocoPlant`: its scene, and MuJoCo's distance queries
cross-checking the controller's nearest-point geometry every step)."""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from armsim.controller.errors import ArmSimError, InvalidParameterError
from armsim.controller.flags import STATUS
from armsim.controller.params import Params
from armsim.controller.records import build, record_class, record_type
from armsim.controller.surface_kernel import (
    PAIR_COLUMNS,
    PAIR_DISTANCE,
    PAIR_LINK,
    PAIR_LINK_GEOM,
    PAIR_OBSTACLE_GEOM,
)
from armsim.sim import mjc
from armsim.sim.loop import closed_loop
from armsim.sim.model import DEFAULT_SCENE, Scene, joint_sensors, joint_servos, load_scene
from armsim.sim.servo import REFERENCE_WINDOW, advance_reference, command_servos, integrate_reference

#: What :func:`sense` has MuJoCo compute: the first half-step, the whole forward pass (RK4 cannot be split), or
#: the kinematics and collision detection alone (kinematic mode).
STEP_SPLIT, STEP_WHOLE, KINEMATIC = 0, 1, 2


def _one_each(model, joints, find, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``find(model, joint) -> (positions, velocities)`` for each joint, exactly one of each, as two index arrays."""
    position, velocity = [], []
    for j in joints:
        pos, vel = find(model, int(j))
        if len(pos) != 1 or len(vel) != 1:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j))
            raise InvalidParameterError(f"joint {name!r} needs one position and one velocity {what}; has {len(pos)} "
                                        f"and {len(vel)}")
        position.append(pos[0])
        velocity.append(vel[0])
    return np.array(position, dtype=np.int64), np.array(velocity, dtype=np.int64)


class ServoPlant:
    """The simulated arm, for every arm: its joints ``joints`` (ids, base first) driven by one position and one
    velocity servo each (:func:`~sim.model.joint_servos`), the obstacle geoms ``obstacle_geoms`` on mocap
    bodies, the link geoms ``link_geoms`` that meet them. Two modes on the same scene:

    - ``"physics"``: each control step the commanded ``ddq`` advances a joint reference ``(q_ref, dq_ref)``
      (:func:`~sim.servo.advance_reference`: its own integrator, never re-seeded from the measurement, kept within
      ``reference_window`` of the measurement (anti-windup), clipped to the joint limits ``lower, upper,
      velocity``, one command per physics sub-step); the measured ``q, dq`` come from the joint sensors
      (:func:`~sim.model.joint_sensors`). The step is MuJoCo's first half-step (:func:`sense`), the
      controller, then the second (``mj_step1``, ``mj_step2``), and ``mj_step`` for further sub-steps; with the
      RK4 integrator, which cannot be split, ``mj_forward`` then ``mj_step``.
    - ``"kinematic"``: the paper's ideal double integrator; MuJoCo only holds the state and measures geometry.

    Anti-windup: when something holds the arm back (a contact), the reference would run on without bound; in free
    motion the servo error is far smaller than the window (about 4e-4 rad) and the window never acts.
    """

    def __init__(self, model, joints, link_geoms, obstacle_geoms, limits, mode: str = "physics", dt: float = 1e-3,
                 reference_window=REFERENCE_WINDOW, scene_geoms=()):
        if mode not in ("physics", "kinematic"):
            raise InvalidParameterError(f"mode {mode!r}; allowed: 'physics', 'kinematic'")
        substeps = dt / model.opt.timestep
        if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
            raise InvalidParameterError(f"control step {dt:g} s is not a whole number of model timesteps "
                                        f"({model.opt.timestep:g} s)")
        joints = np.asarray(joints, dtype=np.int64)
        self.model, self.data, self.mode, self.dt = model, mujoco.MjData(model), mode, dt
        self.substeps, self.reference_window = int(round(substeps)), tuple(reference_window)
        self.split = model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
        data = self.data
        self.qpos, self.dofs = model.jnt_qposadr[joints].astype(np.int64), model.jnt_dofadr[joints].astype(np.int64)
        self.servos = _one_each(model, joints, joint_servos, "servo")
        if mode == "physics":
            self.measured = (data.sensordata, data.sensordata,
                             np.stack(_one_each(model, joints, joint_sensors, "sensor (jointpos, jointvel)")))
        else:  # the state itself, in MuJoCo's arrays
            self.measured = (data.qpos, data.qvel, np.stack([self.qpos, self.dofs]))
        self.link_geoms = np.asarray(link_geoms, dtype=np.int64)
        self.obstacle_geoms = np.asarray(obstacle_geoms, dtype=np.int64)
        self.mocap = model.body_mocapid[model.geom_bodyid[self.obstacle_geoms]].astype(np.int64)
        self._link_set, self._obstacle_set = set(self.link_geoms.tolist()), set(self.obstacle_geoms.tolist())
        self.scene_geoms = [int(g) for g in scene_geoms]
        self._scene_set = set(self.scene_geoms)
        # Every (link geom, obstacle geom, link, obstacle), link-major as the controllers' pairs and the log's
        # (L, K) columns.
        self.pairs = np.array([(int(g), int(o), link, k) for link, g in enumerate(self.link_geoms)
                               for k, o in enumerate(self.obstacle_geoms)], dtype=np.int64).reshape(-1, 4)
        n = joints.size
        self.q_ref, self.dq_ref = np.zeros(n), np.zeros(n)
        self.plan = np.zeros((self.substeps, 2, n))  # the servos' command in each physics sub-step
        self.limits = tuple(np.asarray(bound, dtype=float) for bound in limits)  # lower, upper [rad], velocity
        # The plant's buffers by name (they never move), as the loops' kernel records take them
        # (:mod:`controller.records`): the servo reference and what advances it, the mocap bodies, the measurement.
        window_q, window_dq = self.reference_window
        self.servo_fields = dict(
            q_ref=self.q_ref, dq_ref=self.dq_ref, window_q=window_q, window_dq=window_dq, h=model.opt.timestep, dt=dt,
            plan=self.plan, lower=self.limits[0], upper=self.limits[1], velocity=self.limits[2], ctrl=data.ctrl,
            pos_actuator=self.servos[0], vel_actuator=self.servos[1], mocap_pos=data.mocap_pos,
            mocap_quat=data.mocap_quat, mocap=self.mocap, angles=self.measured[0], rates=self.measured[1],
            index=self.measured[2])

    def reset(self, q0, dq0) -> None:
        """Start at ``q0`` [rad], ``dq0`` [rad/s], the rest of the model at its reference pose; the reference
        starts there too."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos] = q0
        self.data.qvel[self.dofs] = dq0
        self.q_ref[:], self.dq_ref[:] = q0, dq0
        self.plan[0] = self.q_ref, self.dq_ref
        command_servos(self.plan, 0, self.data.ctrl, *self.servos)

    def contacts(self) -> int:
        """How many of MuJoCo's contacts now are between a link geom and an obstacle geom (a ghost has none)."""
        return self._contacts_with(self._obstacle_set)

    def scene_contacts(self) -> int:
        """How many of MuJoCo's contacts now are between a link geom and one of :attr:`scene_geoms` (the scene's
        static geoms that are barriers too)."""
        return self._contacts_with(self._scene_set)

    def self_contacts(self) -> int:
        """How many of MuJoCo's contacts now are between two of the arm's link geoms."""
        return self._contacts_with(self._link_set)

    def _contacts_with(self, others: set) -> int:
        """MuJoCo's contacts now between a link geom and a geom of ``others``: a loop over the few contacts with
        two sets (``np.isin`` costs about ten times as much per step)."""
        links = self._link_set
        count = 0
        for g1, g2 in self.data.contact.geom[:self.data.ncon].tolist():
            if (g1 in links and g2 in others) or (g2 in links and g1 in others):
                count += 1
        return count

    def finish_step(self, first: int = 0) -> None:
        """The servos get each sub-step's reference from sub-step ``first`` on, and physics steps (``mj_step2``
        for the first sub-step of a split step, which :func:`actuate` has already taken: ``first = 1``)."""
        model, data, ctrl = self.model, self.data, self.data.ctrl
        for j in range(first, self.substeps):
            command_servos(self.plan, j, ctrl, *self.servos)
            if j == 0 and self.split:
                mujoco.mj_step2(model, data)
            else:
                mujoco.mj_step(model, data)

    def close_summary(self, clamped: np.ndarray) -> dict:
        """The run's plant figures; ``clamped`` (N,): the steps where the reference window acted."""
        return {"mujoco_warnings": int(sum(w.number for w in self.data.warning)),
                "reference_clamp_steps": int(np.count_nonzero(clamped)),
                "physics_timestep": self.model.opt.timestep, "physics_substeps": self.substeps}


@njit(cache=True)
def sense(functions, model, data, stage, mocap_pos, mocap_quat, mocap, centres, quats, angles, rates, index, q,
          dq):  # pragma: no cover - compiled
    """The obstacles' poses into their mocap bodies (``centres`` (K, 2) or (K, 3): a planar arm's keep their
    height; ``quats`` (K, 4), or none), MuJoCo's ``stage`` (:data:`STEP_SPLIT` ...), and the arm's measured ``q,
    dq`` into the outs: ``angles[index[0]]``, ``rates[index[1]]`` (the joint sensors in physics, the state in
    kinematic mode)."""
    for k in range(mocap.size):
        for a in range(centres.shape[1]):
            mocap_pos[mocap[k], a] = centres[k, a]
        for a in range(4 if quats.shape[0] else 0):
            mocap_quat[mocap[k], a] = quats[k, a]
    if stage == KINEMATIC:
        mjc.call(functions[mjc.KINEMATICS], model, data)
        mjc.call(functions[mjc.COLLISION], model, data)
    else:
        mjc.call(functions[mjc.STEP1 if stage == STEP_SPLIT else mjc.FORWARD], model, data)
    for i in range(q.size):
        q[i] = angles[index[0, i]]
        dq[i] = rates[index[1, i]]


@njit(cache=True)
def actuate(functions, model, data, split, q_ref, dq_ref, q, dq, ddq, window_q, window_dq, h, dt, plan, lower, upper,
            velocity, ctrl, pos_actuator, vel_actuator):  # pragma: no cover - compiled
    """Physics mode, after the controller: the servo references advance (:func:`~sim.servo.advance_reference`),
    the first sub-step's command goes into the servos, and MuJoCo takes its second half-step where split. Returns
    1 if the reference window acted."""
    clamped = advance_reference(q_ref, dq_ref, q, dq, ddq, window_q, window_dq, h, dt, plan, lower, upper, velocity)
    if split:
        command_servos(plan, 0, ctrl, pos_actuator, vel_actuator)
        mjc.call(functions[mjc.STEP2], model, data)
    return clamped


# ------------------------------------------------------------------------------------------------ the loop


@record_type
class PlantStepFieldsType(types.StructRef):
    """The numba type of :class:`PlantStepFields`."""


#: What :func:`_advance` and :func:`_sense` read and write: the plant's and the log's buffers, the run's inputs.
PLANT_STEP_FIELDS = (
    "functions", "model", "data", "stage", "split", "sense_next", "steps", "dt", "motion", "quats", "mocap_pos",
    "mocap_quat", "mocap", "angles", "rates", "index", "q", "dq", "ddq", "ee", "result", "avoid", "out", "pairs",
    "fromto", "scene", "scene_distance", "own", "self_distance", "log_q", "log_dq", "log_tip", "servo_error",
    "log_q_ref", "log_dq_ref", "codes", "min_distance", "nearest_link", "mj_distance", "all_surface", "all_fromto",
    "clamped", "q_ref", "dq_ref", "window_q", "window_dq", "h", "plan", "lower", "upper", "velocity", "ctrl",
    "pos_actuator", "vel_actuator",
)


@record_class(PlantStepFieldsType, PLANT_STEP_FIELDS)
class PlantStepFields(structref.StructRefProxy):
    """Everything :func:`plant_loop`'s compiled calls read or write but the step's index, by name
    (:mod:`controller.records`)."""


@njit(cache=True)
def _plant_step_fields(*fields):  # pragma: no cover - compiled
    return PlantStepFields(*fields)


def _none(*shape, dtype=float) -> np.ndarray:
    return np.zeros((0, *shape), dtype=dtype)


def _more_substeps(plant: ServoPlant) -> bool:
    """Whether a control step has physics sub-steps after the split one (or after none, unsplit)."""
    return plant.mode != "kinematic" and plant.substeps > (1 if plant.split else 0)


def plant_fields(plant: ServoPlant, ws, motion, quats, log: dict, avoid: bool = False, out=None, scene=None,
                 own=None) -> tuple[PlantStepFields, np.ndarray, np.ndarray]:
    """The record :func:`plant_loop` steps with: ``plant``'s buffers, the controller's workspace ``ws`` (its ``x``
    the command, ``ee`` the tip, ``result`` the verdict), the run's obstacle ``motion`` (N, 3 or 4, K, dim) and
    ``quats`` (N, K or 0, 4), and the log's columns ``log`` (N rows each), by the names of
    :data:`PLANT_STEP_FIELDS`: ``log_q``, ``log_dq`` (N, n) the measured state, ``log_tip`` (N, m), ``servo_error``
    (N,), ``log_q_ref`` (N, n), ``codes`` (N,) the solver's status, ``clamped`` (N,) whether the reference window
    acted; where given, ``log_dq_ref`` (N, n); ``min_distance``, ``nearest_link``, ``mj_distance`` (N,): the
    nearest of the controller's pairs ``out`` (P, PAIR_COLUMNS, ``avoid``: it measured them), with MuJoCo's
    distance of it; ``all_surface`` (N, P) and ``all_fromto`` (N, P, 6): MuJoCo's distance of every (link,
    obstacle) pair; ``scene_distance``, ``self_distance`` (N,): the least of the controller's ``scene`` and ``own``
    pairs. Returns ``(fields, q, dq)``: the record and the buffers of each step's measured state."""
    n, P = plant.q_ref.size, plant.pairs.shape[0]
    stage = KINEMATIC if plant.mode == "kinematic" else (STEP_SPLIT if plant.split else STEP_WHOLE)
    q, dq = np.zeros(n), np.zeros(n)
    columns = {"log_dq_ref": _none(n), "min_distance": _none(), "nearest_link": _none(dtype=np.int64),
               "mj_distance": _none(), "all_surface": _none(P), "all_fromto": _none(P, 6),
               "scene_distance": _none(), "self_distance": _none(), **log}
    functions, (model, data) = mjc.FUNCTIONS, mjc.addresses(plant.model, plant.data)
    fields = build(_plant_step_fields, PlantStepFields, functions=functions, model=model, data=data, stage=stage,
                   split=plant.split, sense_next=not _more_substeps(plant), steps=int(motion.shape[0]), motion=motion,
                   quats=quats, q=q, dq=dq, ddq=ws.x, ee=ws.ee, result=ws.result, avoid=avoid,
                   out=_none(PAIR_COLUMNS) if out is None else out, pairs=plant.pairs, fromto=np.zeros(6),
                   scene=_none(PAIR_COLUMNS) if scene is None else scene,
                   own=_none(PAIR_COLUMNS) if own is None else own, **columns, **plant.servo_fields)
    return fields, q, dq


def plant_loop(plant: ServoPlant, fields: PlantStepFields, steps: int, step, counts=(), progress: str | None = None):
    """The closed loop (:func:`~sim.loop.closed_loop`) of ``steps`` control steps on ``plant``, every arm's: each
    control step ``step(k)`` (the controller, which reads the measured ``q, dq`` that :func:`plant_fields` returned
    and leaves its command in the workspace's ``x``),
    then the contacts counted (``(column, count)`` of ``counts``: ``column[k] = count()`` where MuJoCo has any) and
    one compiled call, :func:`_advance`: the log row, the servo references and the second half-step, or the exact
    integration in kinematic mode; then MuJoCo's first half-step of the next step and its measurement
    (:func:`_sense`), after any further physics sub-steps. Returns ``(wall_time, compile_time)`` [s]."""
    data, first, more = plant.data, 1 if plant.split else 0, _more_substeps(plant)

    def advance(k: int) -> None:
        if data.ncon:
            for column, count in counts:
                column[k] = count()
        _advance(k, fields)
        if more:  # further physics sub-steps, then the next step's measurement
            plant.finish_step(first)
            if k + 1 < steps:
                _sense(k + 1, fields)

    return closed_loop(steps, lambda: _sense(0, fields), step, advance, progress)


@njit(cache=True)
def _sense(k, f):  # pragma: no cover - compiled
    """Step ``k``'s measurement (:func:`sense`): the obstacles where they are, MuJoCo's first half-step (or its
    kinematics), the arm's measured ``q, dq``."""
    sense(f.functions, f.model, f.data, f.stage, f.mocap_pos, f.mocap_quat, f.mocap, f.motion[k, 0], f.quats[k],
          f.angles, f.rates, f.index, f.q, f.dq)


@njit(cache=True)
def _advance(k, f):  # pragma: no cover - compiled
    """After the controller's step ``k``: its log row (:func:`_record`), then the servo references and MuJoCo's
    second half-step (physics) or the exact integration in MuJoCo's state (kinematic mode: ``qpos[index[0]]``,
    ``qvel[index[1]]``); then, unless further physics sub-steps come first (``sense_next`` false), the next step's
    measurement."""
    if f.scene.shape[0]:
        f.scene_distance[k] = f.scene[:, PAIR_DISTANCE].min()
    if f.own.shape[0]:
        f.self_distance[k] = f.own[:, PAIR_DISTANCE].min()
    if f.stage == KINEMATIC:  # the reference is the state
        _record(k, f, f.q, f.dq)
        q_next, dq_next = integrate_reference(f.q, f.dq, f.ddq, f.dt)
        for i in range(f.q.size):
            f.angles[f.index[0, i]] = q_next[i]
            f.rates[f.index[1, i]] = dq_next[i]
    else:
        _record(k, f, f.q_ref, f.dq_ref)
        f.clamped[k] = actuate(f.functions, f.model, f.data, f.split, f.q_ref, f.dq_ref, f.q, f.dq, f.ddq, f.window_q,
                               f.window_dq, f.h, f.dt, f.plan, f.lower, f.upper, f.velocity, f.ctrl, f.pos_actuator,
                               f.vel_actuator)
    if f.sense_next and k + 1 < f.steps:
        _sense(k + 1, f)


@njit(cache=True)
def _record(k, f, q_ref, dq_ref):  # pragma: no cover - compiled
    """Step ``k``'s log row: the measured state, the reference it tracks and the largest error, the tip, the
    solver's status; where the log has them, the nearest pair's distance with MuJoCo's ``mj_geomDistance`` of it,
    and MuJoCo's distance of every pair (see :func:`plant_fields`)."""
    error = 0.0
    for i in range(f.q.size):
        f.log_q[k, i], f.log_dq[k, i] = f.q[i], f.dq[i]
        f.log_q_ref[k, i] = q_ref[i]
        error = max(error, abs(f.q[i] - q_ref[i]))
    if f.log_dq_ref.shape[0]:
        for i in range(f.q.size):
            f.log_dq_ref[k, i] = dq_ref[i]
    f.servo_error[k] = error
    for a in range(f.ee.size):
        f.log_tip[k, a] = f.ee[a]
    f.codes[k] = int(f.result[STATUS])
    if f.nearest_link.shape[0]:
        _record_nearest(k, f)
    for p in range(f.all_surface.shape[1] if f.all_surface.shape[0] else 0):
        f.all_surface[k, p] = mjc.geom_distance(f.functions[mjc.GEOM_DISTANCE], f.model, f.data,
                                                np.int32(f.pairs[p, PAIR_LINK_GEOM]),
                                                np.int32(f.pairs[p, PAIR_OBSTACLE_GEOM]), 10.0,
                                                f.all_fromto[k, p].ctypes.data)


@njit(cache=True)
def _record_nearest(k, f):  # pragma: no cover - compiled
    """The nearest of the controller's pairs and MuJoCo's distance of it; where the controller measured none (no
    obstacle rows), MuJoCo's least distance over every pair, so that a run without avoidance has its clearance as
    one with it has."""
    out, pairs = f.out, f.pairs
    if f.avoid:
        best = 0
        for p in range(1, out.shape[0]):
            if out[p, PAIR_DISTANCE] < out[best, PAIR_DISTANCE]:
                best = p
        f.min_distance[k] = out[best, PAIR_DISTANCE]
        f.nearest_link[k] = pairs[best, PAIR_LINK]
        f.mj_distance[k] = mjc.geom_distance(f.functions[mjc.GEOM_DISTANCE], f.model, f.data,
                                             np.int32(pairs[best, PAIR_LINK_GEOM]),
                                             np.int32(pairs[best, PAIR_OBSTACLE_GEOM]), 10.0, f.fromto.ctypes.data)
    else:
        for p in range(pairs.shape[0]):
            distance = mjc.geom_distance(f.functions[mjc.GEOM_DISTANCE], f.model, f.data,
                                         np.int32(pairs[p, PAIR_LINK_GEOM]), np.int32(pairs[p, PAIR_OBSTACLE_GEOM]),
                                         10.0, f.fromto.ctypes.data)
            if distance < f.mj_distance[k]:
                f.mj_distance[k], f.nearest_link[k] = distance, pairs[p, PAIR_LINK]


# ---------------------------------------------------------------------------------------- the paper's arm


class MujocoPlant(ServoPlant):
    """The paper arm's plant: :class:`ServoPlant` on its scene (:func:`~sim.model.load_scene`, the scenario's
    obstacles on the arm's plane), MuJoCo's distance of every (link, obstacle) pair logged each step in the
    paper's centre-line convention.

    Args:
        scenario: supplies the obstacles and link lengths (checked against the model).
        mode: ``"physics"`` or ``"kinematic"``.
        dt: control step [s]; a whole number of the model's timesteps.
        safety_distance: ``d`` [m] (the obstacle radii are checked against it).
        obstacle_kind: ``None``, ``"solid"`` or ``"ghost"`` (see :func:`~sim.model.load_scene`).
        scene_path: MJCF scene.
        reference_window: (angle [rad], velocity [rad/s]) the reference may lead the measurement by.
        joint_limits: (angle [rad], velocity [rad/s]) limits the servo reference is clipped to (default: the
            paper's, ``Params``).
    """

    def __init__(self, scenario, mode: str = "physics", dt: float = 1e-3, safety_distance: float = 0.1,
                 obstacle_kind: str | None = None, scene_path=DEFAULT_SCENE, reference_window=REFERENCE_WINDOW,
                 joint_limits=None):
        q_limit, dq_limit = (Params().q_limit, Params().dq_limit) if joint_limits is None else joint_limits
        self.scene: Scene = load_scene(scenario.obstacles, scene_path, safety_distance, obstacle_kind)
        n = self.scene.joints.size
        super().__init__(self.scene.model, self.scene.joints, self.scene.link_geoms, self.scene.obstacle_geoms,
                         (np.full(n, -q_limit), np.full(n, q_limit), np.full(n, dq_limit)), mode, dt,
                         reference_window)
        self._check_link_lengths(scenario.link_lengths)

    def _check_link_lengths(self, link_lengths) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        sites = np.vstack([self.data.site_xpos[self.scene.joint_sites], self.data.site_xpos[self.scene.ee_site]])
        lengths = np.linalg.norm(np.diff(sites[:, :2], axis=0), axis=1)
        if not np.allclose(lengths, link_lengths, atol=1e-6):
            raise ArmSimError(f"model link lengths {np.round(lengths, 6).tolist()} m differ from the scenario's "
                              f"{list(link_lengths)} m")

    def reset(self, q0, dq0, obstacles=None) -> None:
        """Start at ``q0`` [rad], ``dq0`` [rad/s]; the reference starts there too; the obstacles on the arm's
        plane."""
        super().reset(q0, dq0)
        self.data.mocap_pos[:, 2] = self.scene.plane_z

    @staticmethod
    def column_bytes_per_step(n: int, n_links: int, n_obst: int) -> int:
        """Memory of one row of :meth:`extra_columns` and its raw buffers [bytes]."""
        pairs = n_links * n_obst
        return 8 * (pairs * (1 + 6 + 1 + 2) + 1 + 2 * n) + 2

    def extra_columns(self, n_steps: int, n_links: int, n_obst: int) -> dict[str, np.ndarray]:
        """The plant's log columns: MuJoCo's distance of every pair and its nearest point on the link (filled by
        :meth:`finish` from the raw ``mj_geomDistance`` results, surface to surface, and their ``fromto``), the
        contacts, the servo reference and its largest error."""
        self.raw_surface = np.zeros((n_steps, n_links * n_obst))
        self.raw_fromto = np.zeros((n_steps, n_links * n_obst, 6))
        return {"mj_distance": np.zeros((n_steps, n_links, n_obst)),
                "mj_nearest_point": np.zeros((n_steps, n_links, n_obst, 2)),
                "contacts": np.zeros(n_steps, dtype=np.int16), "joint_tracking_error": np.zeros(n_steps),
                "q_ref": np.zeros((n_steps, self.q_ref.size)), "dq_ref": np.zeros((n_steps, self.q_ref.size))}

    def finish(self, log: dict) -> None:
        """Turn the recorded distance queries into the centre-line convention."""
        shape = log["mj_distance"].shape
        distance, nearest = centre_line_from_surface(self.raw_surface.reshape(shape),
                                                     self.raw_fromto.reshape(*shape, 6), self.scene.link_radius,
                                                     self.scene.obstacle_radius)
        log["mj_distance"][:] = distance
        log["mj_nearest_point"][:] = nearest


def centre_line_from_surface(surface: np.ndarray, fromto: np.ndarray, link_radius: np.ndarray,
                             obstacle_radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's capsule-sphere distance queries in the paper's centre-line convention.

    Args:
        surface: (..., L, K) ``mj_geomDistance`` results, surface to surface [m] (negative when penetrating).
        fromto: (..., L, K, 6) its nearest points, capsule surface then sphere surface [m].
        link_radius: (L,) capsule radii [m]. obstacle_radius: (K,) sphere radii [m].

    Returns:
        (distance (..., L, K): surface distance plus both radii [m]; nearest (..., L, K, 2): the point on the link's
        centre line, the capsule surface point moved back by the link radius [m]).
    """
    distance = surface + link_radius[:, None] + obstacle_radius[None, :]
    gap = fromto[..., 3:5] - fromto[..., 0:2]  # capsule surface -> sphere surface
    norm = np.linalg.norm(gap, axis=-1, keepdims=True)
    toward = gap / np.where(norm > 1e-12, norm, np.inf)
    # Separated: the centre line lies a link radius behind the surface point, away from the sphere; penetrating,
    # MuJoCo's points cross over and the sign flips.
    back = (np.sign(surface) * link_radius[:, None])[..., None]
    return distance, fromto[..., 0:2] - back * toward
