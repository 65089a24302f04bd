"""The closed loop: one scenario run, one row of log per 1 ms control step."""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np
from numba import njit

from armsim.controller import Params, PlanarChain, make_solver
from armsim.controller.arm import make_controller
from armsim.controller.errors import ArmSimError
from armsim.controller.flags import IS_INFEASIBLE, IS_RELAXED, OBSTACLE_VIOLATION, TRACKING_RESIDUAL
from armsim.controller.geometry import nearest_points
from armsim.controller.workspace import ACTIVE_TOLERANCE
from armsim.sim.model import DEFAULT_SCENE
from armsim.sim.physics import MujocoPlant, plant_fields, plant_loop
from armsim.sim.scenarios import RunOptions, Scenario, controller_params, obstacle_states, obstacle_trajectories
from armsim.sim.servo import integrate_reference  # noqa: F401 - the loop's integrator, also imported from here
from armsim.sim.summary import summarize


def _log_columns(n_steps: int, n: int, n_links: int, n_obst: int) -> dict[str, np.ndarray]:
    return {
        "t": np.zeros(n_steps),
        "q": np.zeros((n_steps, n)),
        "dq": np.zeros((n_steps, n)),
        "ddq": np.zeros((n_steps, n)),
        "ee": np.zeros((n_steps, 2)),
        "ee_des": np.zeros((n_steps, 2)),
        "link_nearest_point": np.zeros((n_steps, n_links, n_obst, 2)),
        "link_distance": np.zeros((n_steps, n_links, n_obst)),
        "min_distance": np.full(n_steps, np.inf),
        "nearest_point": np.full((n_steps, 2), np.nan),
        "obstacle_pos": np.zeros((n_steps, n_obst, 2)),
        "tracking_relaxed": np.zeros(n_steps, dtype=bool),
        "tracking_residual": np.zeros(n_steps),
        "infeasible": np.zeros(n_steps, dtype=bool),
        "obstacle_violation": np.zeros(n_steps),
        "solver_status": np.zeros(n_steps, dtype=np.int8),
        "bounds_crossed": np.zeros(n_steps, dtype=bool),
        "active_rows": np.zeros(n_steps, dtype=np.int16),
    }


class RunTooLongError(ArmSimError):
    """A run whose log would not fit in this machine's memory."""


#: Share of the memory available now that one run's log may take (the rest: saving it, the summary, the OS).
MEMORY_SHARE = 0.5


def available_memory() -> int | None:
    """Memory available to new allocations now [bytes] (Linux ``MemAvailable``), or None where unknown."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def log_bytes_per_step(n: int, n_links: int, n_obst: int, plant=None) -> int:
    """Memory one control step of a run takes [bytes]: its log row, its trace row, the precomputed path and
    obstacle trajectories, and the plant's own columns; doubled, since the summary and saving work on copies."""
    columns = _log_columns(1, n, n_links, n_obst)
    row = sum(column.nbytes for column in columns.values())
    if plant is not None and hasattr(plant, "column_bytes_per_step"):
        row += plant.column_bytes_per_step(n, n_links, n_obst)
    trace = 8 * sum(_row_size(columns[name]) for name in TRACE_COLUMNS)
    trajectories = 8 * (1 + 3 * 2 + 3 * n_obst * 2)
    return 2 * (row + trace + trajectories)


def check_run_memory(duration: float, dt: float, n: int, n_links: int, n_obst: int, plant=None,
                     runs_at_once: int = 1, what: str = "--duration") -> None:
    """Refuse a run whose log cannot fit in memory, in one line that says how long a run can be here."""
    if not math.isfinite(duration):
        raise RunTooLongError(f"{what} {duration:g}: a run's length must be a finite number of seconds")
    per_step = log_bytes_per_step(n, n_links, n_obst, plant) * runs_at_once
    available = available_memory()
    needed = (duration / dt + 1) * per_step
    if available is not None and needed > MEMORY_SHARE * available:
        gib = 2.0 ** 30
        at_once = f" for {runs_at_once} runs at once" if runs_at_once > 1 else ""
        raise RunTooLongError(
            f"{what} {duration:g} s: the log takes {per_step / dt / 2**20:.2f} MiB per simulated second{at_once} "
            f"({needed / gib:,.1f} GiB in all), and this machine has {available / gib:.1f} GiB available: at most "
            f"{MEMORY_SHARE * available / per_step * dt:,.0f} s here")


