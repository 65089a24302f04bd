"""MuJoCo in the loop: the arm driven through joint position/velocity servos, obstacles on mocap bodies, and
MuJoCo's distance queries cross-checking the controller's nearest-point geometry every step."""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from armsim.controller.errors import ArmSimError
from armsim.controller.params import Params
from armsim.sim import mjc
from armsim.sim.mjc import FUNCTIONS, addresses
from armsim.sim.model import DEFAULT_SCENE, Scene, load_scene
from armsim.sim.servo import REFERENCE_WINDOW, advance_reference, command_servos, integrate_reference


class MujocoPlant:
    """The simulated arm. Two modes on the same MuJoCo scene:

    - ``"physics"``: each control step the commanded ``ddq`` advances a joint reference ``(q_ref, dq_ref)`` (its
      own integrator, never re-seeded from the measurement); joint position and velocity actuators track the
      reference, interpolated at every physics sub-step; the measured ``q, dq`` come from MuJoCo's sensors.
    - ``"kinematic"``: the paper's ideal double integrator; MuJoCo only holds the state and measures geometry.

    Anti-windup: when something holds the arm back (a contact), the reference would run on without bound. Before
    each step it is therefore kept within ``reference_window`` of the measurement (angle [rad], velocity [rad/s]);
    in free motion the servo error is far smaller (about 4e-4 rad) and the window never acts.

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
        if mode not in ("physics", "kinematic"):
            raise ArmSimError(f"mode {mode!r}; allowed: 'physics', 'kinematic'")
        self.mode = mode
        if joint_limits is None:
            joint_limits = (Params().q_limit, Params().dq_limit)
        self.joint_limits = tuple(float(v) for v in joint_limits)  # (q_limit [rad], dq_limit [rad/s]) of the servos
        self.dt = dt
        self.reference_window = reference_window
        self.scene: Scene = load_scene(scenario.obstacles, scene_path, safety_distance, obstacle_kind)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        substeps = dt / self.model.opt.timestep
        if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
            raise ArmSimError(f"control step {dt} s is not a whole number of model timesteps "
                              f"({self.model.opt.timestep} s)")
        self.substeps = int(round(substeps))
        self._check_link_lengths(scenario.link_lengths)
        self.n_obstacles = len(scenario.obstacles)
        # (link geom, obstacle geom) of every link and obstacle, link-major as the log's (L, K) columns.
        self._pairs = np.array([(g, o) for g in self.scene.link_geoms for o in self.scene.obstacle_geoms],
                               dtype=np.int32).reshape(-1, 2)
        self._solid_geoms = set(self.scene.obstacle_geoms[self.scene.obstacle_solid].tolist())
        self._link_geoms = set(self.scene.link_geoms.tolist())

    def _check_link_lengths(self, link_lengths) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        sites = np.vstack([self.data.site_xpos[self.scene.joint_sites], self.data.site_xpos[self.scene.ee_site]])
        lengths = np.linalg.norm(np.diff(sites[:, :2], axis=0), axis=1)
        if not np.allclose(lengths, link_lengths, atol=1e-6):
            raise ArmSimError(f"model link lengths {np.round(lengths, 6).tolist()} m differ from the scenario's "
                              f"{list(link_lengths)} m")

    # --------------------------------------------------------------------------------------- the loop's calls

    def reset(self, q0, dq0, obstacles) -> None:
        """Start at ``q0`` [rad], ``dq0`` [rad/s]; the reference starts there too."""
        mujoco.mj_resetData(self.model, self.data)
        scene, data = self.scene, self.data
        data.qpos[scene.joint_qpos] = q0
        data.qvel[scene.joint_dof] = dq0
        self.q_ref = np.array(q0, dtype=float)
        self.dq_ref = np.array(dq0, dtype=float)
        self._set_ctrl(self.q_ref, self.dq_ref)
        data.mocap_pos[:, 2] = scene.plane_z
        self.reference_clamp_steps = 0
        # The loop's calls work on MuJoCo's arrays through these views (its buffers never move) and indices.
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._sensors, self._mocap = data.sensordata, data.mocap_pos
        self._index = {name: np.asarray(getattr(scene, name), dtype=np.int64) for name in (
            "joint_qpos", "joint_dof", "pos_sensor", "vel_sensor", "pos_actuator", "vel_actuator", "obstacle_mocap")}
        self._plan = np.zeros((self.substeps, 2, self.q_ref.size))  # servo commands of each physics sub-step
        q_limit, dq_limit = self.joint_limits
        n = self.q_ref.size
        self._limits = (np.full(n, -q_limit), np.full(n, q_limit), np.full(n, dq_limit))  # lower, upper, velocity
        self._address = addresses(self.model, data)
        self._advance_args = None  # set by extra_columns, with the log's buffers

    def sense(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Place every obstacle centre (K, 2) [m] for this step, bring MuJoCo's geometry, contacts and sensors up
        to date, and return the measured joint angles [rad] and velocities [rad/s] (the sensors in physics mode)."""
        index = self._index
        model, data = self._address
        if self.mode == "physics":
            return _sense(FUNCTIONS, model, data, True, self._mocap, index["obstacle_mocap"], positions, self._sensors,
                          index["pos_sensor"], self._sensors, index["vel_sensor"])
        return _sense(FUNCTIONS, model, data, False, self._mocap, index["obstacle_mocap"], positions, self._qpos,
                      index["joint_qpos"], self._qvel, index["joint_dof"])

    def apply(self, ddq: np.ndarray, q: np.ndarray, dq: np.ndarray) -> None:
        """Advance one control step under the commanded ``ddq`` [rad/s^2], from this step's measured ``q, dq``."""
        index = self._index
        if self.mode == "kinematic":
            _advance_joints(self._qpos, self._qvel, index["joint_qpos"], index["joint_dof"], ddq, self.dt,
                            self.q_ref, self.dq_ref)
            self.data.time += self.dt
            return
        model, data = self._address
        window_q, window_dq = self.reference_window
        self.reference_clamp_steps += _servo_step(FUNCTIONS, model, data, self.q_ref, self.dq_ref, q, dq, ddq, window_q,
                                                  window_dq, self.model.opt.timestep, self.dt, self._plan,
                                                  self._ctrl, index["pos_actuator"], index["vel_actuator"],
                                                  *self._limits)
        for j in range(1, self.substeps):
            self._set_ctrl(self._plan[j, 0], self._plan[j, 1])
            mujoco.mj_step(self.model, self.data)

    def advance(self, log: dict, k: int, ddq: np.ndarray, q: np.ndarray, dq: np.ndarray,
                positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`record` step ``k``, :meth:`apply` ``ddq`` and :meth:`sense` the next step's obstacle centres
        ``positions``; returns the next measured ``q, dq``. In physics with one sub-step per control step, one
        compiled call does the same operations on MuJoCo's data in the same order (a test checks that the run is
        the same to the bit), without the overhead of three calls from Python."""
        if self._advance_args is None:
            self.record(log, k)
            self.apply(ddq, q, dq)
            return self.sense(positions)
        if self.data.ncon:
            self._col_contacts[k] = self.arm_obstacle_contacts()
        clamped, q_next, dq_next = _physics_advance(*self._advance_args, k, q, dq, ddq, positions)
        self.reference_clamp_steps += clamped
        return q_next, dq_next

    def _set_ctrl(self, q_ref: np.ndarray, dq_ref: np.ndarray) -> None:
        self.data.ctrl[self.scene.pos_actuator] = q_ref
        self.data.ctrl[self.scene.vel_actuator] = dq_ref

    # ---------------------------------------------------------------------------------------------- logging

    @staticmethod
    def column_bytes_per_step(n: int, n_links: int, n_obst: int) -> int:
        """Memory of one row of :meth:`extra_columns` and its raw buffers [bytes]."""
        pairs = n_links * n_obst
        return 8 * (pairs * (1 + 6 + 1 + 2) + 1 + 2 * n) + 2

    def extra_columns(self, n_steps: int, n_links: int, n_obst: int) -> dict[str, np.ndarray]:
        self._raw_surface = np.zeros((n_steps, n_links, n_obst))  # mj_geomDistance, surface to surface [m]
        self._raw_fromto = np.zeros((n_steps, n_links, n_obst, 6))  # its nearest surface points
        columns = {
            "mj_distance": np.zeros((n_steps, n_links, n_obst)),
            "mj_nearest_point": np.zeros((n_steps, n_links, n_obst, 2)),
            "contacts": np.zeros(n_steps, dtype=np.int16),
            "joint_tracking_error": np.zeros(n_steps),
            "q_ref": np.zeros((n_steps, self.q_ref.size)),
            "dq_ref": np.zeros((n_steps, self.q_ref.size)),
        }
        self._col_q_ref, self._col_dq_ref = columns["q_ref"], columns["dq_ref"]
        self._col_contacts = columns["contacts"]
        index, (model, data) = self._index, self._address
        # :meth:`advance`'s kernel arguments that stay the same every step (MuJoCo's buffers never move); none: it
        # calls the three steps one by one.
        self._advance_args = None
        if self.mode == "physics" and self.substeps == 1:
            self._advance_args = (FUNCTIONS, model, data, self._pairs, self._raw_surface, self._raw_fromto,
                                  self._col_q_ref, self._col_dq_ref, self.q_ref, self.dq_ref, *self.reference_window,
                                  self.model.opt.timestep, self.dt, self._plan, self._ctrl, index["pos_actuator"],
                                  index["vel_actuator"], *self._limits, self._mocap, index["obstacle_mocap"],
                                  self._sensors, index["pos_sensor"], index["vel_sensor"])
        return columns

    def record(self, log: dict, k: int) -> None:
        """Step ``k``: MuJoCo's distance queries, arm-obstacle contacts, the reference and the servo error."""
        self._col_q_ref[k] = self.q_ref
        self._col_dq_ref[k] = self.dq_ref
        if self.data.ncon:
            self._col_contacts[k] = self.arm_obstacle_contacts()
        model, data = self._address
        _distances(FUNCTIONS, model, data, self._pairs, self._raw_surface[k].reshape(-1),
                   self._raw_fromto[k].reshape(-1, 6))

    def finish(self, log: dict) -> None:
        """Turn the recorded distance queries into the centre-line convention, and the servo error."""
        log["joint_tracking_error"][:] = np.abs(log["q"] - log["q_ref"]).max(axis=1)
        distance, nearest = centre_line_from_surface(self._raw_surface, self._raw_fromto, self.scene.link_radius,
                                                     self.scene.obstacle_radius)
        log["mj_distance"][:] = distance
        log["mj_nearest_point"][:] = nearest

    def arm_obstacle_contacts(self) -> int:
        """Number of active contacts between a link and a solid obstacle."""
        data = self.data
        if data.ncon == 0 or not self._solid_geoms:
            return 0
        count = 0
        for g1, g2 in data.contact.geom[: data.ncon]:
            if (g1 in self._link_geoms and g2 in self._solid_geoms) or (g2 in self._link_geoms
                                                                        and g1 in self._solid_geoms):
                count += 1
        return count

    def close_summary(self) -> dict:
        return {"mujoco_warnings": int(sum(w.number for w in self.data.warning)),
                "reference_clamp_steps": self.reference_clamp_steps,
                "physics_timestep": self.model.opt.timestep, "physics_substeps": self.substeps}


