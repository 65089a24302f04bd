"""The one MuJoCo scene builder, for every arm: any MJCF arm made ready for the loop (:func:`prepare_arm_spec`,
:func:`prepare_arm`), the paper arm's scene on it (:func:`load_scene`, with the names its loop looks up checked),
and every arm's obstacles (:func:`add_obstacles`: mocap bodies of any primitive shape, one set of collision bits
and colours).

Any MJCF arm, through ``MjSpec``: the arm is the chain of hinge and slide joints from the end effector up to the
world. What is changed is reported in ``notes``:

- every other joint of the model (a gripper's fingers, a free object) is removed, so what it moved stays where the
  model puts it: fingers become part of their link, a free object a fixed one;
- the model's own actuators on the arm's joints are replaced by one position and one velocity servo per joint,
  with gains that scale with the joint's inertia ``I`` (the diagonal of the mass matrix, over seeded poses in the
  ranges): ``kp = (2 pi f)^2 I_min`` (the explicit position term stays stable where the joint is lightest) and
  ``kv = 2 (2 pi f) I_max`` (the velocity term, integrated implicitly, is stiff where it is heaviest), ``f`` =
  :data:`SERVO_HZ`; the model's servos are kept where each arm joint already has one position and one velocity
  servo;
- a timestep that does not divide the 1 ms control step is replaced by 1 ms, and the integrator by
  ``implicitfast``;
- gravity is compensated on the arm's bodies (``gravcomp``), as an arm's own controller does;
- a joint position and a joint velocity sensor are added on every arm joint that has none (the loop measures the
  arm through them, as the paper arm's scene does: a model's own sensors, with their noise, are read as they are);
- the arm's link geoms are made to register contacts with obstacles (contype and conaffinity bit
  :data:`OBSTACLE_BIT`), whatever their own collision bits; they still never collide with each other or with the
  rest of the model.

Obstacles (mocap bodies of any primitive shape) are added by :func:`prepare_arm` too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from armsim.controller.errors import ArmSimError, InvalidParameterError
from armsim.sim.mujoco_robot import MujocoRobot, hangs_from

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
#: the paper arm's links carry it in their MJCF, :func:`~sim.model.prepare_arm_spec` sets it on any arm's.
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
    """The paper arm's scene at ``path``, made ready for the loop as any arm is (:func:`prepare_arm_spec`), with
    one mocap sphere per obstacle on the arm's plane and its ``d`` disc drawn.

    Args:
        obstacles: the scenario's :class:`~sim.scenarios.Obstacle` list (motion, radius, solid, name).
        path: scene MJCF.
        safety_distance: ``d`` [m]; each link radius plus obstacle radius must stay below it.
        obstacle_kind: ``None`` (each obstacle's own), ``"solid"`` or ``"ghost"`` for all.
    """
    check_model(_compile(_spec_from_file(Path(path)), f"model {str(path)!r}"))  # every name it lacks, at once
    spec = prepare_arm_spec(path, "ee").spec
    base_model = _compile(spec, f"model {str(path)!r}")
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
    model = _compile(spec, "scene with obstacles")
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


# ------------------------------------------------------------------------------------------------ any MJCF arm

#: The servos' natural frequency [Hz]: at 1 ms steps ``omega h`` = 0.31, inside ``implicitfast``'s stable range.
SERVO_HZ = 50.0
CONTROL_STEP = 1e-3


@dataclass
class PreparedArm:
    """The compiled model, the arm's joint names (base first), the end effector, the start pose (the model's
    ``home`` keyframe if it has one, else its reference pose) and what was changed."""

    model: mujoco.MjModel
    joints: list[str]
    ee: str
    home: np.ndarray
    notes: list[str] = field(default_factory=list)
    #: geom-name pairs that get no barrier row (:func:`with_pairs`; MuJoCo still collides them)
    drop_pairs: tuple = ()


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"{what} does not compile: {str(exc).strip().splitlines()[0]}") from None


def joint_servos(model: mujoco.MjModel, joint: int) -> tuple[list[int], list[int]]:
    """The position servos (a ``position`` shortcut: ``biasprm[1] < 0``) and the velocity servos (``biasprm[2] <
    0``) acting on ``joint``."""
    on = [a for a in range(model.nu) if model.actuator_trntype[a] == int(mujoco.mjtTrn.mjTRN_JOINT)
          and model.actuator_trnid[a, 0] == joint]
    position = [a for a in on if model.actuator_biasprm[a, 1] < 0 and model.actuator_gainprm[a, 0] > 0]
    velocity = [a for a in on if model.actuator_biasprm[a, 1] == 0 and model.actuator_biasprm[a, 2] < 0]
    return position, velocity


def joint_sensors(model: mujoco.MjModel, joint: int) -> tuple[list[int], list[int]]:
    """The ``sensordata`` addresses of the ``jointpos`` and the ``jointvel`` sensors on ``joint``."""
    def on(kind) -> list[int]:
        return [int(model.sensor_adr[s]) for s in range(model.nsensor) if model.sensor_type[s] == int(kind)
                and model.sensor_objid[s] == joint and model.sensor_objtype[s] == int(mujoco.mjtObj.mjOBJ_JOINT)]
    return on(mujoco.mjtSensor.mjSENS_JOINTPOS), on(mujoco.mjtSensor.mjSENS_JOINTVEL)


def add_joint_sensors(spec: mujoco.MjSpec, model: mujoco.MjModel, names) -> int:
    """A ``jointpos`` and a ``jointvel`` sensor on each joint of ``names`` that lacks one (``model``: ``spec``
    compiled); returns how many sensors were added."""
    added = 0
    for name in names:
        position, velocity = joint_sensors(model, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name))
        for present, kind, suffix in ((position, mujoco.mjtSensor.mjSENS_JOINTPOS, "q"),
                                      (velocity, mujoco.mjtSensor.mjSENS_JOINTVEL, "dq")):
            if not present:
                spec.add_sensor(name=f"armsim_{name}_{suffix}", type=kind, objtype=mujoco.mjtObj.mjOBJ_JOINT,
                                objname=name)
                added += 1
    return added


def _inertia_range(model: mujoco.MjModel, joints: list[int], poses: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Per arm joint, the smallest and the largest diagonal of the mass matrix (armature included) over the
    reference pose and seeded random poses in the ranges [kg m^2 or kg]."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    dofs = model.jnt_dofadr[joints]
    qpos = model.jnt_qposadr[joints]
    lo = np.where(model.jnt_limited[joints], model.jnt_range[joints, 0], -np.pi)
    hi = np.where(model.jnt_limited[joints], model.jnt_range[joints, 1], np.pi)
    full = np.zeros((model.nv, model.nv))
    least, most = np.full(len(joints), np.inf), np.zeros(len(joints))
    for k in range(poses):
        data.qpos[:] = model.qpos0
        if k:
            data.qpos[qpos] = rng.uniform(lo, hi)
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        least = np.minimum(least, np.diag(full)[dofs])
        most = np.maximum(most, np.diag(full)[dofs])
    return least, most


@dataclass
class ArmSpec:
    """An arm made ready for the loop but for its obstacles (:func:`prepare_arm_spec`): its ``MjSpec``, the arm's
    joint names, the end effector, the model's key poses of the arm and what was changed. A sweep's worker keeps
    one and adds each episode's obstacles to a copy (:func:`with_obstacles`): one compile per episode."""

    spec: mujoco.MjSpec
    path: str
    joints: list[str]
    ee: str
    key_poses: dict
    notes: list[str]
    drop_pairs: tuple = ()


