"""Benchmarks that measure and print (never assert): controller cost per step and real-time factors."""

from __future__ import annotations

import os
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from armsim.controller import PlanarChain, installed_qp_solvers, make_solver
from armsim.controller.arm import make_controller
from armsim.controller.params import DEFAULT_ARM_CONTROLLER, DEFAULT_CONTROLLER
from armsim.sim.builtin import get_scenario
from armsim.sim.model import load_scene, prepare_arm
from armsim.sim.mujoco_distance import MujocoGeomDistance
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import DEFAULT_ARM, lay_out, obstacle_specs, simulate
from armsim.sim.render import FrameRenderer, check_gl_environment, frame_indices, obstacles_from_summary, render_log
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import RunOptions, controller_params, obstacle_states
from armsim.sim.stress import SweepOptions, stress
from armsim.sim.stress.episodes import StressConfig, make_episode

#: (label, solver kind, qpsolvers backend)
BENCH_SOLVERS = [("rnn", "rnn", "osqp"), ("pinv", "pinv", "osqp")] + [
    (f"qp:{name}", "qp", name) for name in ("daqp", "osqp", "proxqp", "quadprog", "clarabel")]


def _available(kind: str, backend: str) -> bool:
    return kind != "qp" or backend in installed_qp_solvers()


def controller_step_cost(kind: str, backend: str, steps: int = 3000, controller: str = DEFAULT_CONTROLLER) -> float:
    """Mean wall time [s] of the loop's controller step (``step_into``: build the QP in place, solve)
    along a recorded circle-dynamic trajectory."""
    scenario = get_scenario("circle-dynamic")
    options = RunOptions(mode="kinematic", solver=kind, qp_solver=backend, controller=controller)
    params = controller_params(options)
    reference = run_scenario(scenario, RunOptions(mode="kinematic", duration=steps * params.dt,
                                                  controller=controller)).log
    controller = make_controller(controller, PlanarChain(scenario.link_lengths), params,
                                 make_solver(kind, params, backend), scenario.q0, scenario.path)
    controller.loop_buffers(len(scenario.obstacles))
    inputs = []
    for k in range(steps):
        t = reference["t"][k]
        target, obstacles = scenario.path.sample(t), obstacle_states(scenario.obstacles, t)
        inputs.append((reference["q"][k], reference["dq"][k], np.array((target.r, target.dr, target.ddr)),
                       np.array((obstacles.pos, obstacles.vel, obstacles.acc)), None))
    for step in inputs[:50]:  # warm-up (compiled kernels, caches)
        controller.step_into(*step)
    controller.reset()
    start = time.perf_counter()
    for step in inputs:
        controller.step_into(*step)
    return (time.perf_counter() - start) / steps


def real_time_factor(scenario_name: str, mode: str, kind: str, backend: str, duration: float,
                     repeats: int = 1, controller: str = DEFAULT_CONTROLLER) -> list[float]:
    """Simulated time over wall time of whole closed-loop runs (after a short warm-up run), ``repeats`` times."""
    scenario = get_scenario(scenario_name)
    common = {"mode": mode, "solver": kind, "qp_solver": backend, "controller": controller}
    run_scenario(scenario, RunOptions(duration=0.05, **common))
    factors = []
    for _ in range(repeats):
        summary = run_scenario(scenario, RunOptions(duration=duration, **common)).summary
        factors.append(summary["duration"] / summary["wall_time"])
    return factors


def five_obstacle_factors(kind: str, backend: str, controller: str = DEFAULT_CONTROLLER, episodes: int = 3,
                          mode: str = "physics") -> list[float]:
    """Real-time factors of the first ``episodes`` five-obstacle episodes of the default stress sweep (seed 0)."""

    config, factors, index = StressConfig(), [], 0
    options = RunOptions(mode=mode, solver=kind, qp_solver=backend, controller=controller)
    while len(factors) < episodes:
        episode = make_episode(0, index, config)
        index += 1
        if len(episode.scenario.obstacles) == 5:
            summary = run_scenario(episode.scenario, options).summary
            factors.append(summary["duration"] / summary["wall_time"])
    return factors


