"""Scenarios defined relative to an arm's start pose, so that they run on any arm (``--model ARM.xml --ee NAME``;
without them, on the seven-joint arm of ``models/seven_dof_arm``). :data:`PORTABLE` names them, and
docs/lab_notes/any_arm_archive.md describes each. Their landmarks are the start tip, the base (the first joint's
body), the middle joint ("elbow"), the horizontal direction ``out`` from the base to the tip and ``across`` it.
Moving obstacles are placed so that their path (or their whole turn) comes :data:`INTRUSION` inside ``d`` of the
start pose.

Distances are MuJoCo's, surface to surface, and ``d`` is a clearance between surfaces (:data:`CLEARANCE`).
:func:`simulate` runs a scenario, :func:`run_portable` writes its run folder, :func:`compare_runs` puts a run with
and one without avoidance into one video with a ghost arm.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from armsim.controller import make_solver
from armsim.controller.errors import ArmSimError, InvalidParameterError
from armsim.controller.params import CONTROLLERS, DEFAULT_ARM_CONTROLLER, generic_arm_params
from armsim.sim import render  # its frame code loads on first use (render/__init__), when a video is written
from armsim.sim.figures import arm_run_figure
from armsim.sim.generic_run import quaternion, run_physics
from armsim.sim.model import prepare_arm
from armsim.sim.mujoco_distance import arm_query
from armsim.sim.mujoco_plan import arm_controller
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.output import new_out_dir, save_run
from armsim.sim.run import check_run_memory
from armsim.sim.scenario_format import PORTABLE  # noqa: F401 - the portable scenarios' names, defined there
from armsim.sim.scenarios import CirclePath, LinearMotion, Obstacle, RunOptions, Scenario, controller_params
from armsim.sim.summary import drift_at_periods

RADIUS, PERIOD, SPHERE, SPEED, REACH = 0.1, 8.0, 0.05, 0.05, 0.4
TILT = np.radians(30.0)
#: The surface clearance the portable scenarios keep by default [m].
CLEARANCE = 0.05
#: How far inside ``d`` of the start pose a moving obstacle's path is placed [m].
INTRUSION = 0.02
#: Each scenario's obstacles as :func:`~sim.model.prepare_arm` takes them (placed by :func:`lay_out`).
SHAPES = {
    "tip-circle-static": [("sphere", (SPHERE, 0.0, 0.0))],
    "tip-circle-dynamic": [("sphere", (SPHERE, 0.0, 0.0))],
    "elbow-sphere": [("sphere", (SPHERE, 0.0, 0.0))],
    "crossing-sphere": [("sphere", (0.06, 0.0, 0.0))],
    "sweeping-bar": [("box", (0.03, 0.3, 0.03))],
    "spinning-capsule": [("capsule", (0.03, 0.2, 0.0))],
    "periodic-circle": [("sphere", (SPHERE, 0.0, 0.0))],
    "mixed-obstacles": [("sphere", (SPHERE, 0.0, 0.0)), ("box", (0.04, 0.04, 0.04)), ("capsule", (0.03, 0.15, 0.0))],
}
#: The arm the portable scenarios run on without ``--model/--ee``.
DEFAULT_ARM = (Path(__file__).resolve().parent.parent / "models" / "seven_dof_arm" / "scene.xml", "ee")
UNIT = (1.0, 0.0, 0.0, 0.0)


def obstacle_specs(name: str) -> list:
    """``(kind, size, position, quaternion)`` of scenario ``name``'s obstacles, out of the way until laid out."""
    if name not in SHAPES:
        raise InvalidParameterError(f"unknown portable scenario {name!r}; portable ones: {', '.join(PORTABLE)}")
    return [(kind, size, (0.0, 0.0, -10.0 - k), UNIT) for k, (kind, size) in enumerate(SHAPES[name])]


