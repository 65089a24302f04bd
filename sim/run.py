"""The closed loop: one scenario run, one row of log per 1 ms control step."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from controller import ArmSimError, Controller, Params, PlanarChain, make_solver
from sim.scenarios import RunOptions, Scenario, obstacle_states
from sim.summary import summarize

#: Solver status names, in the order their codes are logged (``solver_status`` column).
STATUS_CODES = ("optimal", "relaxed", "infeasible", "settling", "failed")


class KinematicPlant:
    """The ideal double integrator the paper simulates: ``ddq`` is applied exactly for one step."""

    def __init__(self, dt: float):
        self.dt = dt

    def reset(self, q0, dq0, obstacles) -> None:
        self.q = np.array(q0, dtype=float)
        self.dq = np.array(dq0, dtype=float)

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q.copy(), self.dq.copy()

    def move_obstacles(self, positions: np.ndarray) -> None:
        pass

    def apply(self, ddq: np.ndarray) -> None:
        self.q = self.q + self.dq * self.dt + 0.5 * ddq * self.dt**2
        self.dq = self.dq + ddq * self.dt

    def extra_columns(self, n_steps: int, n_links: int, n_obst: int) -> dict[str, np.ndarray]:
        return {}

    def record(self, log: dict, k: int, near) -> None:
        pass

    def close_summary(self) -> dict:
        return {}


def controller_params(options: RunOptions, base: Params | None = None) -> Params:
    """The controller parameters a run uses: the paper's, changed by the run's options."""
    params = base or Params()
    changes = {"avoidance": options.avoidance}
    if options.objective == "man":
        changes["w2"] = 0.0
    if options.d1 is not None:
        changes["d1"] = options.d1
    return params.replace(**changes)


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


@dataclass
class RunResult:
    """A finished run: its log (column name -> array, one row per control step) and its summary."""

    log: dict[str, np.ndarray]
    summary: dict


def run_scenario(scenario: Scenario, options: RunOptions, params: Params | None = None, plant=None,
                 progress: bool = False) -> RunResult:
    """Run ``scenario`` closed loop with ``options``; returns the log and the summary.

    Args:
        scenario: what to run.
        options: how (mode, avoidance, objective, solver, duration).
        params: controller parameters before the options change them (default: the paper's).
        plant: the simulated arm; default chosen by ``options.mode``.
        progress: show a progress bar on stderr.
    """
    params = controller_params(options, params)
    duration = options.duration if options.duration is not None else scenario.duration
    n_steps = int(round(duration / params.dt)) + 1
    chain = PlanarChain(scenario.link_lengths)
    n, n_links, n_obst = chain.n, chain.n, len(scenario.obstacles)
    controller = Controller(chain, params, make_solver(options.solver, params, options.qp_solver), scenario.q0)
    if plant is None:
        plant = make_plant(scenario, options, params)
    plant.reset(scenario.q0, scenario.dq0, scenario.obstacles)

    log = _log_columns(n_steps, n, n_links, n_obst)
    log.update(plant.extra_columns(n_steps, n_links, n_obst))
    start_warnings = _initial_intrusion(scenario, chain, params)
    for message in start_warnings:
        warnings.warn(message, stacklevel=2)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, unit="step", unit_scale=True, desc=scenario.name, leave=False)
    wall_start = time.perf_counter()
    status_index = {name: i for i, name in enumerate(STATUS_CODES)}
    for k in range(n_steps):
        t = k * params.dt
        q, dq = plant.measure()
        obstacles = obstacle_states(scenario.obstacles, t)
        plant.move_obstacles(obstacles.pos)
        target = scenario.path.sample(t)
        out = controller.step(q, dq, target, obstacles)
        result = out.result

        log["t"][k] = t
        log["q"][k] = q
        log["dq"][k] = dq
        log["ddq"][k] = out.ddq
        log["ee"][k] = out.ee
        log["ee_des"][k] = target.r
        log["tracking_relaxed"][k] = result.relaxed
        log["tracking_residual"][k] = result.tracking_residual
        log["infeasible"][k] = result.infeasible
        log["obstacle_violation"][k] = result.obstacle_violation
        log["solver_status"][k] = status_index[result.status]
        log["bounds_crossed"][k] = out.bounds_crossed
        log["active_rows"][k] = int(out.active_rows.sum())
        if n_obst:
            near = out.near
            log["link_nearest_point"][k] = near.point
            log["link_distance"][k] = near.distance
            log["obstacle_pos"][k] = obstacles.pos
            flat = int(np.argmin(near.distance))
            log["min_distance"][k] = near.distance.flat[flat]
            log["nearest_point"][k] = near.point.reshape(-1, 2)[flat]
            plant.record(log, k, near)
        if k + 1 < n_steps:
            plant.apply(out.ddq)
        if bar is not None and (k % 500 == 0 or k + 1 == n_steps):
            bar.update(k + 1 - bar.n)
    wall_time = time.perf_counter() - wall_start
    if bar is not None:
        bar.close()

    summary = summarize(log, scenario, options, params, wall_time)
    summary["initial_intrusion"] = start_warnings
    summary.update(plant.close_summary())
    return RunResult(log=log, summary=summary)


def make_plant(scenario: Scenario, options: RunOptions, params: Params):
    """The plant for ``options.mode``."""
    if options.mode == "kinematic":
        return KinematicPlant(params.dt)
    try:
        from sim.physics import PhysicsPlant
    except ModuleNotFoundError as exc:
        if exc.name != "sim.physics":
            raise
        raise ArmSimError("--mode physics arrives with the MuJoCo issue; use --mode kinematic for now") from None
    return PhysicsPlant(scenario, options, params)


def _initial_intrusion(scenario: Scenario, chain: PlanarChain, params: Params) -> list[str]:
    """Warnings for obstacles already inside the safety distance at t = 0."""
    from controller.geometry import nearest_points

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


def period_times(period: float | None, duration: float) -> list[float]:
    """Times ``k T`` (k >= 1) of the full periods within ``duration``."""
    if not period or not math.isfinite(period):
        return []
    return [k * period for k in range(1, int(duration / period + 1e-9) + 1)]
