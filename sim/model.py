"""Loading the MJCF scene, adding the scenario's obstacles as mocap bodies, and checking what the loop needs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from armsim.controller.errors import ArmSimError, InvalidParameterError

#: The paper's arm in its scene (floor, light, top-down camera).
DEFAULT_SCENE = Path(__file__).resolve().parent.parent / "models" / "four_link_arm" / "scene.xml"

N_JOINTS = 4
#: Names the loop looks up in the model (i = 1..4).
REQUIRED = {
    "joint": [f"joint{i}" for i in range(1, N_JOINTS + 1)],
    "geom": [f"link{i}" for i in range(1, N_JOINTS + 1)],
    "site": [f"joint{i}_site" for i in range(1, N_JOINTS + 1)] + ["ee"],
    "sensor": [f"joint{i}_pos" for i in range(1, N_JOINTS + 1)] + [f"joint{i}_vel" for i in range(1, N_JOINTS + 1)],
    "actuator": [f"joint{i}_position" for i in range(1, N_JOINTS + 1)]
    + [f"joint{i}_velocity" for i in range(1, N_JOINTS + 1)],
}
_OBJ = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "geom": mujoco.mjtObj.mjOBJ_GEOM, "site": mujoco.mjtObj.mjOBJ_SITE,
        "sensor": mujoco.mjtObj.mjOBJ_SENSOR, "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
        "body": mujoco.mjtObj.mjOBJ_BODY}

#: Colours of solid and ghost obstacles, and of the translucent safety disc drawn around each centre.
SOLID_RGBA = (0.85, 0.25, 0.2, 1.0)
GHOST_RGBA = (0.85, 0.25, 0.2, 0.35)
DISC_RGBA = (1.0, 0.55, 0.1, 0.3)


class ModelError(ArmSimError):
    """The MJCF model is missing, does not compile, or lacks what the loop needs."""


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the ids the loop uses.

    Attributes:
        model: the compiled MjModel (obstacles included).
        joint_qpos, joint_dof: (4,) qpos / dof addresses of the arm's joints.
        link_geoms: (4,) geom ids of the link capsules. link_radius: (4,) their radii [m].
        obstacle_geoms: (K,) geom ids of the obstacle spheres. obstacle_radius: (K,) [m].
        obstacle_mocap: (K,) mocap ids. obstacle_solid: (K,) collides with the links.
        pos_sensor, vel_sensor: (4,) sensordata addresses of joint position / velocity sensors.
        pos_actuator, vel_actuator: (4,) actuator ids. joint_sites: (4,) site ids, ee_site: tip site id.
        plane_z: height of the arm's plane of motion [m].
    """

    model: mujoco.MjModel
    joint_qpos: np.ndarray
    joint_dof: np.ndarray
    link_geoms: np.ndarray
    link_radius: np.ndarray
    obstacle_geoms: np.ndarray
    obstacle_radius: np.ndarray
    obstacle_mocap: np.ndarray
    obstacle_solid: np.ndarray
    pos_sensor: np.ndarray
    vel_sensor: np.ndarray
    pos_actuator: np.ndarray
    vel_actuator: np.ndarray
    joint_sites: np.ndarray
    ee_site: int
    plane_z: float


def _spec_from_file(path: Path) -> mujoco.MjSpec:
    if path.is_dir():
        raise ModelError(f"model {str(path)!r} is a folder; give the scene's MJCF file "
                         f"(e.g. {str(path / 'scene.xml')!r})")
    if not path.is_file():
        raise ModelError(f"model {str(path)!r} does not exist")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises plain ValueError/Exception with its parser message
        raise ModelError(f"model {str(path)!r} does not load: {str(exc).strip().splitlines()[0]}") from None


def _ids(model: mujoco.MjModel, kind: str, names) -> np.ndarray:
    return np.array([mujoco.mj_name2id(model, _OBJ[kind], name) for name in names], dtype=int)


def check_model(model: mujoco.MjModel) -> None:
    """Raise :class:`ModelError` naming every joint, geom, site, sensor or actuator the loop needs but lacks."""
    missing = [f"{kind} {name!r}" for kind, names in REQUIRED.items() for name in names
               if mujoco.mj_name2id(model, _OBJ[kind], name) < 0]
    if missing:
        raise ModelError(f"model lacks what the loop needs: {', '.join(missing)}")