def file_obstacle_specs(content: dict) -> list:
    """The obstacles of a scenario file's resolved ``content`` as :func:`~sim.model.prepare_arm` takes them,
    out of the way until the run moves them."""
    return [(o["shape"], tuple(o["size"]) + (0.0,) * (3 - len(o["size"])), (0.0, 0.0, -10.0 - k),
             (1.0, 0.0, 0.0, 0.0), o["solid"]) for k, o in enumerate(content["obstacles"])]





def laid_obstacle(kind: str, size, start, velocity=None, orientation=UNIT, spin=(0.0, 0.0, 0.0), motion=None,
                  solid: bool = True, name: str = "obstacle") -> Obstacle:
    """An MJCF arm's :class:`~sim.scenarios.Obstacle`: ``kind`` of MuJoCo's ``size``, from ``start`` [m] along a
    line at ``velocity`` [m/s] (or by ``motion``), turning from ``orientation`` (w, x, y, z) at ``spin`` (3,)
    [rad/s, world frame]."""
    if motion is None:
        motion = LinearMotion(tuple(float(x) for x in start),
                              None if velocity is None else tuple(float(x) for x in velocity))
    return Obstacle(motion, float(size[0]), solid, name, kind, tuple(size), tuple(float(x) for x in orientation),
                    tuple(float(x) for x in spin))


def laid_out(name: str, path, obstacles, duration: float, period: float | None = PERIOD, description: str = "",
             q0=None, camera=None) -> Scenario:
    """A scenario on an MJCF arm (no link lengths; ``q0`` None: the arm's start pose)."""
    return Scenario(name, description, path, tuple(obstacles), None if q0 is None else tuple(q0), None,
                    float(duration), link_lengths=None, period=period, camera=dict(camera or {}))


def tip_circle(start, u, v, radius: float = RADIUS, period: float = PERIOD):
    """A tip circle of ``radius`` [m] through ``start``, in the plane of the unit vectors ``u`` (from the centre to
    ``start``) and ``v``, one turn per ``period`` [s]: ``(path, centre)``, ``path`` a
    :class:`~sim.scenarios.CirclePath` (``path(t) -> (r, dr, ddr)``)."""

    start, u, v = (np.asarray(x, dtype=float) for x in (start, u, v))
    centre = start - radius * u
    path = CirclePath(tuple(centre.tolist()), radius, 2 * np.pi / period, 0.0, (tuple(u.tolist()), tuple(v.tolist())))
    return path, centre


def facing_base(tip, base) -> tuple[np.ndarray, np.ndarray]:
    """``(out, across)``: the horizontal unit vector from ``base`` towards ``tip``, and the horizontal one across
    it (the circle's plane faces the base when it holds ``across`` and the vertical)."""
    out = np.asarray(tip, dtype=float) - np.asarray(base, dtype=float)
    out[2] = 0.0
    if np.linalg.norm(out) < 1e-6:
        raise InvalidParameterError("the start tip is straight above the base: no plane faces the base to draw "
                                    "the circle in; start from a pose that reaches out")
    out /= np.linalg.norm(out)
    return out, np.array([-out[1], out[0], 0.0])