@dataclass
class RunResult:
    """A finished run: its log (column name -> array, one row per control step) and its summary."""

    log: dict[str, np.ndarray]
    summary: dict


def run_scenario(scenario: Scenario, options: RunOptions, params: Params | None = None, plant=None,
                 progress: bool = False, scene_path=None, predictor=None, settings=None) -> RunResult:
    """Run ``scenario`` closed loop with ``options``; returns the log and the summary.

    Args:
        scenario: what to run.
        options: how (mode, avoidance, objective, solver, duration).
        params: controller parameters before the options change them (default: the paper's).
        plant: the simulated arm; default: the MuJoCo plant in ``options.mode``.
        progress: show a progress bar on stderr.
        scene_path: MJCF scene for the default plant (default: ``models/four_link_arm/scene.xml``).
        predictor: how the predictive controller predicts the obstacles (default: extrapolation from their state
            now; the certifier passes their true future).
        settings: the predictive controller's horizon settings (default: ``HorizonSettings()``).
    """
    params = controller_params(options, params)
    duration = options.duration if options.duration is not None else scenario.duration
    chain = PlanarChain(scenario.link_lengths)
    n, n_links, n_obst = chain.n, chain.n, len(scenario.obstacles)
    controller = make_controller(options.controller, chain, params,
                                 make_solver(options.solver, params, options.qp_solver), scenario.q0, scenario.path,
                                 predictor=predictor, settings=settings)
    if plant is None:
        plant = make_plant(scenario, options, params, scene_path)
    check_run_memory(duration, params.dt, n, n_links, n_obst, plant)  # before the step count: a huge one overflows
    n_steps = int(round(duration / params.dt)) + 1
    plant.reset(scenario.q0, scenario.dq0, scenario.obstacles)

    log = _log_columns(n_steps, n, n_links, n_obst)
    log.update(plant.extra_columns(n_steps, n_links, n_obst))
    start_warnings = _initial_intrusion(scenario, chain, params)
    for message in start_warnings:
        warnings.warn(message, stacklevel=2)

    times = np.arange(n_steps) * params.dt
    # The loops' inputs, as every arm's take them: each step's (3, 2) path sample r, dr, ddr and (3, K, 2)
    # obstacle motion (positions, velocities, accelerations).
    target = np.ascontiguousarray(np.stack(scenario.path.trajectory(times), axis=1))
    moving = np.ascontiguousarray(np.stack(obstacle_trajectories(scenario.obstacles, times), axis=1))
    log["t"][:] = times
    log["ee_des"][:] = target[:, 0]
    log["obstacle_pos"][:] = moving[:, 0]
    # Each step writes one row of a float trace (the hot path); the trace becomes the log's columns after it.
    trace = np.zeros((n_steps, sum(_row_size(log[name]) for name in TRACE_COLUMNS)))
    wall_time, compile_time, clamped = _loop(controller, plant, log, trace, target, moving,
                                     scenario.name if progress else None)
    _unpack_trace(trace, log)
    plant.finish(log)
    if n_obst:
        flat = log["link_distance"].reshape(n_steps, -1)
        best = np.argmin(flat, axis=1)
        log["min_distance"][:] = flat[np.arange(n_steps), best]
        log["nearest_point"][:] = log["link_nearest_point"].reshape(n_steps, -1, 2)[np.arange(n_steps), best]

    summary = summarize(log, scenario, options, params, wall_time, compile_time)
    summary["initial_intrusion"] = start_warnings
    diagnostics = controller.diagnostics()
    if diagnostics:
        summary["controller_diagnostics"] = diagnostics
    summary.update(plant.close_summary(clamped))
    return RunResult(log=log, summary=summary)


