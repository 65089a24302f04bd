"""The certifier's route witness: a global way out, for episodes where the planner's runs found none.

The certifier's planner (the predictive controller knowing the obstacles' future) is a sequential QP: it improves
the motion it starts from. Where the way out lies in another basin (fold the arm, turn it past an obstacle's line
while the obstacle is still far, and wait there), none of its settings finds it. Episode 85 of the one-slow-obstacle
sweep's seed 4 is one: thousands of poses keep clear of its sphere's whole path (``scripts/refuge_poses.py``), yet
every planner run collided.

:func:`find_route` searches joint space globally (:func:`~controller.routes.search_route`), knowing the obstacles'
whole true paths (the certifier may):

1. ``ROUTE_ENDS`` random poses within the joint limits (a seeded generator), ranked by how far they stay from every
   obstacle when held from ``ROUTE_SETTLE`` seconds on;
2. each of the ``ROUTE_KEEP`` clearest joined to the start pose straight, and each of the ``ROUTE_FAR`` clearest
   through each of ``ROUTE_VIAS`` random poses whose leg from the start keeps clear, every leg timed within
   ``ROUTE_PACE`` of the joint limits (:mod:`~controller.routes`);
3. the route whose least distance over the whole episode is largest, if it keeps ``clearance``.

Where no one route to a held pose keeps clear (obstacles that come back, or sweep every pose in turn),
:func:`find_timed_route` searches legs and waits in time: a tree of poses reached at rest, each held while it stays
clear, each left at a time of its hold for a random pose or a step aside.

:func:`route_witness` then runs the episode in MuJoCo physics with the predictive controller following that route
(``HorizonSettings.route``, with the obstacles' true future and the planner's safety distance, its distance rows
in force). Zero contacts and the joint limits kept make it a certificate, as a planner run does.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from armsim.controller import Params, PlanarChain
from armsim.controller.predictive import HorizonSettings, PlanarLinearizer, PlanLimits, Predictor
from armsim.controller.routes import Route, RouteSearch, move_time, route_poses, search_route
from armsim.sim.output import save_run
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import RunOptions, Scenario, obstacle_trajectories

#: Random poses tried as places to wait, and how many of the clearest are joined straight and through a pose.
ROUTE_ENDS = 2000
ROUTE_KEEP = 64
ROUTE_FAR = 16
#: Random poses tried to pass through on the way.
ROUTE_VIAS = 256
#: Check step along the episode [s]; poses to wait at are ranked from this time on [s].
ROUTE_STEP = 0.1
ROUTE_SETTLE = 2.0
#: Share of the joint speed and acceleration limits the legs are timed at (the plan follows with some lag).
ROUTE_PACE = 0.8
#: The same for the timed search's legs, which step aside and wait: at the full limits it found 2 more witnesses
#: among the 22 undetermined collision episodes of seed 0's refuge sweep (network), each replayed in physics with
#: no contact (docs/lab_notes/safety_log.md, The witness search).
TIMED_PACE = 1.0
#: Clearance the route keeps beyond the planner's safety distance [m].
ROUTE_MARGIN = 0.01


class TrueFuture(Predictor):
    """The obstacles' true future, read from their motion laws: only the certifier's planner may know it."""

    exact = True

    def __init__(self, obstacles):
        self.obstacles = obstacles

    def predict(self, t, pos, vel, acc, ahead):
        return obstacle_trajectories(self.obstacles, t + np.asarray(ahead))[0]


def keep_certificate(result, folder: Path | None, detail: str, settings: dict, safety_distance: float) -> None:
    """Keep a witness's physics run as the certificate's run folder ``folder`` (none: not kept), its summary
    naming the class, the evidence, the planner's ``settings`` and safety distance [m]."""

    if folder is None:
        return
    folder.mkdir(parents=True, exist_ok=True)
    result.summary["certificate"] = {"class": "avoidable", "detail": detail, "settings": settings,
                                     "safety_distance": safety_distance}
    save_run(result, folder)


def find_route(scenario: Scenario, params: Params, clearance: float, seed: int = 0) -> tuple[Route | None, float]:
    """The clearest route from the episode's start pose that keeps ``clearance`` [m] from every obstacle's true
    path for the whole episode (see the module's description), and its least distance [m]; None if none keeps
    it (the distance is then the best found)."""
    kinematics, limits, grid, centres = _search_space(scenario, params)
    return held_route(kinematics, limits.lower, limits.upper, limits.velocity, limits.acceleration, scenario.q0,
                      grid, centres, clearance, seed)


