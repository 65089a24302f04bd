"""Scenarios defined relative to an arm's start pose, so that they run on any arm (``--model ARM.xml --ee NAME``):

- ``tip-circle-static``: a tip circle of 0.1 m radius through the start tip position, in the vertical plane facing
  the base (one turn in 8 s), and a sphere of 0.05 m radius beside the arm's middle joint, ``d + 3 cm`` from the
  arm;
- ``tip-circle-dynamic``: the same circle (two turns), and the sphere crossing it along the circle's plane at
  0.05 m/s, from 0.4 m to one side of the circle's centre to 0.4 m to the other.

Distances are MuJoCo's, surface to surface, and ``d`` is a clearance between surfaces (:data:`CLEARANCE`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from armsim.controller.errors import InvalidParameterError

PORTABLE = {
    "tip-circle-static": "0.1 m tip circle through the start tip, a static sphere beside the arm's middle",
    "tip-circle-dynamic": "the same circle, a sphere crossing it at 0.05 m/s",
}
RADIUS, PERIOD, SPHERE, SPEED, REACH = 0.1, 8.0, 0.05, 0.05, 0.4
#: The surface clearance the portable scenarios keep by default [m].
CLEARANCE = 0.05
#: The sphere, as :func:`~sim.arm_model.prepare_arm` takes it; :func:`lay_out` moves it.
SPHERE_OBSTACLE = ("sphere", (SPHERE, 0.0, 0.0), (0.0, 0.0, -10.0), (1.0, 0.0, 0.0, 0.0))


@dataclass
class Portable:
    """A portable scenario laid out on one arm: the tip path, the sphere's motion, the duration [s]."""

    name: str
    path: object
    sphere_start: np.ndarray
    sphere_velocity: np.ndarray
    duration: float

    def obstacles(self, t: float):
        centre = self.sphere_start + t * self.sphere_velocity
        return centre[None], self.sphere_velocity[None], np.zeros((1, 3))


def tip_circle(start, u, v, radius: float = RADIUS, period: float = PERIOD):
    """A tip circle of ``radius`` [m] through ``start``, in the plane of the unit vectors ``u`` (from the centre to
    ``start``) and ``v``, one turn per ``period`` [s]: ``(path, centre)`` with ``path(t) -> (r, dr, ddr)``."""
    start, u, v = (np.asarray(x, dtype=float) for x in (start, u, v))
    centre = start - radius * u
    w = 2 * np.pi / period

    def path(t):
        c, s = np.cos(w * t), np.sin(w * t)
        return (centre + radius * (c * u + s * v), radius * w * (-s * u + c * v),
                -radius * w * w * (c * u + s * v))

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


