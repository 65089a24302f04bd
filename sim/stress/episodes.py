"""The episode generator: seeded random episodes (path, obstacles, start pose) from a StressConfig."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from armsim.controller import Params, PlanarChain, nearest_points
from armsim.controller.errors import InvalidParameterError
from armsim.sim.builtin import get_scenario
from armsim.sim.scenario_file import from_text
from armsim.sim.scenarios import CircularMotion, LinearMotion, Obstacle, Scenario, circle_path, waypoints_at_speed
from armsim.sim.stress.errors import StressError

MOTIONS = ("line", "circle", "waypoints")
PATHS = ("circle", "three-ring", "random-circle")




def range_problems(obstacles, speed) -> list[str]:
    """What is wrong with a sweep's ``(min, max)`` obstacle count and ``(min, max)`` speed [m/s] (any arm)."""
    problems = []
    lo, hi = obstacles
    if not (int(lo) == lo and int(hi) == hi and 1 <= lo <= hi):
        problems.append(f"obstacles={tuple(obstacles)!r} must be whole numbers 1 <= min <= max")
    if not (0 < speed[0] <= speed[1] and math.isfinite(speed[1])):
        problems.append(f"speed={tuple(speed)!r} must satisfy 0 < min <= max [m/s]")
    return problems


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
        scenario: a scenario file's resolved text (``stress --scenario FILE.toml``): its arm, start pose and path
            replace the drawn path, and its ``[controller.params]`` the paper's (:meth:`controller_params`); the
            obstacles are drawn as without it. Empty: none.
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
    scenario: str = ""

    def controller_params(self):
        """The parameters a sweep's controller starts from: the paper's with ``d``, and the base scenario file's
        ``[controller.params]`` (the run's controller and options change them further)."""

        base = Params(safety_distance=self.safety_distance)
        return base.replace(**base_scenario(self.scenario).content["controller"]["params"]) if self.scenario else base

    def __post_init__(self):
        problems = []
        if not (self.duration > 0 and math.isfinite(self.duration)):
            problems.append(f"duration={self.duration!r} must be > 0")
        problems += range_problems(self.obstacles, self.speed)
        if not self.motions or set(self.motions) - set(MOTIONS):
            problems.append(f"motions={self.motions!r}; allowed: {', '.join(MOTIONS)}")
        if not self.paths or set(self.paths) - set(PATHS):
            problems.append(f"paths={self.paths!r}; allowed: {', '.join(PATHS)}")
        if not (self.min_base_distance >= 0 and self.start_clearance >= 0 and self.radius > 0):
            problems.append("min_base_distance and start_clearance must be >= 0, radius > 0")
        if self.scenario and not base_scenario(self.scenario).paper:
            problems.append("scenario: the paper's arm's sweep takes a file with arm.model = 'paper' (an MJCF arm's "
                            "file goes to the any-arm sweep)")
        if problems:
            raise InvalidParameterError("stress config: " + "; ".join(problems))


@lru_cache(maxsize=8)
def base_scenario(text: str):
    """The :class:`~sim.scenario_file.ScenarioFile` of a sweep's base scenario text (read once per process)."""

    return from_text(text, "the sweep's base scenario")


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
    if kind in ("circle", "three-ring"):  # the paper's own (read from their files when first asked for)
        paper = get_scenario("circle-static" if kind == "circle" else "three-ring")
        return paper.path, paper.q0, paper.dq0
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
        seed = np.array(get_scenario("circle-static").q0)  # the paper's posture, turned towards the start point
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
    return waypoints_at_speed(points, times, speed)


def make_episode(seed: int, index: int, config: StressConfig = StressConfig()) -> Episode:
    """Episode ``index`` of the sweep with ``seed``: the same on every machine."""
    rng = np.random.default_rng([int(seed), int(index)])
    lengths = get_scenario("circle-static").link_lengths
    chain = PlanarChain(lengths)
    path_kind = str(rng.choice(config.paths))
    if config.scenario:  # the base scenario's arm, start pose and path; the obstacles drawn below
        base = base_scenario(config.scenario).paper_run()[0]
        path, q0, dq0, lengths, path_kind = base.path, base.q0, base.dq0, base.link_lengths, "scenario"
        chain = PlanarChain(lengths)
    else:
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
                        tuple(float(v) for v in q0), tuple(float(v) for v in dq0), config.duration, lengths)
    return Episode(index, scenario, path_kind, tuple(kinds), tuple(speeds), fastest)
