"""MuJoCo in the loop: the arm driven through joint position/velocity servos, obstacles on mocap bodies, and
MuJoCo's distance queries cross-checking the controller's nearest-point geometry every step."""

from __future__ import annotations

import mujoco
import numpy as np

from controller.errors import ArmSimError
from sim.model import DEFAULT_SCENE, Scene, load_scene
from sim.run import integrate_reference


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
    """

    def __init__(self, scenario, mode: str = "physics", dt: float = 1e-3, safety_distance: float = 0.1,
                 obstacle_kind: str | None = None, scene_path=DEFAULT_SCENE, reference_window=(0.02, 0.5)):
        if mode not in ("physics", "kinematic"):
            raise ArmSimError(f"mode {mode!r}; allowed: 'physics', 'kinematic'")
        self.mode = mode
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
        self._pairs = [(i, k, int(g), int(o)) for i, g in enumerate(self.scene.link_geoms)
                       for k, o in enumerate(self.scene.obstacle_geoms)]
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
        self.data.qpos[self.scene.joint_qpos] = q0
        self.data.qvel[self.scene.joint_dof] = dq0
        self.q_ref = np.array(q0, dtype=float)
        self.dq_ref = np.array(dq0, dtype=float)
        self._set_ctrl(self.q_ref, self.dq_ref)
        self.data.mocap_pos[:, 2] = self.scene.plane_z
        self.reference_clamp_steps = 0

    def move_obstacles(self, positions: np.ndarray) -> None:
        """Place every obstacle centre for this step and bring MuJoCo's geometry (and sensors) up to date."""
        if self.n_obstacles:
            self.data.mocap_pos[self.scene.obstacle_mocap, :2] = positions
        if self.mode == "physics":
            mujoco.mj_step1(self.model, self.data)  # positions, velocities, collisions, sensors of this state
        else:
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_collision(self.model, self.data)

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured joint angles [rad] and velocities [rad/s] (the sensors in physics mode)."""
        if self.mode == "physics":
            sensors = self.data.sensordata
            self._measured = (sensors[self.scene.pos_sensor].copy(), sensors[self.scene.vel_sensor].copy())
            return self._measured[0].copy(), self._measured[1].copy()
        return self.data.qpos[self.scene.joint_qpos].copy(), self.data.qvel[self.scene.joint_dof].copy()

    def apply(self, ddq: np.ndarray) -> None:
        """Advance one control step under the commanded ``ddq`` [rad/s^2]."""
        if self.mode == "kinematic":
            q, dq = integrate_reference(self.data.qpos[self.scene.joint_qpos], self.data.qvel[self.scene.joint_dof],
                                        ddq, self.dt)
            self.data.qpos[self.scene.joint_qpos] = q
            self.data.qvel[self.scene.joint_dof] = dq
            self.data.time += self.dt
            self.q_ref, self.dq_ref = q, dq
            return
        h = self.model.opt.timestep
        q, dq = self._measured
        window_q, window_dq = self.reference_window
        q_start = np.minimum(np.maximum(self.q_ref, q - window_q), q + window_q)
        dq_start = np.minimum(np.maximum(self.dq_ref, dq - window_dq), dq + window_dq)
        if not (np.array_equal(q_start, self.q_ref) and np.array_equal(dq_start, self.dq_ref)):
            self.reference_clamp_steps += 1
        for j in range(self.substeps):
            # The servos aim at the reference at the end of this physics sub-step.
            self._set_ctrl(*integrate_reference(q_start, dq_start, ddq, (j + 1) * h))
            if j == 0:
                mujoco.mj_step2(self.model, self.data)
            else:
                mujoco.mj_step(self.model, self.data)
        self.q_ref, self.dq_ref = integrate_reference(q_start, dq_start, ddq, self.dt)

    def _set_ctrl(self, q_ref: np.ndarray, dq_ref: np.ndarray) -> None:
        self.data.ctrl[self.scene.pos_actuator] = q_ref
        self.data.ctrl[self.scene.vel_actuator] = dq_ref

    # ---------------------------------------------------------------------------------------------- logging

    def extra_columns(self, n_steps: int, n_links: int, n_obst: int) -> dict[str, np.ndarray]:
        self._raw_surface = np.zeros((n_steps, n_links, n_obst))  # mj_geomDistance, surface to surface [m]
        self._raw_fromto = np.zeros((n_steps, n_links, n_obst, 6))  # its nearest surface points
        return {
            "mj_distance": np.zeros((n_steps, n_links, n_obst)),
            "mj_nearest_point": np.zeros((n_steps, n_links, n_obst, 2)),
            "contacts": np.zeros(n_steps, dtype=np.int16),
            "joint_tracking_error": np.zeros(n_steps),
            "q_ref": np.zeros((n_steps, 4)),
        }

    def record(self, log: dict, k: int) -> None:
        """Step ``k``: MuJoCo's distance queries, arm-obstacle contacts, the reference and the servo error."""
        log["q_ref"][k] = self.q_ref
        log["contacts"][k] = self.arm_obstacle_contacts()
        model, data, surface, fromto = self.model, self.data, self._raw_surface[k], self._raw_fromto[k]
        for i, j, link_geom, obst_geom in self._pairs:
            surface[i, j] = mujoco.mj_geomDistance(model, data, link_geom, obst_geom, 10.0, fromto[i, j])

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
