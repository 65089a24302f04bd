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
from armsim.controller.routes import Route, RouteSearch, search_route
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
    from armsim.sim.output import save_run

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
    chain = PlanarChain(scenario.link_lengths)
    limits = PlanLimits.symmetric(chain.n, params, HorizonSettings())
    grid = np.arange(0.0, scenario.duration + 1e-9, ROUTE_STEP)
    centres = obstacle_trajectories(scenario.obstacles, grid)[0].reshape(grid.size, -1, 2)
    points, durations, least = search_route(
        PlanarLinearizer(chain), limits.lower, limits.upper, limits.velocity, limits.acceleration, scenario.q0, grid,
        centres, ROUTE_SETTLE, clearance, np.random.default_rng(seed),
        RouteSearch(ROUTE_ENDS, ROUTE_KEEP, ROUTE_FAR, ROUTE_VIAS, ROUTE_PACE))
    if least < clearance:
        return None, least
    return Route(0.0, points, durations), least


def route_witness(scenario: Scenario, contact: float, options: RunOptions, folder: Path | None,
                  clearance: float) -> tuple[bool, str]:
    """Search a route (:func:`find_route`, keeping ``contact + clearance + ROUTE_MARGIN``) and run the episode in
    physics following it, with the planner's safety distance ``contact + clearance``; the run folder goes to
    ``folder`` if it has zero contacts and keeps the joint limits.

    Returns:
        (found, detail): whether the run is a witness, and what it showed.
    """
    from armsim.sim.run import run_scenario

    params = Params(safety_distance=contact + clearance)
    route, least = find_route(scenario, params, contact + clearance + ROUTE_MARGIN)
    if route is None:
        return False, f"route witness: no route keeps {contact + clearance + ROUTE_MARGIN:.3f} m (best {least:.4f} m)"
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
    detail = (f"route witness (through {len(route.points) - 1} legs, {route.end:.2f} s, predicted least distance "
              f"{least:.4f} m): {s['contact_steps']} contact steps, min clearance {s['min_distance']:.4f} m, max |q| "
              f"{s['max_abs_q']:.3f} rad")
    ok = s["contact_steps"] == 0 and s["joint_limit_violations"] == 0
    if ok:
        keep_certificate(result, folder, detail, changes, params.safety_distance)
    return ok, detail