@njit(cache=True)
def _sense(functions, model, data, physics, mocap_pos, mocap, positions, angles, angle_index, rates,
           rate_index):  # pragma: no cover - compiled
    """Obstacle centres (K, 2) into the mocap bodies ``mocap`` (x and y; z stays on the plane); then MuJoCo's
    first half-step (physics) or its kinematics and collision detection; returns new arrays
    ``(angles[angle_index], rates[rate_index])``."""
    for k in range(mocap.size):
        mocap_pos[mocap[k], 0] = positions[k, 0]
        mocap_pos[mocap[k], 1] = positions[k, 1]
    if physics:
        mjc.call(functions[mjc.STEP1], model, data)  # positions, velocities, collisions, sensors
    else:
        mjc.call(functions[mjc.KINEMATICS], model, data)
        mjc.call(functions[mjc.COLLISION], model, data)
    return angles[angle_index], rates[rate_index]


@njit(cache=True)
def _distances(functions, model, data, pairs, surface, fromto):  # pragma: no cover - compiled
    """``mj_geomDistance`` of every (link, obstacle) geom pair: surface to surface [m] and its ``fromto``."""
    for p in range(pairs.shape[0]):
        surface[p] = mjc.geom_distance(functions[mjc.GEOM_DISTANCE], model, data, pairs[p, 0], pairs[p, 1], 10.0,
                                       fromto[p].ctypes.data)


