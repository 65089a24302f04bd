"""Dynamic-obstacle stress runs: seeded random episodes, run in parallel (local processes or Ray), one CSV row each.

An episode is a whole scenario drawn from ``numpy.random.default_rng([seed, index])``: the same seed gives the same
episodes on any machine and any backend. Each episode runs closed loop (MuJoCo physics by default, solid
obstacles, so a contact is a real collision) and becomes one row of ``episodes.csv``; rows are appended (and
flushed to disk) as episodes finish, so an interrupted sweep keeps every finished episode and ``resume`` runs only
the missing ones.

One module per job: :mod:`.episodes` (the generator), :mod:`.runner` (one episode in a worker) and
:mod:`.metrics` (its row), :mod:`.store` (the CSV), :mod:`.executors` (local pool, Ray), :mod:`.sweep`
(options, folder, the run), :mod:`.report` (summary, figures, the worst episodes' videos).
"""

from armsim.sim.stress.episodes import MOTIONS, PATHS, Episode, StressConfig, make_episode
from armsim.sim.stress.errors import StressError, StressInterruptedError
from armsim.sim.stress.executors import BACKENDS, RAY_CONNECT_TIMEOUT
from armsim.sim.stress.metrics import CAUSE_WINDOW, collision_cause, episode_metrics
from armsim.sim.stress.report import SPEED_BINS, summarize_sweep, sweep_figures, worst_videos
from armsim.sim.stress.runner import EpisodeTask, run_episode, scenario_row
from armsim.sim.stress.store import COLUMNS, NONDETERMINISTIC, RowWriter, read_rows, row_key, write_sorted
from armsim.sim.stress.sweep import SweepOptions, stress

__all__ = [
    "BACKENDS", "CAUSE_WINDOW", "COLUMNS", "MOTIONS", "NONDETERMINISTIC", "PATHS", "RAY_CONNECT_TIMEOUT",
    "SPEED_BINS", "Episode", "EpisodeTask", "RowWriter", "StressConfig", "StressError", "StressInterruptedError",
    "SweepOptions", "collision_cause", "episode_metrics", "make_episode", "read_rows", "row_key", "run_episode",
    "scenario_row", "stress", "summarize_sweep", "sweep_figures", "worst_videos", "write_sorted",
]