def _loop(controller, plant: MujocoPlant, log: dict, trace: np.ndarray, target, moving, progress: str | None):
    """The closed loop of :func:`run_scenario` (:func:`~sim.physics.plant_loop`, every arm's): each control step
    the controller's compiled step into its workspace and the step's trace row (:func:`_record_step`), then the
    plant's compiled advance (the state, the reference, MuJoCo's distance of every pair into the log's rows; the
    servos and MuJoCo's step; the next step's measurement). Returns ``(wall_time, compile_time)`` [s] and the
    steps where the reference window acted."""
    n_steps = trace.shape[0]
    ws, _ = controller.loop_buffers(moving.shape[2])
    clamped, codes = np.zeros(n_steps, dtype=bool), np.zeros(n_steps, dtype=np.int64)
    columns = dict(log_q=log["q"], log_dq=log["dq"], log_tip=log["ee"], servo_error=log["joint_tracking_error"],
                   log_q_ref=log["q_ref"], log_dq_ref=log["dq_ref"], codes=codes, clamped=clamped,
                   all_surface=plant.raw_surface, all_fromto=plant.raw_fromto)
    fields, q, dq = plant_fields(plant, ws, moving, np.zeros((n_steps, 0, 4)), columns)
    recorded = (ws.x, ws.result, ws.G, ws.h, ws.point, ws.distance, ACTIVE_TOLERANCE)  # what each step records

    def step(k: int) -> None:
        controller.step_into(q, dq, target[k], moving[k], None)
        _record_step(trace, k, controller.bounds_crossed, *recorded)

    times = plant_loop(plant, fields, n_steps, step, [(log["contacts"], plant.contacts)], progress)
    log["solver_status"][:] = codes
    return (*times, clamped)


#: The log columns each control step writes, in the order of its trace row (see :func:`_record_step`).
TRACE_COLUMNS = ("ddq", "tracking_relaxed", "infeasible", "tracking_residual",
                 "obstacle_violation", "bounds_crossed", "active_rows", "link_nearest_point", "link_distance")


def _row_size(column: np.ndarray) -> int:
    return int(np.prod(column.shape[1:], dtype=int))


@njit(cache=True)
def _record_step(trace, k, crossed, ddq, result, G, h, point, distance, active_tolerance):  # pragma: no cover
    """Write control step ``k``'s controller side into its trace row ``trace[k]``, in the order of
    :data:`TRACE_COLUMNS` (the plant's kernel records the state, the tip and the solver's status)."""
    row = trace[k]
    n = ddq.size
    row[0:n] = ddq
    at = n
    row[at] = result[IS_RELAXED]
    row[at + 1] = result[IS_INFEASIBLE]
    row[at + 2] = result[TRACKING_RESIDUAL]
    row[at + 3] = result[OBSTACLE_VIOLATION]
    row[at + 4] = crossed
    active = 0
    for j in range(h.size):
        value = 0.0
        for i in range(n):
            value += G[j, i] * ddq[i]
        if value >= h[j] - active_tolerance:
            active += 1
    row[at + 5] = active
    at += 6
    row[at:at + point.size] = point.ravel()
    row[at + point.size:at + point.size + distance.size] = distance.ravel()


def _unpack_trace(trace: np.ndarray, log: dict) -> None:
    """The trace's fields into the log's columns (each in its own shape and dtype)."""
    at = 0
    for name in TRACE_COLUMNS:
        column = log[name]
        width = _row_size(column)
        values = trace[:, at:at + width].reshape(column.shape)
        column[...] = values if column.dtype.kind == "f" else np.rint(values).astype(column.dtype)
        at += width


def make_plant(scenario: Scenario, options: RunOptions, params: Params, scene_path=None):
    """The MuJoCo plant for ``options.mode`` (``physics`` or ``kinematic``) on the scene at ``scene_path``."""

    return MujocoPlant(scenario, mode=options.mode, dt=params.dt, safety_distance=params.safety_distance,
                       obstacle_kind=options.obstacle_kind, scene_path=scene_path or DEFAULT_SCENE,
                       joint_limits=(params.q_limit, params.dq_limit))


def _initial_intrusion(scenario: Scenario, chain: PlanarChain, params: Params) -> list[str]:
    """Warnings for obstacles already inside the safety distance at t = 0."""

    if not scenario.obstacles:
        return []
    state = chain.state(scenario.q0, scenario.dq0)
    near = nearest_points(state.points, obstacle_states(scenario.obstacles, 0.0).pos)
    messages = []
    for link, k in zip(*np.nonzero(near.distance < params.safety_distance - 1e-9), strict=True):
        messages.append(
            f"obstacle {k} ({scenario.obstacles[k].name}) starts {near.distance[link, k]:.4f} m from link {link}, "
            f"inside the safety distance {params.safety_distance} m; the barrier will push it out")
    return messages