def held_route(kinematics, lower, upper, velocity, acceleration, q0, grid, centres, clearance: float,
               seed: int = 0) -> tuple[Route | None, float]:
    """The route witness's search on any arm's ``kinematics`` (:func:`~controller.routes.search_route` with the
    witness's tries): the clearest route from ``q0`` (at rest at ``grid[0]``) to a pose held to the end that keeps
    ``clearance`` [m] from the obstacles' course ``centres`` (T, K, dim) at every time of ``grid``, and its least
    distance [m]; None if none keeps it (the distance is then the best found)."""
    points, durations, least = search_route(
        kinematics, lower, upper, velocity, acceleration, q0, grid, centres, ROUTE_SETTLE, clearance,
        np.random.default_rng(seed), RouteSearch(ROUTE_ENDS, ROUTE_KEEP, ROUTE_FAR, ROUTE_VIAS, ROUTE_PACE))
    if least < clearance:
        return None, least
    return Route(0.0, points, durations), least


def timed_route(scenario: Scenario, params: Params, clearance: float, seed: int = 0) -> Route | None:
    """:func:`find_timed_route` on an episode of the paper's arm: from its start pose, against its obstacles' true
    paths, keeping ``clearance`` [m] within the plan's limits."""
    kinematics, limits, grid, centres = _search_space(scenario, params)
    return find_timed_route(kinematics, limits.lower, limits.upper, limits.velocity, limits.acceleration,
                            scenario.q0, grid, centres, clearance, np.random.default_rng(seed), pace=TIMED_PACE)


def _search_space(scenario: Scenario, params: Params):
    """What the route searches on the paper's arm search in: its kinematics, the plan's limits, the check times of
    the episode and the obstacles' true centres then (T, K, 2)."""
    chain = PlanarChain(scenario.link_lengths)
    limits = PlanLimits.symmetric(chain.n, params, HorizonSettings())
    grid = np.arange(0.0, scenario.duration + 1e-9, ROUTE_STEP)
    centres = obstacle_trajectories(scenario.obstacles, grid)[0].reshape(grid.size, -1, 2)
    return PlanarLinearizer(chain), limits, grid, centres


#: Legs the timed search tries before it gives up, and the share of them aimed at a random pose anywhere within
#: the limits (the rest at one near the pose it leaves: a step aside).
TIMED_TRIES = 20_000
TIMED_GLOBAL = 0.5
#: How far a step aside may go in each joint [rad].
TIMED_STEP = 0.8


def first_contact(kinematics, poses: np.ndarray, centres: np.ndarray, clearance: float) -> int:
    """The index of the first of ``poses`` (T, n), each at its time's obstacle centres ``centres`` (T, K, dim), that
    comes within ``clearance`` [m] of an obstacle; T if none does."""
    lin = kinematics.linearize(np.ascontiguousarray(poses), np.ascontiguousarray(centres), clearance)
    return int(lin.knot.min()) if lin.knot.size else poses.shape[0]