def prepare_arm(path, ee: str, obstacles=(), hold_others: bool = True) -> PreparedArm:
    """The arm of the MJCF at ``path`` ending at ``ee`` (a site or body), ready for the loop (see the module's
    description), with ``obstacles``: ``(kind, size, position, quaternion)`` each (and ``solid``, default True;
    a ghost registers no contacts), on mocap bodies named ``obstacle<k>`` (geoms of the same names)."""
    return with_obstacles(prepare_arm_spec(path, ee, hold_others), obstacles)


def with_pairs(arm: ArmSpec, add=(), drop=()) -> ArmSpec:
    """``arm`` with the geom pairs ``add`` (name pairs) added to its model as ``<pair>`` elements: MuJoCo collides
    them, and so the barriers take them too (:func:`~sim.mujoco_distance.scene_geoms`,
    :func:`~sim.mujoco_distance.self_pairs`), whatever the geoms' collision bits; and the pairs ``drop`` given no
    barrier row (MuJoCo still collides them, and a contact still counts): a pair that cannot come near, whose row
    would only cost time. A name that is not a geom of the model is refused."""
    add, drop = [tuple(map(str, p)) for p in add], [tuple(map(str, p)) for p in drop]
    if not add and not drop:
        return arm
    spec = arm.spec.copy()
    known = {g.name for g in spec.geoms if g.name}
    for what, pairs in (("add_pairs", add), ("drop_pairs", drop)):
        for pair in pairs:
            if len(pair) != 2 or pair[0] == pair[1]:
                raise InvalidParameterError(f"{what}: {list(pair)} is not a pair of two geom names")
            unknown = [name for name in pair if name not in known]
            if unknown:
                raise InvalidParameterError(f"{what}: no geom named {unknown[0]!r} in model {arm.path!r}")
    for a, b in add:
        spec.add_pair(geomname1=a, geomname2=b)
    notes = [*arm.notes, *(f"pair {a} - {b} added (add_pairs): MuJoCo collides it, the barriers take it"
                           for a, b in add),
             *(f"pair {a} - {b} given no barrier row (drop_pairs)" for a, b in drop)]
    return ArmSpec(spec, arm.path, arm.joints, arm.ee, arm.key_poses, notes, tuple(arm.drop_pairs) + tuple(drop))