class _Layout:
    """The start pose's landmarks (tip, base, the middle joint, the out/across/up directions) and MuJoCo's
    clearance of obstacle ``k`` placed anywhere, to lay a scenario out on any arm."""

    def __init__(self, model, robot, home):
        self.model, self.robot = model, robot
        self.data = data = mujoco.MjData(model)
        data.qpos[robot.qpos] = home
        mujoco.mj_kinematics(model, data)
        self.tip = robot.state(home, np.zeros(robot.n)).tip()
        self.base = data.xpos[int(model.jnt_bodyid[robot.joints[0]])].copy()
        self.middle = data.xpos[int(model.jnt_bodyid[robot.joints[robot.n // 2]])].copy()
        self.out, self.across = facing_base(self.tip, self.base)
        self.up = np.array([0.0, 0.0, 1.0])
        self._fromto = np.zeros(6)

    def gap(self, k: int, position, orientation=UNIT) -> float:
        """The smallest surface distance of the start pose's links to obstacle ``k`` at ``position``."""
        m, d = self.model, self.data
        geom = m.geom(f"obstacle{k}").id
        body = int(m.body_mocapid[m.geom_bodyid[geom]])
        d.mocap_pos[body], d.mocap_quat[body] = position, orientation
        mujoco.mj_kinematics(m, d)
        gap = min(mujoco.mj_geomDistance(m, d, int(g), geom, 10.0, self._fromto) for g in self.robot.link_geoms)
        d.mocap_pos[body] = (0.0, 0.0, -10.0 - k)
        return gap

    def first_clear(self, gap_of, sides, wanted: float, what: str):
        """The nearest of ``point + step * side`` (steps of 5 mm up to 1 m, over ``(point, side)`` of ``sides``)
        whose ``gap_of(position)`` is at least ``wanted`` [m]."""
        best = None
        for point, side in sides:
            for step in np.arange(0.0, 1.0, 0.005):
                if gap_of(point + step * side) >= wanted:
                    if best is None or step < best[0]:
                        best = (step, point + step * side)
                    break
        if best is None:
            raise InvalidParameterError(f"no place for the {what} within 1 m of the arm")
        return best[1]


def lay_out(name: str, model, robot, home, clearance: float = CLEARANCE) -> Scenario:
    """Scenario ``name`` on ``robot`` (a :class:`~sim.mujoco_robot.MujocoRobot` of ``model``, which has the
    obstacles of :func:`obstacle_specs` as ``obstacle<k>``) starting at ``home``."""
    if name not in PORTABLE:
        raise InvalidParameterError(f"unknown scenario {name!r} with --ee; portable ones: {', '.join(PORTABLE)}")
    at = _Layout(model, robot, home)
    kind, size = SHAPES[name][0]
    if name in ("tip-circle-static", "tip-circle-dynamic"):
        path, centre = tip_circle(at.tip, at.across, at.up)
        if name == "tip-circle-static":
            start = at.first_clear(lambda x: at.gap(0, x), [(at.middle, at.across), (at.middle, -at.across)],
                                   clearance + 0.03, "sphere beside the arm's middle")
            return laid_out(name, path, [laid_obstacle(kind, size, start)], PERIOD)
        start = centre + REACH * at.across
        if at.gap(0, start) < clearance + 0.03:
            raise InvalidParameterError("the crossing sphere's start is within d + 3 cm of the arm")
        return laid_out(name, path, [laid_obstacle(kind, size, start, -SPEED * at.across)], 2 * REACH / SPEED)
    # The tilted circle: in the plane of ``across`` and the vertical tilted 30 degrees towards the base.
    path, centre = tip_circle(at.tip, at.across, np.cos(TILT) * at.up - np.sin(TILT) * at.out)
    near = clearance - INTRUSION  # where tracking alone would take the arm: INTRUSION inside d
    forearm = 0.5 * (at.middle + at.tip)
    if name in ("elbow-sphere", "periodic-circle"):
        turns = 3 if name == "periodic-circle" else 1
        return laid_out(name, path, [_elbow_sphere(at, 0, kind, size, clearance)], turns * PERIOD)
    if name == "crossing-sphere":
        return laid_out(name, path, [_crossing(at, 0, kind, size, forearm, 0.3, 0.75, near)], 2 * 0.75 / 0.3)
    if name == "spinning-capsule":
        return laid_out(name, path, [_spinning(at, 0, kind, size, forearm, 1.0, near, (at.across, -at.across))],
                        PERIOD)
    if name == "mixed-obstacles":
        sphere = _elbow_sphere(at, 0, *SHAPES[name][0], clearance)
        side = np.sign((sphere.start - at.middle) @ at.across) * at.across  # the capsule on the other side
        plans = [sphere, _crossing(at, 1, *SHAPES[name][1], forearm, 0.1, 0.4, near),
                 _spinning(at, 2, *SHAPES[name][2], forearm, 0.5, near, (-side,))]
        return laid_out(name, path, plans, PERIOD)
    # sweeping-bar: a bar along ``across``, over the arm, sweeping from beyond the tip to the base at 0.1 m/s
    speed = 0.1
    bar = quaternion(np.arctan2(-at.across[0], at.across[1]) * at.up)  # the bar's long axis (y) onto across
    begin, end = at.tip + 0.2 * at.out, at.base - 0.1 * at.out
    begin, end = begin - (begin @ at.up) * at.up, end - (end @ at.up) * at.up  # heights from the search
    low = min(at.middle @ at.up, at.tip @ at.up)
    sweep = np.linspace(0.0, 1.0, 31)

    def lowest(x):  # the bar's smallest gap to the arm along the sweep at height x . up
        return min(at.gap(0, begin + s * (end - begin) + (x @ at.up) * at.up, bar) for s in sweep)

    height = at.first_clear(lowest, [(low * at.up, at.up)], near, "sweeping bar")
    start = begin + (height @ at.up) * at.up
    velocity = speed * (end - begin) / np.linalg.norm(end - begin)
    return laid_out(name, path, [laid_obstacle(kind, size, start, velocity, bar)],
                    float(np.linalg.norm(end - begin)) / speed)


def _elbow_sphere(at: _Layout, k: int, kind, size, clearance: float) -> Obstacle:
    """Obstacle ``k`` static beside the middle joint, ``d + 1 cm`` from the start pose."""
    start = at.first_clear(lambda x: at.gap(k, x), [(at.middle, at.across), (at.middle, -at.across)],
                           clearance + 0.01, "sphere near the elbow")
    return laid_obstacle(kind, size, start)


def _crossing(at: _Layout, k: int, kind, size, over, speed: float, reach: float, near: float) -> Obstacle:
    """Obstacle ``k`` crossing along ``across`` at ``speed`` [m/s] above ``over``, from ``reach`` [m] to one side
    to ``reach`` to the other, as low as keeps it ``near`` [m] from the start pose."""
    line = np.linspace(-reach, reach, 31)
    above = at.first_clear(lambda x: min(at.gap(k, x + s * at.across) for s in line), [(over, at.up)], near,
                           f"crossing {kind}")
    return laid_obstacle(kind, size, above + reach * at.across, -speed * at.across)


def _spinning(at: _Layout, k: int, kind, size, beside, rate: float, near: float, sides) -> Obstacle:
    """Obstacle ``k`` lying along ``out`` beside ``beside``, turning about the vertical at ``rate`` [rad/s], as
    near as keeps it ``near`` [m] from the start pose over a whole turn."""
    spin = rate * at.up
    lying = quaternion(np.pi / 2 * np.cross(at.up, at.out))  # the capsule's z onto ``out``
    turns = [quaternion(spin * t) for t in np.linspace(0.0, 2 * np.pi / rate, 25)]

    def swept(x):  # the smallest gap over a whole turn
        q = np.zeros(4)
        gaps = []
        for turn in turns:
            mujoco.mju_mulQuat(q, turn, lying)
            gaps.append(at.gap(k, x, q.copy()))
        return min(gaps)

    start = at.first_clear(swept, [(beside, side) for side in sides], near, f"spinning {kind}")
    return laid_obstacle(kind, size, start, np.zeros(3), lying, spin)


@dataclass
class ArmRun:
    """One run of a portable scenario: the prepared arm, its robot, the laid-out scenario, the obstacle geoms'
    names, the log's arrays (as ``log.npz`` holds them) and the summary."""

    arm: object
    robot: object
    scenario: Scenario
    names: list
    arrays: dict
    summary: dict

    @property
    def log(self) -> dict:
        """The log's arrays (as :func:`~sim.output.save_run` takes a run's)."""
        return self.arrays


def simulate(name: str, model_path, ee: str, solver: str = "rnn", qp_solver: str | None = None,
             mode: str = "physics", avoidance: bool = True, duration: float | None = None,
             controller: str = DEFAULT_ARM_CONTROLLER, objective: str = "bicriteria", d1: float | None = None,
             solver_object=None, solid: bool | None = None, progress: bool = False) -> ArmRun:
    """Lay ``name`` out on the arm of ``model_path`` ending at ``ee`` and run it (nothing is written).
    ``solver_object``: a :class:`~controller.solvers.Solver` to run in place of the one ``solver`` names (a
    diagnostic's variant of it: ``scripts/network_lag.py``); the summary still names ``solver``. ``solid``: every
    obstacle solid (True, the scenarios' own) or a ghost (False: distance only, no contact), as ``--obstacles``.
    ``progress``: a progress bar on stderr."""

    if name not in PORTABLE:
        raise InvalidParameterError(f"unknown scenario {name!r} with --ee; portable ones: {', '.join(PORTABLE)}")
    check_generic_controller(controller)
    solid = True if solid is None else bool(solid)
    arm = prepare_arm(model_path, ee, [(*spec, solid) for spec in obstacle_specs(name)])
    robot = MujocoRobot(arm.model, ee)
    scenario = lay_out(name, arm.model, robot, arm.home)
    scenario = scenario.with_changes(obstacles=tuple(dataclasses.replace(o, solid=solid) for o in scenario.obstacles))
    options = RunOptions(mode=mode, controller=controller, avoidance=avoidance, objective=objective, d1=d1,
                         solver=solver, **({"qp_solver": qp_solver} if qp_solver else {}))
    params = controller_params(options, base=generic_arm_params(safety_distance=CLEARANCE))
    return run_arm(arm, robot, scenario, options, params, model_path, duration, solver_object, progress)


def check_generic_controller(controller: str) -> None:
    """Refuse a controller the generic path does not have."""

    if controller not in CONTROLLERS:
        raise InvalidParameterError(f"--controller {controller} with --ee: allowed: {', '.join(CONTROLLERS)}")


def run_arm(arm, robot, scenario: Scenario, options, params, model_path, duration: float | None = None,
            solver_object=None, progress: bool = False) -> ArmRun:
    """Run ``scenario`` (laid out on ``robot``, the arm of ``arm``, a :class:`~sim.model.PreparedArm`) with the
    run ``options`` (:class:`~sim.scenarios.RunOptions`) and controller ``params``; nothing is written.
    ``solver_object``: see :func:`simulate`."""

    names = [f"obstacle{k}" for k in range(len(scenario.obstacles))]
    home = arm.home if scenario.q0 is None else np.asarray(scenario.q0, dtype=float)
    solver = make_solver(options.solver, params, options.qp_solver) if solver_object is None else solver_object
    query = arm_query(robot, len(names), drop=arm.drop_pairs)
    generic = arm_controller(options.controller, robot, params, solver, home, query, scenario.path)
    length = scenario.duration if duration is None else float(duration)
    check_run_memory(length, params.dt, robot.n, len(robot.link_geoms), len(names))
    mode, avoidance = options.mode, params.avoidance
    # The MuJoCo plant in either mode (a kinematic run's contacts and MuJoCo distances measured too).
    log = run_physics(generic, arm.model, scenario.path, scenario.poses, length, table=scenario.timeline,
                      mode=mode, progress=scenario.name if progress else None)
    compile_time, wall = log.first_step_seconds, log.wall_seconds
    error = np.linalg.norm(log.tip - log.tip_des, axis=1)
    after = log.t >= 1.0
    outside = (log.q < robot.limits.lower) | (log.q > robot.limits.upper)
    arrays = log.arrays()
    poses = scenario.timeline(log.t)
    arrays["obstacle_pos"] = poses[0].reshape(log.t.size, -1, 3)  # (N, K, 3)
    arrays["obstacle_quat"] = poses[3].reshape(log.t.size, -1, 4)  # (N, K, 4)
    drift = drift_at_periods(log.t, log.q, scenario.period)
    summary = {
        "scenario": scenario.name, "description": scenario.description or PORTABLE.get(scenario.name, ""),
        "model": str(Path(model_path).resolve()), "ee": arm.ee,
        "joints": arm.joints, "model_changes": arm.notes, "mode": mode, "solver": options.solver,
        "controller": options.controller, "objective": options.objective, "d1": params.d1,
        "avoidance": avoidance, "duration": length, "safety_distance": params.safety_distance,
        "params": dataclasses.asdict(params), "distance": "surface to surface (mj_geomDistance)",
        # the controller's nearest pair; without avoidance MuJoCo's least distance over every pair
        "min_distance": float(np.min(log.min_distance if avoidance else log.mj_distance)) if names else None,
        "contact_steps": int(np.count_nonzero(log.contacts)),
        **(_scene_summary(robot.model, query, log) if query.scene_geoms else {}),
        **({"scene_geoms_left_out": query.scene_left_out} if query.scene_left_out else {}),
        **({"self_pairs": len(query.self_collision), "self_contact_steps": int(np.count_nonzero(log.self_contacts)),
            "min_self_distance": float(np.min(log.self_distance))} if query.self_collision else {}),
        "max_tracking_error_after_1s": float(error[after].max()) if after.any() else None,
        "joint_limit_violations": int(np.count_nonzero(outside.any(axis=1))),
        "max_servo_error": float(log.servo_error.max()) if mode == "physics" else None,
        "reference_clamp_steps": int(np.count_nonzero(log.reference_clamped)) if mode == "physics" else None,
        # over the steps whose nearest pair is within the detection distance: beyond it the broadphase may leave the
        # pairs out, their distance then a lower bound (MujocoGeomDistance)
        "max_distance_disagreement": (float(np.max(np.abs(log.mj_distance - log.min_distance)[
            log.min_distance < query.detection], initial=0.0)) if avoidance and names else None),
        "solver_status": {s: log.status.count(s) for s in sorted(set(log.status))},
        **({"controller_diagnostics": generic.diagnostics()} if hasattr(generic, "diagnostics") else {}),
        "wall_time": wall, "real_time_factor": length / wall, "compile_time": compile_time,
        "sphere_start": scenario.obstacles[0].start.tolist() if scenario.obstacles else None,
        "sphere_velocity": scenario.obstacles[0].velocity.tolist() if scenario.obstacles else None,
        "obstacles": [{"kind": p.kind, "size": list(p.size), "start": p.start.tolist(),
                       "velocity": np.asarray(p.velocity).tolist(), "spin": np.asarray(p.spin).tolist(),
                       "orientation": np.asarray(p.orientation).tolist(), "solid": p.solid, "name": p.name}
                      for p in scenario.obstacles],
        "period": scenario.period,
        # the paper arm's drift figures (sim.summary), and their largest joints alone as before
        "drift_at_periods": drift,
        "joint_drift": [p["drift"] for p in drift],
        "joint_lower": [float(x) if np.isfinite(x) else None for x in robot.limits.lower],
        "joint_upper": [float(x) if np.isfinite(x) else None for x in robot.limits.upper],
    }
    return ArmRun(arm, robot, scenario, names, arrays, summary)


def _scene_summary(model, query, log) -> dict:
    """What a run counts of its scene (the static geoms that are barriers too): the geoms, the steps with a link
    touching one, and the least distance to them [m]."""
    return {"scene_geoms": [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
                            for g in query.scene_geoms],
            "scene_contact_steps": int(np.count_nonzero(log.scene_contacts)),
            "min_scene_distance": float(np.min(log.scene_distance))}


def run_portable(name: str, model_path, ee: str, out, solver: str = "rnn", qp_solver: str | None = None,
                 mode: str = "physics", avoidance: bool = True, duration: float | None = None,
                 force: bool = False, progress: bool = False, video=None, fps: float = 30.0,
                 size: tuple[int, int] = (640, 480), controller: str = DEFAULT_ARM_CONTROLLER,
                 objective: str = "bicriteria",
                 d1: float | None = None, figure: bool = True, solid: bool | None = None) -> dict:
    """``armsim run NAME --model ARM.xml --ee EE``: lay ``name`` out on the arm, run it, write ``log.npz``,
    ``summary.json`` and ``figure.png`` (:func:`~sim.figures.arm_run_figure`) to ``out`` (and with ``video`` an
    MP4 there, rendered after the run); returns the summary."""
    return write_arm_run(lambda: simulate(name, model_path, ee, solver, qp_solver, mode, avoidance, duration,
                                          controller, objective, d1, solid=solid, progress=progress),
                         out, force=force, video=video, fps=fps, size=size, figure=figure, progress=progress)


def simulate_file(scenario_file, avoidance: bool | None = None, progress: bool = False) -> ArmRun:
    """Run a checked scenario file's MJCF arm (``avoidance``: override the file's); nothing is written."""
    import dataclasses

    arm, robot, scenario, options, params = scenario_file.arm_run()
    if avoidance is not None:
        options = dataclasses.replace(options, avoidance=avoidance)
        params = params.replace(avoidance=avoidance)
    run = run_arm(arm, robot, scenario, options, params, scenario_file.content["arm"]["model"], progress=progress)
    run.summary["scenario_file"] = scenario_file.record()
    return run


def write_arm_run(simulate_run, out, force: bool = False, video=None, fps: float = 30.0,
                  size: tuple[int, int] = (640, 480), figure: bool = True, scenario_file=None,
                  progress: bool = False) -> dict:
    """Write the run folder of ``simulate_run()`` (an :class:`ArmRun`): ``log.npz``, ``summary.json``,
    ``figure.png``, with ``scenario_file`` its ``scenario.toml``, and with ``video`` the MP4 (after the run;
    ``progress``: its progress bar)."""

    with new_out_dir(out, force=force) as folder:
        run = simulate_run()
        save_arm_run(run, folder, None if scenario_file is None else scenario_file.text, figure)
    if video:
        run.summary["video"] = _render(run, video, fps, size, progress=progress)
    return run.summary


def save_arm_run(run: ArmRun, folder: Path, scenario_text: str | None = None, figure: bool = True) -> None:
    """An arm run's folder: ``log.npz``, ``summary.json`` (:func:`~sim.output.save_run`), with ``scenario_text`` its
    ``scenario.toml``, and ``figure.png`` (:func:`~sim.figures.arm_run_figure`)."""

    save_run(run, folder, scenario_text)
    if figure:

        arm_run_figure(run.arrays, run.summary, folder / "figure.png")


def _render(run: ArmRun, video, fps: float, size, ghost: ArmRun | None = None, progress: bool = False) -> dict:

    model = run.arm.model
    return render.render_arm_run(model, run.robot.qpos, run.arrays["t"], run.arrays["q"], run.arrays["obstacle_pos"],
                                 [model.geom(n).id for n in run.names], run.summary["safety_distance"], video, fps,
                                 *size, camera=run.scenario.camera, obstacle_quat=run.arrays["obstacle_quat"],
                                 ghost_q=None if ghost is None else ghost.arrays["q"], arm_geoms=run.robot.link_geoms,
                                 progress=progress, scene_pairs=scene_pairs(run.robot, len(run.names),
                                                                            run.arm.drop_pairs),
                                 **video_traces(run.arrays))


def video_traces(log) -> dict:
    """The traced and desired tip paths and the clearance a 3D video draws, from a run's log (where it has them)."""
    return {name: log[key] for name, key in (("tip", "tip"), ("tip_des", "tip_des"), ("clearance_log", "min_distance"))
            if key in log}


def compare_runs(real: ArmRun, shadow: ArmRun, video, fps: float = 30.0, size=(640, 480)) -> tuple[dict, dict, Path]:
    """``armsim compare`` on an MJCF arm: the video of two runs of one scenario, with and without avoidance (a
    translucent ghost arm), and their figure (:func:`~sim.figures.arm_run_figure`, the run without avoidance
    dashed) beside it as ``FILE.png``. Returns both summaries and the figure's path."""

    t, gap = shadow.arrays["t"], shadow.arrays["mj_distance"]  # MuJoCo's least distance: it has no rows
    figure = Path(video).with_suffix(".png")
    arm_run_figure(real.arrays, real.summary, figure, baseline={**shadow.arrays, "clearance": gap,
                                                                  "clearance_t": t})
    real.summary["video"] = _render(real, video, fps, size, ghost=shadow)
    return real.summary, shadow.summary, figure


def is_portable_run(run_dir) -> bool:
    """Whether ``run_dir`` holds a run of :func:`run_portable` (its summary names an end effector)."""
    try:
        summary = json.loads((Path(run_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and "ee" in summary and "scenario" in summary


def render_portable(run_dir, video, fps: float = 30.0, size: tuple[int, int] = (640, 480)) -> dict:
    """``armsim render DIR --video FILE.mp4`` for a run folder of :func:`run_portable`: its arm prepared again
    from the model the summary names, its log replayed."""

    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    try:
        with np.load(Path(run_dir) / "log.npz", allow_pickle=False) as data:
            log = {k: data[k] for k in ("t", "q", "obstacle_pos")}
            log.update({k: data[k] for k in ("tip", "tip_des", "min_distance") if k in data})
            quat = data["obstacle_quat"] if "obstacle_quat" in data else None
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ArmSimError(f"{str(run_dir)!r}: log.npz is missing, damaged or not a portable run's "
                          f"({type(exc).__name__})") from None
    if "scenario_file" in summary:  # a scenario file's run: its obstacles as the file gave them
        content = summary["scenario_file"]["content"]
        specs, camera = file_obstacle_specs(content), content.get("camera", {})
    else:  # a portable scenario, its obstacles solid or ghosts as the run had them
        specs = [(*spec, o.get("solid", True)) for spec, o in zip(obstacle_specs(summary["scenario"]),
                                                                  summary["obstacles"], strict=True)]
        camera = {}
    arm = prepare_arm(summary["model"], summary["ee"], specs)
    robot = MujocoRobot(arm.model, summary["ee"])
    if log["q"].shape[1:] != (robot.n,):
        raise ArmSimError(f"{str(run_dir)!r}: the log has {log['q'].shape[1]} joints, the model's arm {robot.n} "
                          "(the model file changed since the run)")
    geoms = [arm.model.geom(f"obstacle{k}").id for k in range(log["obstacle_pos"].shape[1])]
    return render.render_arm_run(arm.model, robot.qpos, log["t"], log["q"], log["obstacle_pos"], geoms,
                                 summary["safety_distance"], video, fps, *size, obstacle_quat=quat, camera=camera,
                                 scene_pairs=scene_pairs(robot, len(geoms)), **video_traces(log))


def scene_pairs(robot, n_obstacles: int, drop=()) -> list[tuple[int, int]]:
    """The (link geom, scene geom) ids of the barrier pairs with the scene of ``robot`` (:func:`~sim.
    mujoco_distance.arm_query`'s), which a video draws the shells of."""
    query = arm_query(robot, n_obstacles, self_collision=False, drop=drop)
    return [(int(robot.link_geoms[link]), int(geom)) for link, geom in query.scene]