def find_timed_route(kinematics, lower, upper, velocity, acceleration, q0, grid, centres, clearance: float,
                     rng: np.random.Generator, tries: int = TIMED_TRIES, pace: float = ROUTE_PACE) -> Route | None:
    """A route from ``q0`` (at rest at ``grid[0]``) that keeps ``clearance`` [m] from the obstacles' course
    ``centres`` (T, K, dim) at every time of ``grid`` (T,) [s]: rest-to-rest legs (:mod:`~controller.routes`,
    timed within ``pace`` of the limits), each leaving its pose at a time of the grid while that pose is still
    clear, and waits between them; none if ``tries`` legs find none.

    A tree search in joint space and time: each node is a pose reached at rest at some time, and how long it may
    be held clear from then on; a leg leaves a node (the latest-held one, or one at random) at a random time within
    its hold, for a random pose anywhere within the limits or a step aside, and makes a new node if every pose of
    the leg and its arrival keep clear. A node held clear to the grid's end ends the search.
    """

    q0, lower, upper = (np.asarray(a, dtype=float) for a in (q0, lower, upper))
    speed, push = pace * np.asarray(velocity, dtype=float), pace * np.asarray(acceleration, dtype=float)
    T, step = grid.size, float(grid[1] - grid[0]) if grid.size > 1 else 1.0
    hold = first_contact(kinematics, np.repeat(q0[None], T, axis=0), centres, clearance)
    nodes = [(0, q0, hold, -1, 0.0, 0)]  # (arrival index, pose, hold end, parent, leg duration, departure index)
    if hold >= T:
        return Route(float(grid[0]), np.stack([q0, q0]), np.array([max(float(grid[-1] - grid[0]), 1e-3)]))
    if hold == 0:  # the start pose itself is too near: no leg can leave it clear
        return None
    best = 0
    for _ in range(tries):
        parent = best if rng.random() < 0.5 else int(rng.integers(len(nodes)))
        arrival, q, until = nodes[parent][0], nodes[parent][1], nodes[parent][2]  # clear from arrival to until
        leave = int(rng.integers(arrival, until))
        if rng.random() < TIMED_GLOBAL:
            target = rng.uniform(lower, upper)
        else:
            target = np.clip(q + rng.uniform(-TIMED_STEP, TIMED_STEP, q.size), lower, upper)
        duration = max(float(move_time((target - q)[None], speed, push)[0]), 1e-3)
        end = min(T, leave + int(np.ceil(duration / step)) + 1)
        leg = route_poses(np.stack([q, target])[None], np.array([[duration]]), grid[leave:end] - grid[leave])[0]
        if first_contact(kinematics, leg, centres[leave:end], clearance) < leg.shape[0]:
            continue
        if end >= T:  # the leg itself reaches the end clear
            nodes.append((T, target, T, parent, duration, leave))
            return _timed_route(nodes, len(nodes) - 1, grid)
        held = end - 1 + first_contact(kinematics, np.repeat(target[None], T - end + 1, axis=0), centres[end - 1:],
                                       clearance)
        nodes.append((end - 1, target, held, parent, duration, leave))
        if held > nodes[best][2]:
            best = len(nodes) - 1
        if held >= T:
            return _timed_route(nodes, len(nodes) - 1, grid)
    return None


def _timed_route(nodes: list, last: int, grid: np.ndarray) -> Route:
    """The route of :func:`find_timed_route`'s nodes from the first to ``last``: each wait, then each leg."""
    chain = []
    while last > 0:
        chain.append(nodes[last])
        last = nodes[last][3]
    points, durations, now = [nodes[0][1]], [], float(grid[0])
    for _, pose, _, _, duration, leave in reversed(chain):
        wait = float(grid[leave]) - now
        if wait > 1e-3:
            points.append(points[-1])
            durations.append(wait)
        points.append(pose)
        durations.append(duration)
        now = float(grid[leave]) + duration
    if float(grid[-1]) - now > 1e-3:
        points.append(points[-1])
        durations.append(float(grid[-1]) - now)
    return Route(float(grid[0]), np.stack(points), np.array(durations))


def route_witness(scenario: Scenario, contact: float, options: RunOptions, folder: Path | None,
                  clearance: float) -> tuple[bool, str]:
    """Search a route (:func:`find_route`, keeping ``contact + clearance + ROUTE_MARGIN``) and run the episode in
    physics following it, with the planner's safety distance ``contact + clearance``; the run folder goes to
    ``folder`` if it has zero contacts and keeps the joint limits.

    Returns:
        (found, detail): whether the run is a witness, and what it showed.
    """

    params = Params(safety_distance=contact + clearance)
    keep = contact + clearance + ROUTE_MARGIN
    route, least = find_route(scenario, params, keep)
    what = "route"
    if route is None:  # no one route to a pose held to the end: legs and waits, searched in time
        route, what = timed_route(scenario, params, keep), "timed route"
        if route is None:
            return False, (f"route witness: no route keeps {keep:.3f} m (best {least:.4f} m), nor a timed route in "
                           f"{TIMED_TRIES} legs")
        least = keep
    # No band term: the route is the way out, chosen for the whole episode (the band keeps one open locally).
    changes = {"route": [list(map(float, p)) for p in route.points],
               "route_durations": [float(t) for t in route.durations], "band_weight": 0.0}
    settings = HorizonSettings(route=tuple(map(tuple, changes["route"])),
                               route_durations=tuple(changes["route_durations"]), band_weight=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_scenario(scenario, options, params=params, predictor=TrueFuture(scenario.obstacles),
                              settings=settings)
    s = result.summary
    detail = (f"{what} witness (through {len(route.points) - 1} legs, {route.end:.2f} s, predicted least distance "
              f"{'at least ' if what == 'timed route' else ''}{least:.4f} m): {s['contact_steps']} contact steps, "
              f"min clearance {s['min_distance']:.4f} m, max |q| {s['max_abs_q']:.3f} rad")
    ok = s["contact_steps"] == 0 and s["joint_limit_violations"] == 0
    if ok:
        keep_certificate(result, folder, detail, changes, params.safety_distance)
    return ok, detail