@njit(cache=True)
def _advance_joints(qpos, qvel, qpos_index, dof_index, ddq, dt, q_out, dq_out):  # pragma: no cover - compiled
    """Kinematic mode: the joints double-integrate ``ddq`` over ``dt`` in place; the new state into the outs."""
    q, dq = integrate_reference(qpos[qpos_index], qvel[dof_index], ddq, dt)
    for i in range(q.size):
        qpos[qpos_index[i]] = q[i]
        qvel[dof_index[i]] = dq[i]
        q_out[i] = q[i]
        dq_out[i] = dq[i]


@njit(cache=True)
def _servo_step(functions, model, data, q_ref, dq_ref, q, dq, ddq, window_q, window_dq, h, dt, plan, ctrl, pos_actuator,
                vel_actuator, lower, upper, velocity):  # pragma: no cover - compiled
    """Physics mode, one control step of the joint reference (:func:`~sim.servo.advance_reference`), the first
    sub-step's command into the servos, then MuJoCo's second half-step. Returns 1 if the reference window acted."""
    clamped = advance_reference(q_ref, dq_ref, q, dq, ddq, window_q, window_dq, h, dt, plan, lower, upper, velocity)
    command_servos(plan, 0, ctrl, pos_actuator, vel_actuator)
    mjc.call(functions[mjc.STEP2], model, data)
    return clamped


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