def load_scene(obstacles=(), path=DEFAULT_SCENE, safety_distance: float = 0.1,
               obstacle_kind: str | None = None) -> Scene:
    """Compile the scene at ``path`` with one mocap sphere per obstacle.

    Args:
        obstacles: the scenario's :class:`~sim.scenarios.Obstacle` list (motion, radius, solid, name).
        path: scene MJCF.
        safety_distance: ``d`` [m]; each link radius plus obstacle radius must stay below it.
        obstacle_kind: ``None`` (each obstacle's own), ``"solid"`` or ``"ghost"`` for all.
    """
    spec = _spec_from_file(Path(path))
    try:
        base_model = spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"model {str(path)!r} does not compile: {str(exc).strip().splitlines()[0]}") from None
    check_model(base_model)
    link_ids = _ids(base_model, "geom", REQUIRED["geom"])
    link_radius = base_model.geom_size[link_ids, 0].copy()
    data = mujoco.MjData(base_model)
    mujoco.mj_kinematics(base_model, data)
    plane_z = float(data.site_xpos[_ids(base_model, "site", ["joint1_site"])[0]][2])

    names = set()
    for k, obstacle in enumerate(obstacles):
        radius = float(obstacle.radius)
        name = f"{obstacle.name}{k}"
        if name in names:
            raise InvalidParameterError(f"two obstacles are named {name!r}")
        names.add(name)
        if not radius > 0:
            raise InvalidParameterError(f"obstacle {name!r} radius {radius!r} m must be > 0")
        if link_radius.max() + radius >= safety_distance:
            raise InvalidParameterError(
                f"obstacle {name!r}: link radius {link_radius.max():g} m + obstacle radius {radius:g} m = "
                f"{link_radius.max() + radius:g} m must stay below the safety distance d = {safety_distance:g} m")
        solid = obstacle.solid if obstacle_kind is None else obstacle_kind == "solid"
        pos, _, _ = obstacle.motion.state(0.0)
        body = spec.worldbody.add_body(name=name, mocap=True, pos=[pos[0], pos[1], plane_z])
        body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0],
                      contype=2 if solid else 0, conaffinity=1 if solid else 0,
                      rgba=list(SOLID_RGBA if solid else GHOST_RGBA), group=1)
        # The safety distance d around the centre, drawn only (never collides, never measured).
        body.add_geom(name=f"{name}_safety", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[safety_distance, 0.0005, 0], pos=[0, 0, -0.012], contype=0, conaffinity=0,
                      rgba=list(DISC_RGBA), group=2)
    try:
        model = spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"scene with obstacles does not compile: {str(exc).strip().splitlines()[0]}") from None

    obstacle_names = [f"{o.name}{k}" for k, o in enumerate(obstacles)]
    obstacle_geoms = _ids(model, "geom", obstacle_names)
    obstacle_bodies = _ids(model, "body", obstacle_names)
    sensor_adr = model.sensor_adr
    return Scene(
        model=model,
        joint_qpos=model.jnt_qposadr[_ids(model, "joint", REQUIRED["joint"])].copy(),
        joint_dof=model.jnt_dofadr[_ids(model, "joint", REQUIRED["joint"])].copy(),
        link_geoms=_ids(model, "geom", REQUIRED["geom"]),
        link_radius=link_radius,
        obstacle_geoms=obstacle_geoms,
        obstacle_radius=model.geom_size[obstacle_geoms, 0].copy() if len(obstacles) else np.zeros(0),
        obstacle_mocap=model.body_mocapid[obstacle_bodies].copy() if len(obstacles) else np.zeros(0, dtype=int),
        obstacle_solid=np.array([model.geom_contype[g] != 0 for g in obstacle_geoms], dtype=bool),
        pos_sensor=sensor_adr[_ids(model, "sensor", REQUIRED["sensor"][:N_JOINTS])].copy(),
        vel_sensor=sensor_adr[_ids(model, "sensor", REQUIRED["sensor"][N_JOINTS:])].copy(),
        pos_actuator=_ids(model, "actuator", REQUIRED["actuator"][:N_JOINTS]),
        vel_actuator=_ids(model, "actuator", REQUIRED["actuator"][N_JOINTS:]),
        joint_sites=_ids(model, "site", REQUIRED["site"][:N_JOINTS]),
        ee_site=int(_ids(model, "site", ["ee"])[0]),
        plane_z=plane_z,
    )
