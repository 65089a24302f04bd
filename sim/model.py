"""The MuJoCo scene: loading the paper arm's MJCF and checking what its loop needs, and the one builder of every
arm's obstacles (:func:`add_obstacles`: mocap bodies of any primitive shape, one set of collision bits and
colours)."""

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

#: Colours of solid and ghost obstacles, and of the translucent safety disc drawn around a planar obstacle.
SOLID_RGBA = (0.85, 0.25, 0.2, 1.0)
GHOST_RGBA = (0.85, 0.25, 0.2, 0.35)
DISC_RGBA = (1.0, 0.55, 0.1, 0.3)
#: The collision bit of every arm's obstacles (their contype) and of the links that meet them (conaffinity):
#: the paper arm's links carry it in their MJCF, :func:`~sim.arm_model.prepare_arm_spec` sets it on any arm's.
OBSTACLE_BIT = 1 << 5
#: The obstacles' shapes, as MuJoCo's geom types.
GEOM_TYPES = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
              "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX,
              "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID}


class ModelError(ArmSimError):
    """The MJCF model is missing, does not compile, or lacks what the loop needs."""


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the ids the loop uses.

    Attributes:
        model: the compiled MjModel (obstacles included).
        joints: (4,) the arm's joint ids, base first (the plant finds their servos and sensors).
        link_geoms: (4,) geom ids of the link capsules. link_radius: (4,) their radii [m].
        obstacle_geoms: (K,) geom ids of the obstacle spheres. obstacle_radius: (K,) [m].
        obstacle_mocap: (K,) mocap ids. joint_sites: (4,) site ids, ee_site: tip site id.
        plane_z: height of the arm's plane of motion [m].
    """

    model: mujoco.MjModel
    joints: np.ndarray
    link_geoms: np.ndarray
    link_radius: np.ndarray
    obstacle_geoms: np.ndarray
    obstacle_radius: np.ndarray
    obstacle_mocap: np.ndarray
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


def add_obstacles(spec: mujoco.MjSpec, obstacles, shell: float | None = None) -> None:
    """Add each of ``obstacles``, ``(name, kind, size, position, quaternion, solid)``, to ``spec`` as a geom of that
    name on a mocap body of that name: ``kind`` one of :data:`GEOM_TYPES`, ``size`` MuJoCo's [m]; a solid one
    meets the links (contype :data:`OBSTACLE_BIT`), a ghost registers no contact (distance only). ``shell``: the
    safety distance ``d`` [m], drawn as a translucent disc around each centre (the planar arm's top view; never
    collides, never measured)."""
    for name, kind, size, position, quaternion, solid in obstacles:
        if kind not in GEOM_TYPES:
            raise InvalidParameterError(f"obstacle {name!r}: kind {kind!r}; allowed: {', '.join(GEOM_TYPES)}")
        body = spec.worldbody.add_body(name=name, mocap=True, pos=list(position), quat=list(quaternion))
        body.add_geom(name=name, type=GEOM_TYPES[kind], size=list(size) + [0.0] * (3 - len(size)),
                      contype=OBSTACLE_BIT if solid else 0, conaffinity=0,
                      rgba=list(SOLID_RGBA if solid else GHOST_RGBA), group=1)
        if shell is not None:
            body.add_geom(name=f"{name}_safety", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[shell, 0.0005, 0],
                          pos=[0, 0, -0.012], contype=0, conaffinity=0, rgba=list(DISC_RGBA), group=2)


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

    names, placed = set(), []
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
        placed.append((name, "sphere", (radius,), (pos[0], pos[1], plane_z), (1.0, 0.0, 0.0, 0.0), solid))
    add_obstacles(spec, placed, shell=safety_distance)
    try:
        model = spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"scene with obstacles does not compile: {str(exc).strip().splitlines()[0]}") from None

    obstacle_names = [f"{o.name}{k}" for k, o in enumerate(obstacles)]
    obstacle_geoms = _ids(model, "geom", obstacle_names)
    obstacle_bodies = _ids(model, "body", obstacle_names)
    return Scene(
        model=model,
        joints=_ids(model, "joint", REQUIRED["joint"]),
        link_geoms=_ids(model, "geom", REQUIRED["geom"]),
        link_radius=link_radius,
        obstacle_geoms=obstacle_geoms,
        obstacle_radius=model.geom_size[obstacle_geoms, 0].copy() if len(obstacles) else np.zeros(0),
        obstacle_mocap=model.body_mocapid[obstacle_bodies].copy() if len(obstacles) else np.zeros(0, dtype=int),
        joint_sites=_ids(model, "site", REQUIRED["site"][:N_JOINTS]),
        ee_site=int(_ids(model, "site", ["ee"])[0]),
        plane_z=plane_z,
    )
