"""Stress on any arm (``armsim stress --model ARM.xml --ee NAME``): random 3D episodes on the generic path.

Each episode (drawn from ``numpy.random.default_rng([seed, episode])``, so the same seed gives the same episodes)
has the portable tip circle (radius 0.05 to 0.12 m, through the start tip, tilted up to 45 degrees about the
out direction), and 1 to 3 obstacles:

- kind: sphere, capsule, cylinder, box or ellipsoid, of random size;
- orientation: random;
- spin: non-spheres spin at up to 1 rad/s about a random axis;
- path: a straight line at 0.02 to 0.1 m/s towards a random point within 0.15 m of the circle's centre, starting
  0.35 m before it, and pushed back until it starts at least ``d + 2 cm`` from the arm.

The controller (``--controller``, the reactive one by default) runs on MuJoCo's surface distances (``d`` = 5 cm).
Each finished episode is appended to ``episodes.csv``; ``summary.json`` has the counts.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from armsim.controller import make_solver
from armsim.controller.errors import ArmSimError
from armsim.controller.kernel_cache import source_hash
from armsim.controller.params import DEFAULT_ARM_CONTROLLER, generic_arm_params
from armsim.controller.predictive import HorizonSettings, Predictor
from armsim.sim import render  # its frame code loads on first use (render/__init__), when a video is written
from armsim.sim.generic_run import quaternion, run_physics
from armsim.sim.model import OBSTACLE_BIT, ArmSpec, prepare_arm, prepare_arm_spec, with_obstacles, with_pairs
from armsim.sim.mujoco_distance import MujocoGeomDistance, arm_query
from armsim.sim.mujoco_plan import MujocoLinearizer, arm_controller
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import (  # the sweep keeps the portable one
    CLEARANCE,
    facing_base,
    scene_pairs,
    tip_circle,
    video_traces,
)
from armsim.sim.scenario_file import build_path
from armsim.sim.scenarios import CirclePath, spun, waypoints_at_speed
from armsim.sim.stress.arm_reach import arm_reachability_proof
from armsim.sim.stress.certify import (
    PLANNER_CLEARANCE,
    PLANNER_SETTINGS,
    certification_figure,
    certification_summary,
    certify_sweep_rows,
)
from armsim.sim.stress.episodes import base_scenario, range_problems
from armsim.sim.stress.errors import StressError
from armsim.sim.stress.metrics import task_figures, task_summary
from armsim.sim.stress.routes import (
    ROUTE_MARGIN,
    ROUTE_STEP,
    TIMED_PACE,
    TIMED_TRIES,
    find_timed_route,
    held_route,
)
from armsim.sim.stress.store import csv_bool, read_rows
from armsim.sim.stress.sweep import Sweep, run_sweep

KINDS = ("sphere", "capsule", "cylinder", "box", "ellipsoid")
COLUMNS = ("episode", "seed", "avoidance", "n_obstacles", "kinds", "speeds", "collision", "contact_steps",
           "first_contact_time", "min_clearance", "max_tracking_error_after_1s", "joint_limit_violations",
           "max_servo_error", "wall_time", "certificate", "certificate_detail", "pre_contact_min_clearance",
           "pre_contact_limit_violations", "motions", "on_path_fraction", "rms_tracking_error",
           "scene_contact_steps", "min_scene_clearance", "self_contact_steps", "min_self_clearance")
#: The columns of earlier versions: before ``--certify`` came to arm sweeps, before the ``pre_contact_*`` columns,
#: before ``motions``, before the task figures, and before the scene's geoms were barriers (such sweeps still
#: resume; their rows leave the new columns empty); the scene's columns and the arm's own came together.
_OLD_COLUMNS = (COLUMNS[:-11], COLUMNS[:-9], COLUMNS[:-7], COLUMNS[:-6], COLUMNS[:-4])


#: An arm sweep's default obstacle count range and speed range [m/s] (``stress --model ... --obstacles/--speed``).
ARM_OBSTACLES, ARM_SPEED = (1, 3), (0.02, 0.1)


@dataclass(frozen=True)
class ArmEpisodeTask:
    """One episode to run (small and picklable: the episode is drawn again from it in the worker)."""

    seed: int
    index: int
    model: str
    ee: str
    solver: str
    qp_solver: str | None
    duration: float
    #: a scenario file's resolved text (``stress --scenario FILE.toml``): its start pose, path and controller
    #: parameters replace the drawn path and the defaults; the obstacles are drawn as without it.
    scenario: str = ""
    #: with the obstacle rows (False: the ``--baseline`` run of the same episode, tracking alone).
    avoidance: bool = True
    #: ``--controller`` (:data:`~controller.params.CONTROLLERS`; the arms' default
    #: :data:`~controller.params.DEFAULT_ARM_CONTROLLER`).
    controller: str = DEFAULT_ARM_CONTROLLER
    #: the obstacles' motion kinds drawn from (:data:`ARM_MOTIONS`); lines alone draw the episodes of the versions
    #: before circles and waypoints came to arm sweeps.
    motions: tuple[str, ...] = ("line",)
    #: ``--obstacles MIN MAX``: how many obstacles an episode draws (:data:`ARM_OBSTACLES` by default).
    count: tuple[int, int] = ARM_OBSTACLES
    #: ``--speed MIN MAX``: the obstacles' speed range [m/s] (:data:`ARM_SPEED` by default).
    speed: tuple[float, float] = ARM_SPEED
    #: ``--mode``: MuJoCo physics, or the ideal double integrator on the same scene (contacts still counted).
    mode: str = "physics"
    #: ``--table``: a table top under the workspace (:func:`add_table`), a static geom of the scene.
    table: bool = False

    @property
    def key(self) -> tuple[int, bool]:
        return self.index, self.avoidance


def _size(kind: str, rng) -> tuple[float, float, float]:
    if kind == "sphere":
        return (rng.uniform(0.03, 0.06), 0.0, 0.0)
    if kind == "capsule":
        return (rng.uniform(0.02, 0.04), rng.uniform(0.05, 0.15), 0.0)
    if kind == "cylinder":
        return (rng.uniform(0.03, 0.05), rng.uniform(0.03, 0.1), 0.0)
    return tuple(rng.uniform(0.02, 0.08, 3)) if kind == "box" else tuple(rng.uniform(0.03, 0.07, 3))


def draw_episode(seed: int, index: int, tip: np.ndarray, base: np.ndarray, motions=("line",),
                 count=ARM_OBSTACLES, speed=ARM_SPEED) -> dict:
    """The random episode ``index`` of ``seed`` for an arm whose start tip is ``tip`` and base ``base`` (3,), its
    obstacles' motions drawn from ``motions`` (:data:`ARM_MOTIONS`), their number from ``count`` (min, max) and
    their speeds from ``speed`` (min, max) [m/s]. Each obstacle passes a point within 0.15 m of
    the circle's centre: a line through it, a circle through it (radius 0.08 to 0.2 m, in a random plane), or a
    smooth path through it and two more such points (its top speed the drawn speed). The motions come from a
    stream of their own, so the shapes, sizes, speeds and spins are those of lines alone, which are the episodes of
    the versions before the other motions."""
    rng = np.random.default_rng([seed, index])
    other = np.random.default_rng([seed, index, 1])  # the motions' own stream
    speeds = tuple(float(v) for v in speed)
    out, across = facing_base(tip, base)
    tilt = rng.uniform(-np.pi / 4, np.pi / 4)
    up = np.cos(tilt) * np.array([0.0, 0.0, 1.0]) + np.sin(tilt) * out
    radius = rng.uniform(0.05, 0.12)
    centre = tip - radius * across
    obstacles = []
    for _ in range(int(rng.integers(count[0], count[1] + 1))):
        kind = str(rng.choice(KINDS))
        target = centre + rng.uniform(-0.15, 0.15, 3)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        speed = rng.uniform(*speeds)
        spin = np.zeros(3) if kind == "sphere" else rng.normal(size=3)
        if kind != "sphere":
            spin *= rng.uniform(0.0, 1.0) / np.linalg.norm(spin)
        obstacle = {"kind": kind, "size": _size(kind, rng), "start": target - 0.35 * direction,
                    "velocity": speed * direction, "orientation": quaternion(rng.normal(size=3)), "spin": spin,
                    "motion": "line" if tuple(motions) == ("line",) else str(other.choice(list(motions)))}
        if obstacle["motion"] == "circle":
            normal = other.normal(size=3)
            u = np.cross(normal, direction)
            u /= np.linalg.norm(u)
            v = np.cross(u, direction)
            r = other.uniform(0.08, 0.2)
            w = speed / r * other.choice([-1.0, 1.0])  # the target (angle pi) a quarter turn after the start
            obstacle["law"] = CirclePath(tuple(target + r * u), r, w, np.pi - np.sign(w) * np.pi / 2,
                                         (tuple(u), tuple(v)))
        elif obstacle["motion"] == "waypoints":
            points = [obstacle["start"], target] + [centre + other.uniform(-0.15, 0.15, 3) for _ in range(2)]
            chords = np.linalg.norm(np.diff(points, axis=0), axis=1)  # timed by chord length, then slowed
            obstacle["law"] = waypoints_at_speed(points, np.concatenate([[0.0], np.cumsum(chords / speed)]), speed)
        obstacles.append(obstacle)
    return {"start": tip, "radius": radius, "across": across, "up": up, "centre": centre, "obstacles": obstacles}


#: The motion kinds of arm sweeps' obstacles (``stress --model ... --motions``).
ARM_MOTIONS = ("line", "circle", "waypoints")


def _path(episode: dict):
    return tip_circle(episode["start"], episode["across"], episode["up"], episode["radius"])[0]


class ArmTrueFuture(Predictor):
    """The obstacles' true future on an arm episode, from their motion ``moving(t)``: only the certifier's planner
    may know it."""

    exact = True

    def __init__(self, moving):
        self.moving = moving

    def predict(self, t, pos, vel, acc, ahead):
        return np.array([self.moving(t + float(s))[0] for s in np.asarray(ahead)])


def run_arm_episode(task: ArmEpisodeTask) -> dict:
    """Run one episode; its row of :data:`COLUMNS`."""
    return _episode(task)[0]


@dataclass
class _Prepared:
    """One episode laid out, before it runs: its scene, the arm, start pose, drawn episode, base scenario file (or
    None), start state, and the obstacles' motion ``moving(t)`` and ``table(times)`` (run_physics's inputs)."""

    model: object
    robot: object
    home: np.ndarray
    episode: dict
    base_file: object
    state: object
    moving: object
    table: object
    drop_pairs: tuple = ()


#: ``--table``: the table top's half sizes [m] (along the base's direction to the tip, across it, thickness), and
#: how far under the start tip its top is [m] (the drawn tip circles reach at most 0.12 m below the start tip).
TABLE_SIZE, TABLE_DROP = (0.25, 0.35, 0.02), 0.22


def add_table(arm: ArmSpec, ee: str) -> ArmSpec:
    """``arm`` with a table top: a world box named ``table``, whose contype meets the links' (a scene geom every
    link keeps ``d`` from), its top :data:`TABLE_DROP` under the start tip, centred under the tip and turned to face
    the base. Where a link at the start pose is nearer it than ``d`` + 2 cm (as the obstacles start), it moves
    out from the base in 1 cm steps (by at most half its length, so that it stays under the tip), then down."""
    spec = arm.spec.copy()
    probe = with_obstacles(arm)
    robot = MujocoRobot(probe.model, ee)
    tip = robot.state(probe.home, np.zeros(robot.n)).tip()
    base = robot.data.xpos[int(probe.model.jnt_bodyid[robot.joints[0]])].copy()
    out, _ = facing_base(tip, base)
    turn = np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, np.array([0.0, 0.0, 1.0]), float(np.arctan2(out[1], out[0])))
    centre = np.array([tip[0], tip[1], tip[2] - TABLE_DROP - TABLE_SIZE[2]])
    table = spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_SIZE),
                                    pos=centre.tolist(), quat=turn.tolist(), contype=OBSTACLE_BIT, conaffinity=0,
                                    rgba=[0.55, 0.42, 0.3, 1.0])
    shifts = int(round(100 * TABLE_SIZE[0] / 2))
    for step in range(200):
        model = spec.compile()
        data = mujoco.MjData(model)
        data.qpos[robot.qpos] = probe.home
        mujoco.mj_kinematics(model, data)
        geom = model.geom("table").id
        if min(mujoco.mj_geomDistance(model, data, int(g), geom, 1.0, None)
               for g in robot.link_geoms) >= CLEARANCE + 0.02:
            break
        centre = centre + (0.01 * out if step < shifts else np.array([0.0, 0.0, -0.01]))
        table.pos = centre.tolist()
    return dataclasses.replace(arm, spec=spec, notes=[*arm.notes, f"a table top added, its top at z = "
                                                      f"{centre[2] + TABLE_SIZE[2]:.3f} m (--table)"])


@functools.lru_cache(maxsize=4)
def _arm_once(model: str, ee: str, table: bool = False, add_pairs=(), drop_pairs=()):
    """``(spec, arm, robot)``: the sweep's arm made ready once per worker process (:func:`~sim.model.
    prepare_arm_spec`, with a base scenario file's pairs :func:`~sim.model.with_pairs` and with ``table``
    :func:`add_table`), compiled without obstacles, and its robot; each episode adds its obstacles to a copy."""

    spec = with_pairs(prepare_arm_spec(model, ee), add_pairs, drop_pairs)
    if table:
        spec = add_table(spec, ee)
    arm = with_obstacles(spec)
    return spec, arm, MujocoRobot(arm.model, ee)


def _prepare(task: ArmEpisodeTask) -> _Prepared:
    """Lay episode ``task`` out on its arm (the scene with its obstacles, each pushed back to start clear)."""

    base_file = None
    if task.scenario:

        base_file = base_scenario(task.scenario)
    pairs = base_file.arm_pairs() if base_file is not None else ((), ())
    spec, probe, robot0 = _arm_once(task.model, task.ee, task.table, *pairs)
    home = probe.home
    if base_file is not None and "q0" in base_file.content["arm"]:
        home = np.asarray(base_file.content["arm"]["q0"], dtype=float)
    state = robot0.state(home, np.zeros(robot0.n))
    base = robot0.data.xpos[int(probe.model.jnt_bodyid[robot0.joints[0]])].copy()
    episode = draw_episode(task.seed, task.index, state.tip(), base, task.motions, task.count, task.speed)
    obstacles = episode["obstacles"]
    arm = with_obstacles(spec, [(o["kind"], o["size"], o["start"], o["orientation"]) for o in obstacles])
    model = arm.model
    robot = MujocoRobot(model, task.ee)
    # Every obstacle starts at least d + 2 cm from the arm: pushed back along its path until it does.
    data = mujoco.MjData(model)
    data.qpos[robot.qpos] = home
    fromto = np.zeros(6)
    for k, o in enumerate(obstacles):
        geom = model.geom(f"obstacle{k}").id
        body = int(model.body_mocapid[model.geom_bodyid[geom]])
        law = o.get("law")
        start, heading = (o["start"], o["velocity"]) if law is None else (x[0] for x in law.trajectory([0.0])[:2])
        step = heading / np.linalg.norm(heading) * 0.01
        o["shift"] = np.zeros(3)  # a circle or a smooth path is moved back whole
        for _ in range(100):
            data.mocap_pos[body] = o["start"] if law is None else start + o["shift"]
            data.mocap_quat[body] = o["orientation"]
            mujoco.mj_kinematics(model, data)
            gap = min(mujoco.mj_geomDistance(model, data, int(g), geom, 10.0, fromto) for g in robot.link_geoms)
            if gap >= CLEARANCE + 0.02:
                break
            if law is None:
                o["start"] = o["start"] - step
            else:
                o["shift"] = o["shift"] - step
    starts = np.array([o["start"] for o in obstacles])
    velocity = np.array([o["velocity"] for o in obstacles])
    spin = np.array([o["spin"] for o in obstacles])
    base_quats = [o["orientation"] for o in obstacles]
    laws = [o.get("law") for o in obstacles]

    def motion_table(times):  # (N, K, 3) positions, velocities, accelerations
        out = np.zeros((3, times.size, len(obstacles), 3))
        for k, (o, law) in enumerate(zip(obstacles, laws, strict=True)):
            if law is None:
                out[0, :, k], out[1, :, k] = starts[k] + times[:, None] * velocity[k], velocity[k]
            else:
                pos, vel, acc = law.trajectory(times)
                out[0, :, k], out[1, :, k], out[2, :, k] = pos + o["shift"], vel, acc
        return out[0], out[1], out[2]

    def moving(t):
        quats = np.zeros((len(obstacles), 4))
        for k in range(len(obstacles)):
            mujoco.mju_mulQuat(quats[k], quaternion(spin[k] * t), base_quats[k])
        pos, vel, acc = motion_table(np.array([float(t)]))
        return pos[0], vel[0], acc[0], quats, spin

    def table(times):  # moving(t) at every time, vectorised (run_physics's inputs)
        times = np.asarray(times, dtype=float)
        N = times.size
        return (*motion_table(times), spun(times, spin, np.array(base_quats, dtype=float)),
                np.broadcast_to(spin, (N,) + spin.shape).copy())

    if base_file is not None:  # the file's arm limits (its path and parameters are the run's: _episode)
        robot = MujocoRobot(model, task.ee, **base_file.robot_limits())
    return _Prepared(model, robot, home, episode, base_file, state, moving, table, arm.drop_pairs)


def _episode(task: ArmEpisodeTask, planner: dict | None = None):
    """Run one episode: ``(row, run)``, ``run`` what its video needs (model, robot, log, obstacle poses).
    ``planner``: run the certifier's offline planner instead, the predictive controller with these
    :class:`~controller.predictive.HorizonSettings` knowing the obstacles' true future, at a safety distance of
    :data:`~sim.stress.certify.PLANNER_CLEARANCE` (surface to surface: just clear of contact)."""
    import warnings

    prepared = _prepare(task)
    model, robot, home, episode, base_file = (prepared.model, prepared.robot, prepared.home, prepared.episode,
                                              prepared.base_file)
    state, moving, table = prepared.state, prepared.moving, prepared.table
    obstacles = episode["obstacles"]
    params, path = generic_arm_params(safety_distance=CLEARANCE, avoidance=task.avoidance), _path(episode)
    if base_file is not None:  # the file's parameters, its arm's limits and its path from this start pose

        params = base_file.params().replace(avoidance=task.avoidance)
        path = build_path(base_file.content["path"], state.tip())
    params = params.for_controller(task.controller)
    query = arm_query(robot, len(obstacles), drop=prepared.drop_pairs)
    extra = {}
    if planner is not None:

        params = params.replace(safety_distance=PLANNER_CLEARANCE, avoidance=True)
        extra = {"predictor": ArmTrueFuture(moving), "settings": HorizonSettings(**planner)}
    controller = arm_controller(task.controller, robot, params, make_solver(task.solver, params, task.qp_solver),
                                home, query, path, **extra)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_physics(controller, model, path, moving, task.duration, table=table, mode=task.mode)
    wall = time.perf_counter() - start
    error = np.linalg.norm(log.tip - log.tip_des, axis=1)
    scene = log.scene_contacts if log.scene_contacts is not None else np.zeros_like(log.contacts)
    own = log.self_contacts if log.self_contacts is not None else np.zeros_like(log.contacts)
    touched = np.flatnonzero(log.contacts + scene + own > 0)  # a collision: with an obstacle, the scene or itself
    outside = (log.q < robot.limits.lower) | (log.q > robot.limits.upper)
    before = slice(0, touched[0] if touched.size else log.t.size)  # up to the first contact, not after it
    row = {
        "episode": task.index, "seed": task.seed, "avoidance": task.avoidance, "n_obstacles": len(obstacles),
        "kinds": ";".join(o["kind"] for o in obstacles),
        "speeds": ";".join(f"{np.linalg.norm(o['velocity']):.4f}" for o in obstacles),
        "motions": ";".join(o["motion"] for o in obstacles),
        "collision": bool(touched.size), "contact_steps": int(touched.size),
        "first_contact_time": float(log.t[touched[0]]) if touched.size else "",
        "min_clearance": float(np.min(log.mj_distance)),
        "max_tracking_error_after_1s": float(error[log.t >= 1.0].max()) if (log.t >= 1.0).any() else "",
        "joint_limit_violations": int(np.count_nonzero(outside.any(axis=1))),
        "max_servo_error": float(log.servo_error.max()), "wall_time": round(wall, 3),
        "certificate": "", "certificate_detail": "",
        "pre_contact_min_clearance": float(np.min(log.mj_distance[before], initial=np.inf)),
        "pre_contact_limit_violations": int(np.count_nonzero(outside[before].any(axis=1))),
        **task_figures(error),
        "scene_contact_steps": int(np.count_nonzero(scene)) if log.scene_contacts is not None else "",
        "min_scene_clearance": float(np.min(log.scene_distance)) if log.scene_distance is not None else "",
        "self_contact_steps": int(np.count_nonzero(own)) if log.self_contacts is not None else "",
        "min_self_clearance": float(np.min(log.self_distance)) if log.self_distance is not None else "",
    }
    run = {"model": model, "robot": robot, "log": log, "table": table, "geoms": [model.geom(f"obstacle{k}").id
                                                                            for k in range(len(obstacles))],
           "drop_pairs": prepared.drop_pairs}
    return row, run


def arm_sweep(out, model: str, ee: str, episodes: int, seed: int = 0, workers: int | None = None,
              solver: str = "rnn", qp_solver: str | None = None, duration: float = 8.0, force: bool = False,
              progress: bool = True, scenario: str = "", baseline: bool = False, videos: int = 0,
              resume: bool = False, backend: str = "local", address: str | None = None,
              controller: str = DEFAULT_ARM_CONTROLLER, certify: bool = False, motions=("line",),
              obstacles=ARM_OBSTACLES, speed=ARM_SPEED, mode: str = "physics", table: bool = False) -> dict:
    """Run ``episodes`` random episodes on the arm of ``model`` ending at ``ee``, in parallel, into ``out``
    (:func:`~sim.stress.sweep.run_sweep`, as for the paper's arm); with ``baseline`` each also without the obstacle
    rows; then the ``videos`` lowest-clearance episodes with avoidance again, into ``videos/episode_<i>/video.mp4``.
    Every finished episode is on disk as it finishes; interrupted, the sweep keeps them and ``resume`` runs the rest
    (with the same options, ``stress.json``). ``backend``: ``local`` (a process pool) or ``ray`` (a Ray cluster at
    ``address``, or a local Ray). ``controller``: as ``--controller`` (:data:`~controller.params.CONTROLLERS`).
    ``certify``: give every episode with avoidance its class (:func:`certify_arm_rows`). ``motions``: the
    obstacles' motion kinds (:data:`ARM_MOTIONS`; the command line draws all three, and lines alone give the
    earlier versions' episodes). ``obstacles``, ``speed``: the (min, max) obstacle count and speed [m/s] episodes
    draw from. ``mode``: ``physics`` or ``kinematic`` (the ideal double integrator on the same scene; a
    certificate's witness is replayed in physics all the same). ``table``: a table top under the workspace
    (:func:`add_table`), which every link must keep ``d`` from too.

    Raises:
        StressInterruptedError: on Ctrl-C or SIGTERM, with the finished episodes kept.
    """
    sweep = ArmSweep.of(model, ee, episodes, seed, workers, solver, qp_solver, duration, scenario, baseline, videos,
                        backend, address, controller, certify, motions, obstacles, speed, mode, table)
    return run_sweep(out, sweep, resume=resume, force=force, progress=progress)


@dataclass
class ArmSweep(Sweep):
    """A sweep on any MJCF arm (:func:`arm_sweep`'s options)."""

    model: str
    ee: str
    episodes: int
    seed: int
    workers: int | None
    solver: str
    qp_solver: str | None
    duration: float
    scenario: str
    baseline: bool
    videos: int
    backend: str
    address: str | None
    controller: str
    certify: bool
    motions: tuple
    count: tuple
    speed: tuple
    mode: str
    table: bool = False

    label = "stress (any arm)"
    columns = COLUMNS
    run = staticmethod(run_arm_episode)

    def __post_init__(self):
        self.check()
        self.manifest()  # the arm's own options checked too

    @classmethod
    def of(cls, model, ee: str, episodes: int, seed: int = 0, workers: int | None = None, solver: str = "rnn",
           qp_solver: str | None = None, duration: float = 8.0, scenario: str = "", baseline: bool = False,
           videos: int = 0, backend: str = "local", address: str | None = None,
           controller: str = DEFAULT_ARM_CONTROLLER, certify: bool = False, motions=("line",),
           obstacles=ARM_OBSTACLES, speed=ARM_SPEED, mode: str = "physics", table: bool = False) -> ArmSweep:
        """The sweep of :func:`arm_sweep`'s options, checked: a bad option, model or end effector is refused in
        one line before anything is written."""

        model = str(Path(model).resolve())
        prepare_arm(model, ee)
        return cls(model, ee, episodes, seed, workers, solver, qp_solver, float(duration), scenario, baseline,
                   videos, backend, address, controller, certify, tuple(motions), tuple(int(v) for v in obstacles),
                   tuple(float(v) for v in speed), mode, bool(table))

    def task(self, episode: int, avoidance: bool = True) -> ArmEpisodeTask:
        return ArmEpisodeTask(self.seed, episode, self.model, self.ee, self.solver, self.qp_solver, self.duration,
                              self.scenario, avoidance, self.controller, self.motions, self.count, self.speed,
                              self.mode, self.table)

    def tasks(self) -> list[ArmEpisodeTask]:
        return [self.task(i, avoidance) for i in range(self.episodes)
                for avoidance in ((True, False) if self.baseline else (True,))]

    def manifest(self) -> dict:
        """Options at the values of the versions before they were recorded are left out, so that older sweeps
        still resume (but the obstacle ranges: :data:`_RANGE_KEYS_BEFORE`); the options are checked."""
        if not self.motions or set(self.motions) - set(ARM_MOTIONS):
            raise StressError(f"--motions {' '.join(self.motions)}: allowed: {', '.join(ARM_MOTIONS)}")
        problems = range_problems(self.count, self.speed)
        if problems:
            raise StressError("; ".join(problems))
        if self.mode not in ("physics", "kinematic"):
            raise StressError(f"--mode {self.mode!r}; allowed: physics, kinematic")
        manifest = {"model": self.model, "ee": self.ee, "seed": self.seed, "solver": self.solver,
                    "qp_solver": self.qp_solver, "duration": self.duration, "baseline": self.baseline,
                    "scenario": self.scenario}
        if self.controller != "reactive":
            manifest["controller"] = self.controller
        if self.motions != ("line",):
            manifest["motions"] = list(self.motions)
        manifest["obstacles"], manifest["speed"] = list(self.count), list(self.speed)
        if self.mode != "physics":
            manifest["mode"] = self.mode
        if self.table:
            manifest["table"] = True
        return manifest

    def recorded(self, manifest: dict) -> dict:
        return {**_RANGE_KEYS_BEFORE, **manifest}

    def read_rows(self, path: Path) -> list[dict]:
        """The rows with their types (:data:`_TYPES`; an earlier version's columns read as for the paper's arm)."""
        return [{k: _TYPES.get(k, str)(v) for k, v in row.items()} for row in read_rows(path, COLUMNS, _OLD_COLUMNS)]

    def certify_rows(self, rows, out, workers, progress):
        certify_arm_rows(rows, out, self.manifest(), workers, progress)
        return rows

    def report(self, rows, out, seconds, workers, ran, progress):

        safety_distance = CLEARANCE
        if self.scenario:

            base = base_scenario(self.scenario)
            safety_distance = base.params().safety_distance
        summary = {"model": self.model, "ee": self.ee, "episodes": self.episodes, "seed": self.seed,
                   "solver": self.solver, "controller": self.controller, "mode": self.mode,
                   "motions": list(self.motions), "obstacles": list(self.count), "speed": list(self.speed),
                   "duration": self.duration, "safety_distance": safety_distance,
                   **_counts([r for r in rows if r["avoidance"]])}
        if self.baseline:
            summary["without_avoidance"] = _counts([r for r in rows if not r["avoidance"]])
        summary["sweep_seconds"] = seconds
        certification = certification_summary(rows) if self.certify else None
        if certification:
            summary["certification"] = certification
            (out / "figures").mkdir(exist_ok=True)
            summary["certification_figure"] = str(Path(certification_figure(
                certification, out / "figures" / "certification.png")).relative_to(out))
        summary["episodes_run_now"] = ran
        if self.videos:
            summary["videos"] = _worst_videos(rows, self.videos, self.task, out / "videos", safety_distance,
                                              progress)
        if self.scenario:
            summary["base_scenario"] = base.record()
        return summary


def _worst_videos(rows: list[dict], videos: int, task_of, folder: Path, safety_distance: float,
                  progress: bool) -> list[dict]:
    """The ``videos`` lowest-clearance episodes with avoidance run again with video (``task_of(episode)``: its
    task), into ``folder/episode_<i>/video.mp4``."""
    from tqdm import tqdm

    worst = sorted((r for r in rows if r["avoidance"]), key=lambda r: (r["min_clearance"], r["episode"]))
    return [_episode_video(task_of(row["episode"]), folder, safety_distance)
            for row in tqdm(worst[:videos], unit="video", desc="videos", disable=not progress)]


def _maybe(kind):
    """A column that may be empty: ``kind`` of its text, or ``""``."""
    return lambda v: kind(v) if v else ""


#: How each column of episodes.csv reads back.
_TYPES = {"episode": int, "seed": int, "n_obstacles": int, "contact_steps": int, "joint_limit_violations": int,
          "pre_contact_min_clearance": _maybe(float), "pre_contact_limit_violations": _maybe(int),
          "min_clearance": float, "max_servo_error": float, "wall_time": float,
          "avoidance": csv_bool, "collision": csv_bool,
          "first_contact_time": _maybe(float), "max_tracking_error_after_1s": _maybe(float),
          "on_path_fraction": _maybe(float), "rms_tracking_error": _maybe(float),
          "scene_contact_steps": _maybe(int), "min_scene_clearance": _maybe(float),
          "self_contact_steps": _maybe(int), "min_self_clearance": _maybe(float)}


#: What the sweeps written before ``stress.json`` recorded the ranges drew (they resume as such).
_RANGE_KEYS_BEFORE = {"obstacles": list(ARM_OBSTACLES), "speed": list(ARM_SPEED)}


def _ranges(record: dict) -> dict:
    """The :class:`ArmEpisodeTask` ranges of a sweep's ``stress.json`` or a certificate's record."""
    return {"count": tuple(record.get("obstacles", ARM_OBSTACLES)), "speed": tuple(record.get("speed", ARM_SPEED))}


def _counts(rows: list[dict]) -> dict:
    collided = [r for r in rows if r["collision"]]
    return {"collisions": len(collided), "collision_episodes": [r["episode"] for r in collided],
            "task": task_summary(rows),
            "min_clearance": min(r["min_clearance"] for r in rows),
            "episodes_past_a_joint_limit": sum(r["joint_limit_violations"] > 0 for r in rows),
            "episodes_past_a_joint_limit_before_contact": sum(r["pre_contact_limit_violations"] != "" and
                                                              r["pre_contact_limit_violations"] > 0 for r in rows)}


def _episode_video(task: ArmEpisodeTask, folder: Path, safety_distance: float) -> dict:
    """Run ``task`` again and render it (3D, the obstacles' shells of ``d``) to ``folder/episode_<i>/video.mp4``."""

    row, run = _episode(task)
    log = run["log"]
    poses = run["table"](log.t)
    path = folder / f"episode_{task.index:05d}" / "video.mp4"
    render.render_arm_run(run["model"], run["robot"].qpos, log.t, log.q, poses[0], run["geoms"], safety_distance, path,
                          obstacle_quat=poses[3], tip=log.tip, tip_des=log.tip_des, clearance_log=log.min_distance,
                          scene_pairs=scene_pairs(run["robot"], len(run["geoms"]), run["drop_pairs"]))
    return {"episode": task.index, "min_clearance": row["min_clearance"], "video": str(path.relative_to(folder.parent))}


# ------------------------------------------------------------------------------------------- certification


def certify_arm_episode(task: ArmEpisodeTask, folder: str) -> dict:
    """The class of one arm episode by the offline planner: the predictive controller with the exact QP, knowing
    the obstacles' true future, tried with each of :data:`~sim.stress.certify.PLANNER_SETTINGS` until its physics
    run has zero contacts and keeps every joint in its range (``avoidable``; that run's log and settings go to
    ``folder``), else ``undetermined``; but first the arm's reachability bound
    (:func:`~sim.stress.arm_reach.arm_reachability_proof`): ``unavoidable`` where it proves that no motion within
    the limits escapes; and where every setting loses, a timed route (:func:`_timed_route`) followed by the same
    planner is tried last."""
    import dataclasses

    prepared = _prepare(task)
    obstacle_geoms = [prepared.model.geom(f"obstacle{k}").id for k in range(len(prepared.episode["obstacles"]))]
    query = arm_query(prepared.robot, len(obstacle_geoms), drop=prepared.drop_pairs)  # the pairs a run counts
    links = [int(g) for g in prepared.robot.link_geoms]
    proof = arm_reachability_proof(prepared.model, prepared.robot, prepared.home, prepared.table, task.duration,
                                   obstacle_geoms, scene=[(links[link], g) for link, g in query.scene],
                                   own=[(links[a], links[b]) for a, b in query.self_collision])
    if proof is not None:
        return {"episode": task.index, "certificate": "unavoidable", "certificate_detail": proof.text()}

    planner_task = dataclasses.replace(task, solver="qp", qp_solver=None, controller="predictive", avoidance=True)
    best = None
    for number, changes in enumerate((*PLANNER_SETTINGS, "route", "timed"), 1):
        what = f"planner try {number} ({json.dumps(changes, sort_keys=True)})"
        if changes in ("route", "timed"):  # every setting lost: a route, then legs and waits in time, followed
            if changes == "route":
                route, least = _route(prepared, task.duration)
                if route is None:
                    best = _noted(best, f"no route keeps {PLANNER_CLEARANCE + ROUTE_MARGIN:.3f} m (best "
                                        f"{least:.4f} m)")
                    continue
            else:
                route = _timed_route(prepared, task.duration)
                if route is None:
                    best = _noted(best, f"no timed route keeps clear in {TIMED_TRIES} legs")
                    break
            what = (f"{'timed ' if changes == 'timed' else ''}route witness (through {len(route.points) - 1} legs, "
                    f"{route.end:.2f} s)")
            changes = {"route": tuple(map(tuple, route.points.tolist())),
                       "route_durations": tuple(route.durations.tolist()), "band_weight": 0.0}
        row, run = _episode(planner_task, planner=changes)
        detail = (f"{what}: {row['contact_steps']} contact steps, min clearance {row['min_clearance']:.4f} m, "
                  f"{row['joint_limit_violations']} steps past a joint limit")
        if row["contact_steps"] == 0 and row["joint_limit_violations"] == 0:
            out = Path(folder)
            out.mkdir(parents=True, exist_ok=True)
            log = run["log"]
            np.savez_compressed(out / "log.npz", **log.arrays())
            (out / "certificate.json").write_text(json.dumps(
                {"class": "avoidable", "detail": detail, "settings": changes, "episode": task.index,
                 "seed": task.seed, "model": task.model, "ee": task.ee, "duration": task.duration,
                 "scenario": task.scenario, "motions": list(task.motions), "obstacles": list(task.count),
                 "speed": list(task.speed), "table": task.table, "row": row}, indent=1,
                default=str) + "\n")
            return {"episode": task.index, "certificate": "avoidable", "certificate_detail": detail}
        if best is None or row["contact_steps"] < best[0]:
            best = (row["contact_steps"], detail)
    return {"episode": task.index, "certificate": "undetermined", "certificate_detail": best[1]}


def _noted(best: tuple | None, note: str) -> tuple:
    """The best try so far ``(contact steps, detail)`` with ``note`` added to its detail (or ``note`` alone)."""
    return (best[0], f"{best[1]}; {note}") if best is not None else (float("inf"), note)


def _search_space(prepared: _Prepared, duration: float):
    """What the route searches on a laid-out arm episode search in: the plan's kinematics of the arm (MuJoCo's),
    its limits (a joint without a range turns within +-pi), the check times and the obstacles' true centres then
    (each held at its orientation at the start: the physics replay checks the rest)."""
    robot = prepared.robot
    query = MujocoGeomDistance(robot, [f"obstacle{k}" for k in range(len(prepared.episode["obstacles"]))])
    grid = np.arange(0.0, duration + 1e-9, ROUTE_STEP)
    centres, _, _, quats, _ = prepared.table(grid)
    query.orientation = np.ascontiguousarray(quats[0])
    limits = robot.limits
    lower, upper = np.maximum(limits.lower, -np.pi), np.minimum(limits.upper, np.pi)
    return MujocoLinearizer(robot, query), lower, upper, limits, grid, np.ascontiguousarray(centres)


def _route(prepared: _Prepared, duration: float):
    """:func:`~sim.stress.routes.held_route` on a laid-out arm episode, as the paper arm's route witness
    (:func:`~sim.stress.routes.find_route`): the clearest route from its start pose to a pose held to the end that
    keeps the planner's clearance and the route's margin (surface to surface) from the obstacles' true paths; None
    if none keeps it, with the best least distance found [m]."""
    kinematics, lower, upper, limits, grid, centres = _search_space(prepared, duration)
    return held_route(kinematics, lower, upper, limits.velocity, limits.acceleration, prepared.home, grid, centres,
                      PLANNER_CLEARANCE + ROUTE_MARGIN)


def _timed_route(prepared: _Prepared, duration: float):
    """:func:`~sim.stress.routes.find_timed_route` on a laid-out arm episode: from its start pose at rest, against
    the obstacles' true paths (:func:`_search_space`), keeping the planner's clearance and the route's margin
    (surface to surface), within the arm's limits."""
    kinematics, lower, upper, limits, grid, centres = _search_space(prepared, duration)
    return find_timed_route(kinematics, lower, upper, limits.velocity, limits.acceleration, prepared.home, grid,
                            centres, PLANNER_CLEARANCE + ROUTE_MARGIN, np.random.default_rng(0), pace=TIMED_PACE)


def certify_task(manifest: dict, episode: int) -> ArmEpisodeTask:
    """The certifier's task for ``episode`` of the arm sweep of ``manifest`` (its ``stress.json``): the episode as
    the sweep drew it, in the sweep's scene (its table too), for the exact QP."""
    return ArmEpisodeTask(manifest["seed"], episode, manifest["model"], manifest["ee"], "qp", None,
                          manifest["duration"], manifest["scenario"], motions=tuple(manifest.get("motions", ("line",))),
                          table=bool(manifest.get("table", False)), **_ranges(manifest))


def _certify_job(job) -> dict:
    return certify_arm_episode(*job)


def certify_arm_rows(rows: list[dict], folder: Path, manifest: dict, workers: int, progress: bool = True) -> None:
    """:func:`~sim.stress.certify.certify_sweep_rows` for an arm sweep (:func:`certify_arm_episode`), in place; the
    certificates are kept under a fingerprint of the code, the model and the sweep's options."""
    import hashlib

    digest = hashlib.sha256(source_hash().encode())
    digest.update(Path(manifest["model"]).read_bytes())
    digest.update(json.dumps(manifest, sort_keys=True).encode())

    def job(episode: int, out: str):
        return (certify_task(manifest, episode), out)

    certify_sweep_rows(rows, folder, digest.hexdigest()[:16], _certify_job, job, workers, "certify (any arm)",
                       progress)


# ---------------------------------------------------------------------------------------------- replay


def is_arm_certificate(folder) -> bool:
    """Whether ``folder`` holds an arm episode's planner certificate (``certificate.json`` naming the model)."""
    try:
        record = json.loads((Path(folder) / "certificate.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(record, dict) and {"model", "ee", "seed", "episode"} <= set(record)


def render_certificate(folder, video, fps: float = 30.0, size: tuple[int, int] = (640, 480)) -> dict:
    """``armsim render DIR --video FILE.mp4`` for an arm certificate's folder: the episode laid out again from its
    seed, index and model (the obstacles' motion), the witness's joints replayed from its ``log.npz``; the shells
    at the sweep's safety distance."""
    record = json.loads((Path(folder) / "certificate.json").read_text())
    try:
        with np.load(Path(folder) / "log.npz", allow_pickle=False) as data:
            t, q = data["t"], data["q"]
            traces = video_traces(data)
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ArmSimError(f"{str(folder)!r}: log.npz is missing or damaged ({type(exc).__name__})") from None
    task = ArmEpisodeTask(int(record["seed"]), int(record["episode"]), record["model"], record["ee"], "qp", None,
                          float(record.get("duration", t[-1])), record.get("scenario", ""),
                          motions=tuple(record.get("motions", ("line",))), table=bool(record.get("table", False)),
                          **_ranges(record))
    prepared = _prepare(task)
    if q.shape[1:] != (prepared.robot.n,):
        raise ArmSimError(f"{str(folder)!r}: the log has {q.shape[1]} joints, the model's arm {prepared.robot.n} "
                          "(the model file changed since the certificate)")
    centres, _, _, quats, _ = prepared.table(t)
    geoms = [prepared.model.geom(f"obstacle{k}").id for k in range(centres.shape[1])]
    return render.render_arm_run(prepared.model, prepared.robot.qpos, t, q, centres, geoms, CLEARANCE, video, fps,
                                 *size, obstacle_quat=quats, scene_pairs=scene_pairs(prepared.robot, len(geoms),
                                                                                     prepared.drop_pairs), **traces)
