"""One episode run in a worker: a task, the run, its CSV row (an error is recorded, not raised)."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

from armsim.controller import Params
from armsim.controller.errors import ArmSimError
from armsim.controller.params import DEFAULT_CONTROLLER
from armsim.controller.solvers import DEFAULT_QP_SOLVER
from armsim.sim.run import make_plant, run_scenario
from armsim.sim.scenarios import RunOptions, Scenario, controller_params
from armsim.sim.stress.episodes import StressConfig, make_episode
from armsim.sim.stress.metrics import episode_metrics, stratum
from armsim.sim.stress.store import COLUMNS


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
           "max_speed": round(episode.max_speed, 6),
           "stratum": stratum(len(episode.motions), episode.max_speed)}
    options = RunOptions(mode=task.mode, avoidance=task.avoidance, solver=task.solver, qp_solver=task.qp_solver,
                         controller=task.controller)
    merged = {**scenario_row(episode.scenario, options, task.config.safety_distance,
                             base=task.config.controller_params()), **row}
    return {name: merged[name] for name in COLUMNS}


def scenario_row(scenario: Scenario, options: RunOptions, safety_distance: float = 0.1, base=None) -> dict:
    """Run any scenario as a stress episode: the metric columns of its CSV row (an error is recorded, not raised).
    ``base``: the parameters the controller starts from (default the paper's with ``safety_distance``)."""

    row = {"avoidance": options.avoidance, "solver": options.solver, "controller": options.controller,
           "mode": options.mode,
           "duration": scenario.duration, "n_obstacles": len(scenario.obstacles)}
    start = time.perf_counter()
    try:
        base = base or Params(safety_distance=safety_distance)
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