def arm_factor(kind: str, backend: str, duration: float = 3.0, model=None, ee: str | None = None,
               mode: str = "physics", controller: str = DEFAULT_ARM_CONTROLLER) -> float:
    """Real-time factor of an arm on the generic path (default the seven-joint arm of models/seven_dof_arm): the
    portable ``mixed-obstacles`` scenario (the tilted tip circle, a static sphere, a crossing box, a spinning
    capsule; MuJoCo's Jacobians and geom-pair distances), timed over its first ``duration`` [s] on a second run,
    after one of the same length: every compiled kernel the run calls has loaded (or, in a fresh install, compiled)
    by then, the plans' searches too, which a short warm-up does not reach."""

    model, ee = (DEFAULT_ARM[0], DEFAULT_ARM[1]) if model is None else (model, ee)
    options = {"solver": kind, "qp_solver": backend if kind == "qp" else None, "mode": mode,
               "controller": controller}
    simulate("mixed-obstacles", model, ee, duration=duration, **options)
    return simulate("mixed-obstacles", model, ee, duration=duration, **options).summary["real_time_factor"]


def arm_preparation_seconds(model=None, ee: str | None = None) -> float:
    """Seconds to prepare an arm for a run (default the seven-joint arm): the model with its servos and the
    scenario's obstacles, MuJoCo's robot, the portable layout, and the distance query with its mesh hulls' planes;
    timed after :func:`arm_factor` (its kernels loaded)."""
    import time

    model, ee = (DEFAULT_ARM[0], DEFAULT_ARM[1]) if model is None else (model, ee)
    start = time.perf_counter()
    arm = prepare_arm(model, ee, obstacle_specs("mixed-obstacles"))
    robot = MujocoRobot(arm.model, ee)
    scenario = lay_out("mixed-obstacles", arm.model, robot, arm.home)
    MujocoGeomDistance(robot, [f"obstacle{k}" for k in range(len(scenario.obstacles))])
    return time.perf_counter() - start


def render_cost(duration: float = 15.0, width: int = 640, height: int = 480, fps: float = 30.0,
                repeats: int = 3) -> dict:
    """Rendering plus encoding cost per frame [ms] of the paper's circle-dynamic run (15 s, the README's video),
    each of ``repeats`` videos timed whole (ffmpeg's start and finish included), and the GL render alone."""

    check_gl_environment()
    result = run_scenario(get_scenario("circle-dynamic"), RunOptions(mode="kinematic", duration=duration))
    log, summary = result.log, result.summary
    with tempfile.TemporaryDirectory() as tmp:
        render_log(log, summary, Path(tmp) / "warm.mp4", fps=fps, width=width, height=height)  # warm-up
        runs = [render_log(log, summary, Path(tmp) / "bench.mp4", fps=fps, width=width, height=height)
                for _ in range(repeats)]
    renderer = FrameRenderer(load_scene(obstacles_from_summary(summary, log)), width, height, log["ee_des"])
    rows = frame_indices(log["t"], fps)
    start = time.perf_counter()
    for row in rows:
        renderer.draw(log["q"][row], log["obstacle_pos"][row])
    gl = (time.perf_counter() - start) / rows.size
    renderer.close()
    costs = [run["ms_per_frame"] for run in runs]
    return {"frames": runs[0]["frames"], "ms_per_frame": float(np.median(costs)), "runs_ms_per_frame": costs,
            "gl_ms_per_frame": gl * 1e3}


def stress_throughput(episodes: int = 40, duration: float = 15.0, workers: int | None = None,
                      solver: str = "rnn", controller: str = DEFAULT_CONTROLLER) -> dict:
    """A real stress sweep (default episodes, physics) in a temporary folder: its throughput."""

    workers = workers or os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        summary = stress(Path(tmp) / "sweep", SweepOptions(episodes=episodes, seed=0, workers=workers, solver=solver,
                                                           controller=controller, videos=0,
                                                           config=StressConfig(duration=duration)),
                         progress=False)
    rate = summary["episode_steps_per_second_per_core"]
    return {"episodes": episodes, "duration": duration, "workers": workers, "seconds": summary["sweep_seconds"],
            "steps_per_second_per_core": rate,
            "projected_200x15s_seconds": 200 * (int(round(15.0 / 1e-3)) + 1) / (rate * workers)}