def prepare_arm_spec(path, ee: str, hold_others: bool = True) -> ArmSpec:
    """:func:`prepare_arm` up to its obstacles: the servos, sensors, timestep, gravity compensation and collision
    bits of the arm of the MJCF at ``path`` ending at ``ee``."""
    spec = _spec_from_file(Path(path))
    model = _compile(spec, f"model {str(path)!r}")
    joints = [int(j) for j in MujocoRobot(model, ee).joints]  # the arm, base first (clear errors for a bad --ee)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
    if any(not n for n in names):
        raise ModelError("every joint of the arm needs a name (MjSpec finds them by name)")
    notes = []
    arm = set(names)
    arm_qpos = model.jnt_qposadr[joints]
    key_poses = {spec.keys[k].name: model.key_qpos[k][arm_qpos].copy() for k in range(model.nkey)}
    # Joints off the chain: removed, so that what they moved stays where the model puts it; actuators on them go
    # with them.
    others = [j for j in spec.joints if j.name not in arm]
    if others and hold_others:
        removed = {j.name for j in others}
        held = ", ".join(j.name or "(unnamed)" for j in others)
        for actuator in [a for a in spec.actuators if a.target in removed]:
            spec.delete(actuator)
        for joint in others:
            spec.delete(joint)
        notes.append(f"held where the model puts them (joints removed): {held}")
    for key in spec.keys:  # the keyframes keep the arm's angles; the rest is the new layout's reference pose
        key.qpos, key.qvel, key.act, key.ctrl, key.mpos, key.mquat = [], [], [], [], [], []
    model = _compile(spec, f"model {str(path)!r} with its other joints held")
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    # Servos: the model's, where each arm joint has one of each kind; else replaced.
    kinds = [joint_servos(model, j) for j in ids]
    if not all(len(p) == 1 and len(v) == 1 for p, v in kinds):
        least, most = _inertia_range(model, ids)
        omega = 2 * np.pi * SERVO_HZ
        replaced = [a for a in spec.actuators if a.target in arm]
        for actuator in replaced:
            spec.delete(actuator)
        for name, low, high in zip(names, least, most, strict=True):
            position = spec.add_actuator(name=f"{name}_position", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            position.set_to_position(kp=omega * omega * low)
            velocity = spec.add_actuator(name=f"{name}_velocity", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            velocity.set_to_velocity(kv=2 * omega * high)
        notes.append(f"servos added on the arm's {len(names)} joints (replacing {len(replaced)} of the model's "
                     f"actuators): kp = (2 pi {SERVO_HZ:g} Hz)^2 I_min, kv = 2 (2 pi {SERVO_HZ:g} Hz) I_max, I the "
                     "joint's inertia over its range")
    if int(spec.option.integrator) != int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        notes.append("integrator set to implicitfast (the velocity servos' damping is integrated implicitly)")
    timestep = float(spec.option.timestep)
    steps = CONTROL_STEP / timestep
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        spec.option.timestep = CONTROL_STEP
        notes.append(f"timestep {timestep:g} s does not divide the {CONTROL_STEP:g} s control step: set to "
                     f"{CONTROL_STEP:g} s")
    model = _compile(spec, f"model {str(path)!r} with servos")
    added = add_joint_sensors(spec, model, names)
    if added:
        model = _compile(spec, f"model {str(path)!r} with joint sensors")
        notes.append(f"{added} joint position and velocity sensors added (the loop measures the arm through them)")
    # Links register contacts with obstacles only.
    first = int(model.jnt_bodyid[ids[0]])
    moved = {b for b in range(1, model.nbody) if hangs_from(model, b, first)}  # what the arm's joints move
    compensated = 0
    for index, body in enumerate(spec.bodies):  # in the compiled model's order
        if index in moved:
            for geom in body.geoms:
                geom.conaffinity = int(geom.conaffinity) | OBSTACLE_BIT
            if body.gravcomp != 1.0:
                body.gravcomp = 1.0
                compensated += 1
    if compensated:
        notes.append(f"gravity compensated on {compensated} of the arm's bodies (gravcomp), as an arm's own "
                     "controller does: the servos carry the motion's torques only")
    return ArmSpec(spec, str(path), names, ee, key_poses, notes)


def with_obstacles(arm: ArmSpec, obstacles=()) -> PreparedArm:
    """The compiled arm of ``arm`` (left as it is) with ``obstacles`` (see :func:`prepare_arm`)."""
    spec, path, names, notes = arm.spec.copy(), arm.path, arm.joints, list(arm.notes)
    # a ghost (solid False; default True) registers no contact: distance only
    add_obstacles(spec, [(f"obstacle{k}", kind, size, position, quaternion, solid[0] if solid else True)
                         for k, (kind, size, position, quaternion, *solid) in enumerate(obstacles)])
    model = _compile(spec, f"model {str(path)!r} with obstacles")
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    home = arm.key_poses.get("home", model.qpos0[model.jnt_qposadr[ids]].copy())
    limited = model.jnt_limited[ids].astype(bool)
    outside = [names[i] for i in range(len(ids)) if limited[i]
               and not model.jnt_range[ids[i], 0] <= home[i] <= model.jnt_range[ids[i], 1]]
    if outside:
        raise InvalidParameterError(f"model {str(path)!r}: the start pose is outside the range of joint(s) "
                                    f"{', '.join(outside)}")
    return PreparedArm(model=model, joints=list(names), ee=arm.ee, home=home, notes=notes,
                       drop_pairs=tuple(arm.drop_pairs))