@njit(cache=True)
def _physics_advance(functions, model, data, pairs, surface, fromto, q_ref_log, dq_ref_log, q_ref, dq_ref, window_q,
                     window_dq, h, dt, plan, ctrl, pos_actuator, vel_actuator, lower, upper, velocity, mocap_pos, mocap,
                     sensors, pos_sensor, vel_sensor, k, q, dq, ddq, positions):  # pragma: no cover - compiled
    """:meth:`MujocoPlant.advance` with one physics sub-step: the reference and distances of step ``k`` into the
    log's rows, :func:`_servo_step`, then :func:`_sense` of the next step; returns ``(clamped, q, dq)``: whether the
    reference window acted, and the next step's measured angles and velocities."""
    q_ref_log[k] = q_ref
    dq_ref_log[k] = dq_ref
    _distances(functions, model, data, pairs, surface[k].reshape(-1), fromto[k].reshape(-1, 6))
    clamped = _servo_step(functions, model, data, q_ref, dq_ref, q, dq, ddq, window_q, window_dq, h, dt, plan, ctrl,
                          pos_actuator, vel_actuator, lower, upper, velocity)
    angles, rates = _sense(functions, model, data, True, mocap_pos, mocap, positions, sensors, pos_sensor, sensors,
                           vel_sensor)
    return clamped, angles, rates
