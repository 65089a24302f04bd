"""Dynamic-obstacle stress runs: seeded random episodes, run in parallel (local processes or Ray), one CSV row each.

An episode is a whole scenario drawn from ``numpy.random.default_rng([seed, index])``: the same seed gives the same
episodes on any machine and any backend. Each episode runs closed loop (MuJoCo physics by default, solid
obstacles, so a contact is a real collision) and becomes one row of ``episodes.csv``; rows are appended (and
flushed to disk) as episodes finish, so an interrupted sweep keeps every finished episode and ``resume`` runs only
the missing ones.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armsim.controller import Params, PlanarChain, nearest_points
from armsim.controller.errors import ArmSimError, InvalidParameterError
from armsim.controller.params import CONTROLLERS, DEFAULT_CONTROLLER
from armsim.controller.solvers import DEFAULT_QP_SOLVER
from armsim.sim.interrupts import was_terminated
from armsim.sim.scenarios import (
    SCENARIOS,
    CircularMotion,
    LinearMotion,
    Obstacle,
    RunOptions,
    Scenario,
    WaypointMotion,
    circle_path,
)

MOTIONS = ("line", "circle", "waypoints")
PATHS = ("circle", "three-ring", "random-circle")
BACKENDS = ("local", "ray")
#: Seconds to wait for a Ray head before giving up.
RAY_CONNECT_TIMEOUT = 10.0


class StressError(ArmSimError):
    """A stress sweep that cannot start or go on (bad options, Ray missing or unreachable, output folder)."""


class StressInterruptedError(StressError):
    """The sweep was interrupted; the finished episodes are kept."""


@dataclass(frozen=True)
class StressConfig:
    """How random episodes are drawn.

    Attributes:
        duration: episode length [s].
        obstacles: (min, max) number of spheres.
        speed: (min, max) obstacle speed [m/s] (the paper's obstacle moves at 0.01).
        motions: motion kinds to draw from (``line``, ``circle``, ``waypoints``).
        paths: desired paths to draw from (``circle`` and ``three-ring``: the paper's; ``random-circle``).
        min_base_distance: every obstacle path stays this far from the base joint [m] (the base cannot move away).
        start_clearance: at t = 0 every obstacle is at least ``d`` plus this from the arm [m].
        radius: sphere radius [m].
        safety_distance: ``d`` [m].
    """

    duration: float = 15.0
    obstacles: tuple[int, int] = (1, 5)
    speed: tuple[float, float] = (0.01, 0.2)
    motions: tuple[str, ...] = MOTIONS
    paths: tuple[str, ...] = PATHS
    min_base_distance: float = 0.15
    start_clearance: float = 0.02
    radius: float = 0.06
    safety_distance: float = 0.1

    def __post_init__(self):
        lo, hi = self.obstacles
        problems = []
        if not (self.duration > 0 and math.isfinite(self.duration)):
            problems.append(f"duration={self.duration!r} must be > 0")
        if not (int(lo) == lo and int(hi) == hi and 1 <= lo <= hi):
            problems.append(f"obstacles={self.obstacles!r} must be whole numbers 1 <= min <= max")
        if not (0 < self.speed[0] <= self.speed[1] and math.isfinite(self.speed[1])):
            problems.append(f"speed={self.speed!r} must satisfy 0 < min <= max [m/s]")
        if not self.motions or set(self.motions) - set(MOTIONS):
            problems.append(f"motions={self.motions!r}; allowed: {', '.join(MOTIONS)}")
        if not self.paths or set(self.paths) - set(PATHS):
            problems.append(f"paths={self.paths!r}; allowed: {', '.join(PATHS)}")
        if not (self.min_base_distance >= 0 and self.start_clearance >= 0 and self.radius > 0):
            problems.append("min_base_distance and start_clearance must be >= 0, radius > 0")
        if problems:
            raise InvalidParameterError("stress config: " + "; ".join(problems))


@dataclass(frozen=True)
class Episode:
    """One random episode: its scenario and the parameters that describe it (CSV columns)."""

    index: int
    scenario: Scenario
    path: str
    motions: tuple[str, ...]
    speeds: tuple[float, ...]
    max_speed: float = field(default=0.0)


# ------------------------------------------------------------------------------------------------ generator

_PAPER_CIRCLE = SCENARIOS["circle-static"]
_PAPER_THREE_RING = SCENARIOS["three-ring"]
_LIMIT_MARGIN = 1.6  # initial angles of a random path stay within +-1.6 rad (the limits are +-2)


def _ik(chain: PlanarChain, target: np.ndarray, q: np.ndarray, iterations: int = 300) -> np.ndarray | None:
    """Joint angles putting the tip at ``target`` [m]: damped least squares from ``q`` with the null space pulling
    the angles towards 0 (the middle of their range), then plain Newton steps to machine precision."""
    q = np.array(q, dtype=float)
    for k in range(iterations):
        state = chain.state(q, np.zeros_like(q))
        J = state.ee_jacobian()
        if k < iterations - 20:
            J_pinv = J.T @ np.linalg.inv(J @ J.T + 1e-4 * np.eye(2))
            q = q + J_pinv @ (target - state.ee) - 0.05 * (np.eye(q.size) - J_pinv @ J) @ q
        else:
            q = q + np.linalg.pinv(J) @ (target - state.ee)
    if np.linalg.norm(target - chain.state(q, np.zeros_like(q)).ee) > 1e-10:
        return None
    return q


def _random_path(rng: np.random.Generator, chain: PlanarChain, kind: str):
    """(path, q0, dq0) of a desired path of ``kind``; a random circle's start pose by inverse kinematics."""
    if kind == "circle":
        return _PAPER_CIRCLE.path, _PAPER_CIRCLE.q0, _PAPER_CIRCLE.dq0
    if kind == "three-ring":
        return _PAPER_THREE_RING.path, _PAPER_THREE_RING.q0, _PAPER_THREE_RING.dq0
    reach = float(np.sum(chain.link_lengths))
    for _ in range(100):
        distance, angle = rng.uniform(0.4, 0.75), rng.uniform(-0.3, 0.9)
        radius = rng.uniform(0.05, 0.15)
        speed = rng.uniform(0.3, 0.6) * rng.choice([-1.0, 1.0])
        centre = distance * np.array([math.cos(angle), math.sin(angle)])
        if not (0.25 <= distance - radius and distance + radius <= 0.9 * reach):
            continue
        path = circle_path(tuple(centre), radius, speed)
        start = path.trajectory([0.0])[0][0]
        seed = np.array(_PAPER_CIRCLE.q0)  # the paper's posture, turned towards the start point
        seed[0] += math.atan2(start[1], start[0]) - math.atan2(0.3125, 0.747)
        q0 = _ik(chain, start, seed)
        if q0 is not None and np.abs(q0).max() <= _LIMIT_MARGIN:
            # Moving off with the path's velocity at t = 0 (least-norm joint velocity).
            J = chain.state(q0, np.zeros(chain.n)).ee_jacobian()
            dq0 = np.linalg.pinv(J) @ path.trajectory([0.0])[1][0]
            return path, tuple(q0), tuple(dq0)
    raise StressError("could not draw a reachable random circle in 100 tries")


def _random_motion(rng: np.random.Generator, kind: str, speed: float, crossing: np.ndarray, t_cross: float,
                   duration: float):
    """A motion of ``kind`` at ``speed`` [m/s] that passes ``crossing`` [m] at time ``t_cross`` [s]."""
    heading = rng.uniform(-math.pi, math.pi)
    direction = np.array([math.cos(heading), math.sin(heading)])
    if kind == "line":
        start = crossing - speed * t_cross * direction
        return LinearMotion(tuple(start), tuple(speed * direction))
    if kind == "circle":
        radius = rng.uniform(0.1, 0.3)
        centre = crossing + radius * direction
        omega = speed / radius * rng.choice([-1.0, 1.0])
        angle = math.atan2(crossing[1] - centre[1], crossing[0] - centre[0])
        return CircularMotion(tuple(centre), radius, omega, angle - omega * t_cross)
    # Waypoints: from a start point through the crossing point, then random points of the workspace.
    points = [crossing - speed * t_cross * direction, crossing]
    times = [0.0, t_cross]
    while times[-1] < duration + 1.0:
        nxt = np.array([rng.uniform(-0.3, 1.0), rng.uniform(-0.3, 0.8)])
        length = np.linalg.norm(nxt - points[-1])
        if length < 0.05:
            continue
        points.append(nxt)
        times.append(times[-1] + length / speed)
    # The spline's speed overshoots the chord speed between waypoints: slow its clock so its top speed is ``speed``.
    motion = WaypointMotion(tuple(tuple(p) for p in points), tuple(times))
    top = np.linalg.norm(motion.trajectory(np.linspace(0.0, times[-1], 2000))[1], axis=1).max()
    return WaypointMotion(motion.points, tuple(t * top / speed for t in times)) if top > speed else motion


def make_episode(seed: int, index: int, config: StressConfig = StressConfig()) -> Episode:
    """Episode ``index`` of the sweep with ``seed``: the same on every machine."""
    rng = np.random.default_rng([int(seed), int(index)])
    chain = PlanarChain(_PAPER_CIRCLE.link_lengths)
    path_kind = str(rng.choice(config.paths))
    path, q0, dq0 = _random_path(rng, chain, path_kind)
    count = int(rng.integers(config.obstacles[0], config.obstacles[1] + 1))
    times = np.arange(0.0, config.duration + 1e-9, 0.01)
    arm0 = chain.state(np.asarray(q0), np.zeros(chain.n)).points
    obstacles, kinds, speeds, fastest = [], [], [], 0.0
    for k in range(count):
        for _ in range(500):
            kind = str(rng.choice(config.motions))
            speed = float(rng.uniform(*config.speed))
            # Short episodes still draw obstacles that come from outside d (they may not arrive in time).
            t_cross = float(rng.uniform(0.15, 0.85) * max(config.duration, 4.0))
            # Cross where the arm will be: near the desired tip position then, or a point of the arm at rest.
            if rng.random() < 0.5:
                crossing = path.trajectory([t_cross])[0][0] + rng.normal(0.0, 0.03, 2)
            else:
                link = int(rng.integers(1, chain.n))
                crossing = arm0[link] + rng.uniform(0, 1) * (arm0[link + 1] - arm0[link])
            motion = _random_motion(rng, kind, speed, crossing, t_cross, config.duration)
            pos, vel, _ = motion.trajectory(times)
            start_gap = nearest_points(arm0, pos[:1]).distance.min()
            if (np.linalg.norm(pos, axis=1).min() >= config.min_base_distance
                    and start_gap >= config.safety_distance + config.start_clearance):
                break
        else:
            raise StressError(f"episode {index}: could not place obstacle {k} in 500 tries")
        obstacles.append(Obstacle(motion, radius=config.radius, solid=True, name=f"obstacle{k}"))
        kinds.append(kind)
        speeds.append(speed)
        fastest = max(fastest, float(np.linalg.norm(vel, axis=1).max()))
    scenario = Scenario(f"stress-{index}", f"random episode {index} of seed {seed}", path, tuple(obstacles),
                        tuple(float(v) for v in q0), tuple(float(v) for v in dq0), config.duration,
                        _PAPER_CIRCLE.link_lengths)
    return Episode(index, scenario, path_kind, tuple(kinds), tuple(speeds), fastest)


# ------------------------------------------------------------------------------------------------ one episode

#: The columns of ``episodes.csv``, in order.
COLUMNS = (
    "episode", "seed", "avoidance", "solver", "controller", "mode", "duration", "path", "n_obstacles", "motions",
    "speeds", "max_speed", "min_clearance", "min_surface_clearance", "min_clearance_time", "collision", "contact_steps",
    "first_contact_time", "collision_cause", "intrusion", "intrusion_steps", "max_tracking_error",
    "rms_tracking_error", "relaxed_steps", "infeasible_steps", "max_obstacle_violation", "solver_failures",
    "joint_limit_margin", "joint_limit_violations", "nonfinite", "error", "wall_time",
)
#: Columns that are not deterministic (left out when sweeps are compared).
NONDETERMINISTIC = ("wall_time",)
#: How far back from the first contact the cause looks [s].
CAUSE_WINDOW = 0.02


@dataclass(frozen=True)
class EpisodeTask:
    """Everything a worker needs to run one episode (small and picklable: the episode is rebuilt from it)."""

    seed: int
    index: int
    config: StressConfig
    solver: str = "rnn"
    qp_solver: str = DEFAULT_QP_SOLVER
    avoidance: bool = True
    mode: str = "physics"
    controller: str = DEFAULT_CONTROLLER

    @property
    def key(self) -> tuple[int, bool]:
        return self.index, self.avoidance


def collision_cause(log: dict, k: int, params: Params, avoidance: bool, rows_infeasible: bool) -> str:
    """Why the arm touched an obstacle at step ``k``: the conditions that held then (``+``-joined), or ``none``.

    ``joint_limit``: a joint inside the margin ``vartheta`` of its position limit; ``accel_saturated``: a joint's
    commanded acceleration at its folded bound; ``rows_infeasible``: no acceleration within the joint bounds meets
    every obstacle row (checked exactly at that step, whatever the solver); ``tracking_relaxed``: tracking gave way;
    ``no_avoidance``: the obstacle rows were off. The flags logged by the solver count over the last
    :data:`CAUSE_WINDOW` seconds before contact.
    """
    from armsim.controller.terms import acceleration_bounds

    window = slice(max(0, k - int(round(CAUSE_WINDOW / params.dt))), k + 1)
    causes = []
    if not avoidance:
        causes.append("no_avoidance")
    if np.any(np.abs(log["q"][window]) >= params.q_limit - params.vartheta):
        causes.append("joint_limit")
    saturated = False
    for j in range(window.start, window.stop):
        lo, hi, _ = acceleration_bounds(log["q"][j], log["dq"][j], params)
        ddq = log["ddq"][j]
        saturated |= bool(np.any((ddq <= lo + 1e-6) | (ddq >= hi - 1e-6)))
    if saturated:
        causes.append("accel_saturated")
    if rows_infeasible or np.any(log["infeasible"][window]):
        causes.append("rows_infeasible")
    if np.any(log["tracking_relaxed"][window]):
        causes.append("tracking_relaxed")
    return "+".join(causes) or "none"


def _rows_infeasible_at(scenario: Scenario, log: dict, k: int, params: Params) -> bool:
    """Whether, at step ``k``, the obstacle rows and the joint bounds admit no common acceleration."""
    from armsim.controller import build_qp
    from armsim.controller.solvers.qpsolvers_ import minimum_obstacle_violation
    from armsim.sim.scenarios import obstacle_states

    if not params.avoidance:
        return False
    chain = PlanarChain(scenario.link_lengths)
    t = float(log["t"][k])
    state = chain.state(log["q"][k], log["dq"][k])
    qp, _, _ = build_qp(state, np.asarray(scenario.q0), scenario.path.sample(t),
                        obstacle_states(scenario.obstacles, t), params)
    return minimum_obstacle_violation(qp) > 1e-6


def run_episode(task: EpisodeTask) -> dict:
    """Run one episode; its CSV row (a crash inside becomes the row's ``error``, never a lost sweep)."""
    try:
        episode = make_episode(task.seed, task.index, task.config)
    except ArmSimError as exc:  # recorded, the sweep goes on
        row = {"episode": task.index, "seed": task.seed, "avoidance": task.avoidance, "solver": task.solver,
               "mode": task.mode, "duration": task.config.duration, "error": str(exc), "wall_time": 0.0}
        return {name: row.get(name, "") for name in COLUMNS}
    row = {"episode": task.index, "seed": task.seed, "path": episode.path, "n_obstacles": len(episode.motions),
           "motions": ";".join(episode.motions), "speeds": ";".join(f"{s:.6f}" for s in episode.speeds),
           "max_speed": round(episode.max_speed, 6)}
    options = RunOptions(mode=task.mode, avoidance=task.avoidance, solver=task.solver, qp_solver=task.qp_solver,
                         controller=task.controller)
    merged = {**scenario_row(episode.scenario, options, task.config.safety_distance), **row}
    return {name: merged[name] for name in COLUMNS}


def scenario_row(scenario: Scenario, options: RunOptions, safety_distance: float = 0.1) -> dict:
    """Run any scenario as a stress episode: the metric columns of its CSV row (an error is recorded, not raised)."""
    from armsim.sim.run import controller_params, make_plant, run_scenario

    row = {"avoidance": options.avoidance, "solver": options.solver, "controller": options.controller,
           "mode": options.mode,
           "duration": scenario.duration, "n_obstacles": len(scenario.obstacles)}
    start = time.perf_counter()
    try:
        base = Params(safety_distance=safety_distance)
        params = controller_params(options, base)
        plant = make_plant(scenario, options, params)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_scenario(scenario, options, params=base, plant=plant)
        row.update(episode_metrics(scenario, result.log, result.summary, params, plant.scene.link_radius,
                                   options.avoidance))
        row["error"] = ""
    except ArmSimError as exc:  # a recorded failure of this episode; the sweep goes on
        row["error"] = str(exc).replace("\n", " ")
    row["wall_time"] = round(time.perf_counter() - start, 3)
    return {name: row.get(name, "") for name in COLUMNS}


def episode_metrics(scenario: Scenario, log: dict, summary: dict, params: Params, link_radius,
                    avoidance: bool) -> dict:
    """The metric columns of one finished episode from its log and run summary (units: see the README)."""
    t = log["t"]
    d = params.safety_distance
    radii = np.array([o.radius for o in scenario.obstacles])
    surface = log["link_distance"] - np.asarray(link_radius)[None, :, None] - radii[None, None, :]
    err = np.linalg.norm(log["ee"] - log["ee_des"], axis=1)
    contacts = log["contacts"] > 0
    first = int(np.argmax(contacts)) if contacts.any() else None
    cause = ""
    if first is not None:
        cause = collision_cause(log, first, params, avoidance,
                                _rows_infeasible_at(scenario, log, first, params))
    finite = all(np.all(np.isfinite(log[key])) for key in ("q", "dq", "ddq", "ee"))
    return {
        "min_clearance": round(summary["min_distance"], 9),
        "min_surface_clearance": round(float(surface.min()), 9),
        "min_clearance_time": round(summary["min_distance_time"], 3),
        "collision": summary["contact_steps"] > 0,
        "contact_steps": summary["contact_steps"],
        "first_contact_time": "" if first is None else round(float(t[first]), 3),
        "collision_cause": cause,
        "intrusion": round(max(0.0, d - summary["min_distance"]), 9),
        "intrusion_steps": int((log["min_distance"] < d - 1e-9).sum()),
        "max_tracking_error": round(summary["max_tracking_error"], 9),
        "rms_tracking_error": round(float(np.sqrt(np.mean(err**2))), 9),
        "relaxed_steps": summary["relaxed_steps"],
        "infeasible_steps": summary["infeasible_steps"],
        "max_obstacle_violation": round(summary["max_obstacle_violation"], 9),
        "solver_failures": summary["solver_failures"],
        "joint_limit_margin": round(params.q_limit - summary["max_abs_q"], 9),
        "joint_limit_violations": summary["joint_limit_violations"],
        "nonfinite": not finite,
    }


# ------------------------------------------------------------------------------------------------ the CSV

def _row_text(row: dict) -> dict:
    return {name: ("true" if row[name] is True else "false" if row[name] is False else row[name])
            for name in COLUMNS}


def read_rows(path: Path) -> list[dict]:
    """Complete rows of an ``episodes.csv`` as strings (a line cut short by a kill is dropped)."""
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        text = handle.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a partial last line
    reader = csv.DictReader(text.splitlines())
    if reader.fieldnames is not None and tuple(reader.fieldnames) != COLUMNS:
        raise StressError(f"{path} has other columns than this version writes; use a new --out")
    return [row for row in reader if None not in row and None not in row.values()]


def row_key(row: dict) -> tuple[int, bool]:
    avoidance = row["avoidance"]
    return int(row["episode"]), avoidance if isinstance(avoidance, bool) else avoidance == "true"


class RowWriter:
    """Appends rows to ``episodes.csv`` as episodes finish, each flushed and synced to disk."""

    def __init__(self, path: Path):
        self.path = path
        new = not path.exists() or path.stat().st_size == 0
        self.handle = path.open("a", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=COLUMNS, lineterminator="\n")
        if new:
            self.writer.writeheader()
            self._sync()

    def _sync(self) -> None:
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def write(self, row: dict) -> None:
        self.writer.writerow(_row_text(row))
        self._sync()

    def close(self) -> None:
        self.handle.close()


def write_sorted(path: Path, rows: list[dict]) -> None:
    """Rewrite ``episodes.csv`` in episode order (atomically)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, lineterminator="\n")
        writer.writeheader()
        for row in sorted(rows, key=lambda r: (row_key(r)[0], not row_key(r)[1])):
            writer.writerow(_row_text(row))
    tmp.replace(path)


# ------------------------------------------------------------------------------------------------ the sweep

def _local_results(tasks: list[EpisodeTask], workers: int):
    """Yield rows as episodes finish, from a pool of spawned processes that end with this one.

    On an interrupt, what has not started is dropped and what runs is stopped (its rows are not needed; resume
    redoes it).
    """
    from armsim.sim.workers import completed, process_pool

    with process_pool(workers) as pool:
        futures = [pool.submit(run_episode, task) for task in tasks]
        for future in completed(pool, futures):
            yield future.result()


def _check_ray_address(address: str) -> None:
    """Fail fast (within :data:`RAY_CONNECT_TIMEOUT`) when nothing listens at a Ray address."""
    import socket

    if address in ("auto", "local"):
        return
    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise StressError(f"--address {address!r} is not HOST:PORT (or ray://HOST:PORT)")
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise StressError(f"cannot reach a Ray cluster at {address!r} within {RAY_CONNECT_TIMEOUT:g} s "
                          f"({exc.strerror or exc})") from None


def _import_ray():
    try:
        import ray
    except ImportError:
        raise StressError("--backend ray needs Ray: pip install -e \".[cluster]\"") from None
    return ray


def _ray_results(tasks: list[EpisodeTask], workers: int, address: str | None):
    """Yield rows as episodes finish on a Ray cluster (``address``) or a local Ray started here."""
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = {"address": address, "log_to_driver": False, "include_dashboard": False}
        if not address:
            kwargs.update(num_cpus=workers)
        # Ray's workers must import this project: on a local Ray they share this environment; remote nodes need
        # armsim installed (pip install -e ".[cluster]").
        try:
            ray.init(**{k: v for k, v in kwargs.items() if v is not None}, logging_level="ERROR")
        except Exception as exc:  # noqa: BLE001 - any failure to start or join becomes one clear line
            raise StressError(f"cannot start or join Ray ({'address ' + address if address else 'local'}): "
                              f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    remote = ray.remote(num_cpus=1, max_retries=2)(run_episode)
    pending = [remote.remote(task) for task in tasks]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


@dataclass
class SweepOptions:
    """``armsim stress`` options (see :func:`stress`)."""

    episodes: int
    seed: int = 0
    workers: int | None = None
    solver: str = "rnn"
    qp_solver: str = DEFAULT_QP_SOLVER
    mode: str = "physics"
    controller: str = DEFAULT_CONTROLLER
    backend: str = "local"
    address: str | None = None
    baseline: bool = False
    videos: int = 3
    config: StressConfig = field(default_factory=StressConfig)

    def __post_init__(self):
        if int(self.episodes) != self.episodes or self.episodes < 1:
            raise StressError(f"--episodes {self.episodes} must be a whole number >= 1")
        if self.backend not in BACKENDS:
            raise StressError(f"--backend {self.backend!r}; allowed: {', '.join(BACKENDS)}")
        if self.workers is not None and self.workers < 1:
            raise StressError(f"--workers {self.workers} must be >= 1")
        if self.videos < 0:
            raise StressError(f"--videos {self.videos} must be >= 0")
        if self.address and self.backend != "ray":
            raise StressError("--address is for --backend ray")
        if self.controller not in CONTROLLERS:
            raise StressError(f"--controller {self.controller!r}; allowed: {', '.join(CONTROLLERS)}")

    def manifest(self) -> dict:
        """What makes a sweep's rows what they are (a resumed sweep must match it)."""
        return {"seed": self.seed, "solver": self.solver, "qp_solver": self.qp_solver, "mode": self.mode,
                "controller": self.controller, "baseline": self.baseline, "config": dataclasses.asdict(self.config)}

    def tasks(self) -> list[EpisodeTask]:
        arms = (True, False) if self.baseline else (True,)
        return [EpisodeTask(self.seed, i, self.config, self.solver, self.qp_solver, avoidance, self.mode,
                            self.controller) for i in range(self.episodes) for avoidance in arms]


def _prepare(out: Path, options: SweepOptions, resume: bool, force: bool) -> list[dict]:
    """Check or create the sweep folder; the rows already there (``resume``)."""
    from armsim.sim.output import prepare_out_dir

    manifest_path = out / "stress.json"
    if resume:
        if not manifest_path.exists():
            raise StressError(f"--resume: {str(out)!r} holds no sweep (no stress.json)")
        previous = json.loads(manifest_path.read_text())
        mine = json.loads(json.dumps(options.manifest()))
        changed = [k for k in mine if previous.get(k) != mine[k]]
        if changed:
            raise StressError(f"--resume: the sweep in {str(out)!r} was run with other {', '.join(changed)}; "
                              f"resume it with the same options or use a new --out")
        csv_path = out / "episodes.csv"
        if csv_path.exists():  # a line cut short by a kill: drop it, so that appended rows start on a new line
            data = csv_path.read_bytes()
            if data and not data.endswith(b"\n"):
                with csv_path.open("r+b") as handle:
                    handle.truncate(data.rfind(b"\n") + 1)
        return read_rows(csv_path)
    prepare_out_dir(out, force=force)
    if force:
        for name in ("episodes.csv", "summary.json"):
            (out / name).unlink(missing_ok=True)
    manifest_path.write_text(json.dumps(options.manifest(), indent=2) + "\n")
    return []


def stress(out_dir, options: SweepOptions, resume: bool = False, force: bool = False,
           progress: bool = True) -> dict:
    """Run (or finish) a sweep into ``out_dir``: ``episodes.csv``, ``summary.json``, figures, worst-K videos.

    Raises:
        StressInterruptedError: on Ctrl-C; every finished episode is on disk and ``resume=True`` finishes the rest.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    workers = options.workers or os.cpu_count() or 1
    if options.backend == "ray":  # refused before any file is written
        _import_ray()
        if options.address:
            _check_ray_address(options.address)
    done = _prepare(out, options, resume, force)
    done_keys = {row_key(row) for row in done}
    wanted = {task.key for task in options.tasks()}
    todo = [task for task in options.tasks() if task.key not in done_keys]
    rows = [row for row in done if row_key(row) in wanted]
    total = len(options.tasks())
    start = time.perf_counter()
    writer = RowWriter(out / "episodes.csv")
    bar = tqdm(total=total, initial=total - len(todo), unit="episode", desc="stress", disable=not progress,
               smoothing=0.1)
    results = _local_results(todo, workers) if options.backend == "local" else _ray_results(
        todo, workers, options.address)
    try:
        for row in results:
            writer.write(row)
            rows.append(row)
            bar.update(1)
    except BaseException as exc:
        if not (isinstance(exc, KeyboardInterrupt) or was_terminated()):  # SIGTERM may surface as another error
            raise
        raise StressInterruptedError(f"interrupted: {len(rows)} of {total} episodes kept in "
                                f"{out / 'episodes.csv'}; run again with --resume to finish") from None
    finally:
        writer.close()
        bar.close()
        results.close()
    sweep_seconds = time.perf_counter() - start
    write_sorted(out / "episodes.csv", rows)
    rows = read_rows(out / "episodes.csv")
    summary = summarize_sweep(rows, options, sweep_seconds, workers, ran=len(todo))
    from armsim.sim.model import load_scene

    contact = float(load_scene().link_radius.max()) + options.config.radius
    summary["figures"] = sweep_figures(rows, out / "figures", options.config.safety_distance, contact)
    summary["videos"] = worst_videos(rows, options, out / "videos", progress=progress)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


# ------------------------------------------------------------------------------------------------ report

def _num(row: dict, key: str) -> float:
    value = row[key]
    return float(value) if value not in ("", None) else math.nan


def _flag(row: dict, key: str) -> bool:
    return row[key] in (True, "true")


SPEED_BINS = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, math.inf)


def _rates(rows: list[dict]) -> dict:
    n = len(rows)
    collisions = sum(_flag(r, "collision") for r in rows)
    intrusions = sum(_num(r, "intrusion") > 0.002 for r in rows)
    return {"episodes": n, "collisions": collisions, "collision_rate": collisions / n if n else None,
            "intrusions_over_2mm": intrusions, "intrusion_rate": intrusions / n if n else None}


def summarize_sweep(rows: list[dict], options: SweepOptions, seconds: float, workers: int, ran: int) -> dict:
    """The sweep's ``summary.json``: rates overall, by fastest speed and by obstacle count, with and without
    avoidance; failures; throughput."""
    good = [r for r in rows if not r["error"]]
    summary = {"options": {**options.manifest(), "episodes": options.episodes, "backend": options.backend,
                           "workers": workers}, "rows": len(rows), "errors": len(rows) - len(good),
               "nonfinite_episodes": sum(_flag(r, "nonfinite") for r in good)}
    for avoidance in (True, False):
        arm = [r for r in good if _flag(r, "avoidance") == avoidance]
        if not arm:
            continue
        by_speed = {}
        for lo, hi in zip(SPEED_BINS[:-1], SPEED_BINS[1:], strict=True):
            chosen = [r for r in arm if lo <= _num(r, "max_speed") < hi]
            if chosen:
                by_speed[f"{lo:g}-{hi:g}"] = _rates(chosen)
        counts = sorted({int(r["n_obstacles"]) for r in arm})
        causes: dict[str, int] = {}
        for r in arm:
            if _flag(r, "collision"):
                causes[r["collision_cause"]] = causes.get(r["collision_cause"], 0) + 1
        clearance = np.array([_num(r, "min_clearance") for r in arm])
        summary["with_avoidance" if avoidance else "without_avoidance"] = {
            **_rates(arm), "by_max_speed": by_speed,
            "by_obstacle_count": {str(c): _rates([r for r in arm if int(r["n_obstacles"]) == c]) for c in counts},
            "collision_causes": causes,
            "min_clearance": float(clearance.min()), "median_min_clearance": float(np.median(clearance)),
            "max_tracking_error_median": float(np.median([_num(r, "max_tracking_error") for r in arm])),
            "relaxed_steps": int(sum(int(r["relaxed_steps"]) for r in arm)),
            "infeasible_steps": int(sum(int(r["infeasible_steps"]) for r in arm)),
            "solver_failures": int(sum(int(r["solver_failures"]) for r in arm)),
        }
    steps = sum(int(round(options.config.duration / 1e-3)) + 1 for _ in range(ran))
    summary["sweep_seconds"] = seconds
    summary["episodes_run_now"] = ran
    summary["episode_steps_per_second_per_core"] = steps / seconds / workers if seconds > 0 and ran else None
    return summary


def sweep_figures(rows: list[dict], fig_dir: Path, d: float, contact: float | None = None) -> dict[str, str]:
    """Clearance histogram; collision and intrusion rates against fastest speed and obstacle count (with and
    without avoidance); tracking error against speed. Returns name -> path relative to the sweep folder."""
    from armsim.sim.figures import _pyplot, _save

    plt = _pyplot()
    fig_dir.mkdir(parents=True, exist_ok=True)
    good = [r for r in rows if not r["error"]]
    arms = [(label, [r for r in good if _flag(r, "avoidance") == avoidance])
            for label, avoidance in (("with avoidance", True), ("without avoidance", False))]
    arms = [(label, arm) for label, arm in arms if arm]
    paths = {}

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for label, arm in arms:
        ax.hist([_num(r, "min_clearance") for r in arm], bins=40, alpha=0.6, label=label)
    ax.axvline(d, color="tab:red", ls="--", label=f"d = {d} m")
    if contact is not None:
        ax.axvline(contact, color="k", ls=":", label=f"contact: link + sphere radius = {contact:g} m")
    ax.set_xlabel("minimum clearance, centre line [m]")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=8)
    paths["clearance_histogram"] = _save(fig, fig_dir / "clearance_histogram.png")

    edges = np.array(SPEED_BINS[:-1] + (max([_num(r, "max_speed") for r in good] + [0.25]),))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
    for label, arm in arms:
        speed = np.array([_num(r, "max_speed") for r in arm])
        count = np.array([int(r["n_obstacles"]) for r in arm])
        hit = np.array([_flag(r, "collision") for r in arm], dtype=float)
        deep = np.array([_num(r, "intrusion") > 0.002 for r in arm], dtype=float)
        mids, coll, intr = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            chosen = (speed >= lo) & (speed < hi)
            if chosen.any():
                mids.append(0.5 * (lo + hi))
                coll.append(hit[chosen].mean())
                intr.append(deep[chosen].mean())
        axes[0].plot(mids, coll, "o-", label=f"collision, {label}")
        axes[0].plot(mids, intr, "s--", label=f"intrusion > 2 mm, {label}")
        counts = sorted(set(count))
        axes[1].plot(counts, [hit[count == c].mean() for c in counts], "o-", label=f"collision, {label}")
        axes[1].plot(counts, [deep[count == c].mean() for c in counts], "s--", label=f"intrusion > 2 mm, {label}")
    axes[0].set_xlabel("fastest obstacle speed [m/s]")
    axes[1].set_xlabel("obstacles")
    axes[0].set_ylabel("fraction of episodes")
    axes[1].legend(fontsize=7)
    paths["collision_rates"] = _save(fig, fig_dir / "collision_rates.png")

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for label, arm in arms:
        ax.semilogy([_num(r, "max_speed") for r in arm], [_num(r, "max_tracking_error") for r in arm], ".",
                    alpha=0.6, label=label)
    ax.set_xlabel("fastest obstacle speed [m/s]")
    ax.set_ylabel("max tracking error [m]")
    ax.legend(fontsize=8)
    paths["tracking_error_vs_speed"] = _save(fig, fig_dir / "tracking_error_vs_speed.png")
    return {name: str(Path(path).relative_to(fig_dir.parent)) for name, path in paths.items()}


def worst_videos(rows: list[dict], options: SweepOptions, video_dir: Path, progress: bool = False) -> list[dict]:
    """Re-run the K episodes with the lowest clearance (with avoidance) and render them; their logs are kept."""
    from armsim.sim.output import save_run
    from armsim.sim.render import check_gl_environment, render_log
    from armsim.sim.run import run_scenario

    candidates = [r for r in rows if not r["error"] and _flag(r, "avoidance")]
    worst = sorted(candidates, key=lambda r: (_num(r, "min_clearance"), int(r["episode"])))[: options.videos]
    if not worst:
        return []
    check_gl_environment()
    made = []
    for row in worst:
        index = int(row["episode"])
        episode = make_episode(options.seed, index, options.config)
        run_options = RunOptions(mode=options.mode, solver=options.solver, qp_solver=options.qp_solver,
                                 controller=options.controller)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_scenario(episode.scenario, run_options,
                                  params=Params(safety_distance=options.config.safety_distance))
        folder = video_dir / f"episode_{index:05d}"
        folder.mkdir(parents=True, exist_ok=True)
        save_run(result, folder)
        render_log(result.log, result.summary, folder / "video.mp4", progress=progress)
        made.append({"episode": index, "min_clearance": _num(row, "min_clearance"),
                     "video": str((folder / "video.mp4").relative_to(video_dir.parent))})
    return made


__all__ = ["COLUMNS", "Episode", "EpisodeTask", "StressConfig", "StressError", "StressInterruptedError", "SweepOptions",
           "make_episode", "run_episode", "stress"]