def lay_out(name: str, model, robot, home, clearance: float = CLEARANCE) -> Portable:
    """Scenario ``name`` on ``robot`` (a :class:`~sim.mujoco_robot.MujocoRobot` of ``model``, which has the
    sphere :data:`SPHERE_OBSTACLE` as ``obstacle0``) starting at ``home``."""
    if name not in PORTABLE:
        raise InvalidParameterError(f"unknown scenario {name!r} with --ee; portable ones: {', '.join(PORTABLE)}")
    data = mujoco.MjData(model)
    data.qpos[robot.qpos] = home
    mujoco.mj_kinematics(model, data)
    tip = robot.state(home, np.zeros(robot.n)).tip()
    base = data.xpos[int(model.jnt_bodyid[robot.joints[0]])].copy()
    _, across = facing_base(tip, base)
    path, centre = tip_circle(tip, across, np.array([0.0, 0.0, 1.0]))
    obstacle = model.geom("obstacle0").id
    body = int(model.body_mocapid[model.geom_bodyid[obstacle]])
    fromto = np.zeros(6)

    def gap(position) -> float:
        data.mocap_pos[body] = position
        mujoco.mj_kinematics(model, data)
        return min(mujoco.mj_geomDistance(model, data, int(g), obstacle, 10.0, fromto) for g in robot.link_geoms)

    if name == "tip-circle-static":
        middle = data.xpos[int(model.jnt_bodyid[robot.joints[robot.n // 2]])].copy()
        best = None
        for side in (across, -across):
            for step in np.arange(0.0, 1.0, 0.005):
                if gap(middle + step * side) >= clearance + 0.03:
                    if best is None or step < best[0]:
                        best = (step, middle + step * side)
                    break
        if best is None:
            raise InvalidParameterError("no place beside the arm's middle for the sphere within 1 m")
        return Portable(name, path, best[1], np.zeros(3), PERIOD)
    start = centre + REACH * across
    if gap(start) < clearance + 0.03:
        raise InvalidParameterError("the crossing sphere's start is within d + 3 cm of the arm")
    return Portable(name, path, start, -SPEED * across, 2 * REACH / SPEED)


def run_portable(name: str, model_path, ee: str, out, solver: str = "rnn", qp_solver: str | None = None,
                 mode: str = "physics", avoidance: bool = True, duration: float | None = None,
                 force: bool = False, progress: bool = False, video=None, fps: float = 30.0,
                 size: tuple[int, int] = (640, 480), controller: str = "reactive", objective: str = "bicriteria",
                 d1: float | None = None) -> dict:
    """``armsim run NAME --model ARM.xml --ee EE``: lay ``name`` out on the arm, run it, write ``log.npz`` and
    ``summary.json`` to ``out`` (and with ``video`` an MP4 there, rendered after the run); returns the
    summary."""
    import time

    from armsim.controller import Params, make_solver
    from armsim.controller.generic import GenericController
    from armsim.sim.arm_model import prepare_arm
    from armsim.sim.generic_run import run_kinematic, run_physics
    from armsim.sim.mujoco_distance import MujocoGeomDistance
    from armsim.sim.mujoco_robot import MujocoRobot
    from armsim.sim.output import new_out_dir

    arm = prepare_arm(model_path, ee, [SPHERE_OBSTACLE])
    robot = MujocoRobot(arm.model, ee)
    scenario = lay_out(name, arm.model, robot, arm.home)
    from armsim.sim.run import controller_params
    from armsim.sim.scenarios import RunOptions

    if controller not in ("paper", "reactive"):
        raise InvalidParameterError(f"--controller {controller} with --ee: the generic path has the paper's and the "
                                    "reactive controller only")
    params = controller_params(RunOptions(controller=controller, avoidance=avoidance, objective=objective, d1=d1),
                               base=Params(safety_distance=CLEARANCE))
    generic = GenericController(robot, params, make_solver(solver, params, qp_solver), arm.home,
                                MujocoGeomDistance(robot, ["obstacle0"]))
    length = scenario.duration if duration is None else float(duration)
    with new_out_dir(out, force=force) as folder:
        start = time.perf_counter()
        if mode == "physics":
            log = run_physics(generic, arm.model, scenario.path, scenario.obstacles, length)
        else:
            log = run_kinematic(generic, scenario.path, scenario.obstacles, length)
        wall = time.perf_counter() - start
        error = np.linalg.norm(log.tip - log.tip_des, axis=1)
        after = log.t >= 1.0
        outside = (log.q < robot.limits.lower) | (log.q > robot.limits.upper)
        arrays = {k: np.asarray(v) for k, v in vars(log).items() if v is not None and k != "status"}
        arrays["obstacle_pos"] = np.array([scenario.obstacles(t)[0] for t in log.t])  # (N, 1, 3)
        np.savez_compressed(folder / "log.npz", **arrays)
        summary = {
            "scenario": name, "description": PORTABLE[name], "model": str(Path(model_path).resolve()), "ee": ee,
            "joints": arm.joints, "model_changes": arm.notes, "mode": mode, "solver": solver,
            "controller": controller, "objective": objective, "d1": params.d1,
            "avoidance": avoidance, "duration": length, "safety_distance": CLEARANCE,
            "distance": "surface to surface (mj_geomDistance)",
            "min_distance": float(np.min(log.min_distance)) if avoidance else None,
            "contact_steps": int(np.count_nonzero(getattr(log, "contacts", np.zeros(1)))) if mode == "physics"
            else None,
            "max_tracking_error_after_1s": float(error[after].max()) if after.any() else None,
            "joint_limit_violations": int(np.count_nonzero(outside.any(axis=1))),
            "max_servo_error": float(log.servo_error.max()) if mode == "physics" else None,
            "solver_status": {s: log.status.count(s) for s in sorted(set(log.status))},
            "wall_time": wall, "real_time_factor": length / wall,
            "sphere_start": scenario.sphere_start.tolist(), "sphere_velocity": scenario.sphere_velocity.tolist(),
        }
        (folder / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    if video:
        from armsim.sim.render.arm_video import render_arm_run

        summary["video"] = render_arm_run(arm.model, robot.qpos, log.t, log.q, arrays["obstacle_pos"],
                                          [arm.model.geom("obstacle0").id], CLEARANCE, video, fps, *size)
    return summary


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
    from armsim.controller.errors import ArmSimError
    from armsim.sim.arm_model import prepare_arm
    from armsim.sim.mujoco_robot import MujocoRobot
    from armsim.sim.render.arm_video import render_arm_run

    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    try:
        with np.load(Path(run_dir) / "log.npz", allow_pickle=False) as data:
            log = {k: data[k] for k in ("t", "q", "obstacle_pos")}
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise ArmSimError(f"{str(run_dir)!r}: log.npz is missing, damaged or not a portable run's "
                          f"({type(exc).__name__})") from None
    arm = prepare_arm(summary["model"], summary["ee"], [SPHERE_OBSTACLE])
    robot = MujocoRobot(arm.model, summary["ee"])
    if log["q"].shape[1:] != (robot.n,):
        raise ArmSimError(f"{str(run_dir)!r}: the log has {log['q'].shape[1]} joints, the model's arm {robot.n} "
                          "(the model file changed since the run)")
    return render_arm_run(arm.model, robot.qpos, log["t"], log["q"], log["obstacle_pos"],
                          [arm.model.geom("obstacle0").id], summary["safety_distance"], video, fps, *size)