def arm_bench(model=None, ee: str | None = None, modes: tuple[str, ...] = ("physics",), duration: float = 3.0,
              controller: str = DEFAULT_ARM_CONTROLLER) -> list[dict]:
    """Print and return the generic path's real-time factors on an arm (default the seven-joint arm)."""
    which = "seven-joint arm (models/seven_dof_arm)" if model is None else f"{model} ({ee})"
    rows = []
    for mode in modes:
        print(f"real-time factor, {mode}, {which}, generic path, mixed-obstacles (sphere, crossing box, spinning "
              f"capsule), {duration:g} s")
        for label, kind, backend in (("rnn", "rnn", "osqp"), ("qp:daqp", "qp", "daqp")):
            rtf = arm_factor(kind, backend, duration, model, ee, mode, controller)
            print(f"  {label:14s} {rtf:8.2f}x real time")
            rows.append({"what": "seven_joint_real_time_factor" if model is None else "arm_real_time_factor",
                         "mode": mode, "solver": label, "factor": rtf})
    seconds = arm_preparation_seconds(model, ee)
    print(f"arm preparation, {which}: {seconds:.3f} s (model, servos, layout, distance query with mesh hulls)")
    rows.append({"what": "arm_preparation_seconds", "seconds": seconds})
    return rows


def run_bench(duration: float = 15.0, modes: tuple[str, ...] = ("kinematic",), video: bool = False,
              stress_episodes: int = 0, controller: str = DEFAULT_CONTROLLER) -> list[dict]:
    """Print and return the benchmark figures (of ``controller``; the video figure does not depend on it)."""
    rows = []
    warnings.simplefilter("ignore")
    print(f"controller {controller!r}: step cost on circle-dynamic (one core, numpy {np.__version__})")
    for label, kind, backend in BENCH_SOLVERS:
        if not _available(kind, backend):
            continue
        cost = controller_step_cost(kind, backend, controller=controller)
        print(f"  {label:14s} {cost * 1e6:8.1f} us/step")
        rows.append({"what": "step_cost", "solver": label, "us_per_step": cost * 1e6})
    for mode in modes:
        print(f"real-time factor, {mode} circle-dynamic, {duration:g} s simulated (closed loop, with logging)")
        for label, kind, backend in BENCH_SOLVERS:
            if not _available(kind, backend) or (kind == "qp" and backend not in ("daqp", "osqp")):
                continue
            # Three runs each (one for OSQP, slow): this machine's timings vary by a quarter from run to run.
            factors = real_time_factor("circle-dynamic", mode, kind, backend, duration,
                                       repeats=1 if backend == "osqp" and kind == "qp" else 3, controller=controller)
            rtf = float(np.median(factors))
            print(f"  {label:14s} {rtf:8.1f}x real time (median; runs {min(factors):.1f} to {max(factors):.1f})")
            rows.append({"what": "real_time_factor", "mode": mode, "solver": label, "factor": rtf,
                         "runs": factors})
        print(f"real-time factor, {mode}, five-obstacle stress episodes (seed 0, the first 3), 15 s each")
        for label, kind, backend in (("rnn", "rnn", "osqp"), ("qp:daqp", "qp", "daqp")):
            factors = five_obstacle_factors(kind, backend, controller, mode=mode)
            rtf = float(np.median(factors))
            print(f"  {label:14s} {rtf:8.1f}x real time (median; episodes {min(factors):.1f} to {max(factors):.1f})")
            rows.append({"what": "five_obstacle_real_time_factor", "mode": mode, "solver": label, "factor": rtf,
                         "runs": factors})
    if "physics" in modes:
        rows += arm_bench(controller=controller)
    if video:
        cost = render_cost()
        print(f"video at 640x480, 30 fps ({cost['frames']} frames, off-screen {os.environ['MUJOCO_GL']})")
        runs = cost["runs_ms_per_frame"]
        print(f"  render + draw + encode {cost['ms_per_frame']:8.2f} ms/frame (median; runs {min(runs):.2f} to "
              f"{max(runs):.2f})")
        print(f"  of which GL render     {cost['gl_ms_per_frame']:8.2f} ms/frame")
        rows.append({"what": "video", **cost})
    if stress_episodes:
        figures = stress_throughput(stress_episodes, controller=controller)
        print(f"stress sweep, {figures['episodes']} episodes of {figures['duration']:g} s, physics, rnn, {controller}, "
              f"{figures['workers']} workers: {figures['seconds']:.1f} s")
        print(f"  {figures['steps_per_second_per_core']:8.0f} episode-steps/s per core; 200 fifteen-second "
              f"episodes: {figures['projected_200x15s_seconds']:.0f} s at this rate")
        rows.append({"what": "stress", **figures})
    return rows
