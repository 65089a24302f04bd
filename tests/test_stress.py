"""Stress runs: seeded random episodes, safety when constraints conflict, sweeps that resume and scale out."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from armsim.controller import PAPER_LINK_LENGTHS, ObstacleState, Params, PathSample, PlanarChain, build_qp, make_solver
from armsim.controller.solvers.qpsolvers_ import minimum_obstacle_violation
from armsim.sim.builtin import SCENARIOS
from armsim.sim.cli import main
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import Obstacle, RunOptions, WaypointMotion
from armsim.sim.stress import (
    COLUMNS,
    NONDETERMINISTIC,
    EpisodeTask,
    StressConfig,
    SweepOptions,
    make_episode,
    read_rows,
    run_episode,
    scenario_row,
    stress,
)

CAUSES = ("no_avoidance", "cornered_at_joint_limit", "trapped", "outrun", "solver_lag", "unexplained")
SAFE_CONFIG = StressConfig(duration=6.0, obstacles=(1, 1), speed=(0.005, 0.05), min_base_distance=0.15)


def _deterministic(rows):
    return [{k: v for k, v in row.items() if k not in NONDETERMINISTIC} for row in rows]


# ------------------------------------------------------------------------------------------------ generator

def test_waypoint_motion_passes_its_points_with_consistent_derivatives():
    motion = WaypointMotion(((0.0, 0.0), (0.3, 0.1), (0.2, 0.5), (-0.1, 0.4)), (0.0, 2.0, 5.0, 7.0))
    pos, _, _ = motion.trajectory(np.array(motion.times))
    np.testing.assert_allclose(pos, np.array(motion.points), atol=1e-12)
    t = np.linspace(0.01, 8.0, 400)  # past the last point too (straight on)
    step = 1e-6
    p_plus, v_plus, _ = motion.trajectory(t + step)
    p_minus, v_minus, _ = motion.trajectory(t - step)
    _, vel, acc = motion.trajectory(t)
    away = np.min(np.abs(t[:, None] - np.array(motion.times)[None]), axis=1) > 1e-3  # acc jumps at knots
    np.testing.assert_allclose((p_plus - p_minus) / (2 * step), vel, atol=1e-6)
    np.testing.assert_allclose(((v_plus - v_minus) / (2 * step))[away], acc[away], atol=1e-4)


def test_same_seed_same_episodes_and_every_episode_respects_the_config():
    chain = PlanarChain(PAPER_LINK_LENGTHS)
    config = StressConfig(duration=8.0)
    times = np.arange(0, config.duration, 0.01)
    kinds, paths = set(), set()
    for index in range(40):
        a, b = make_episode(7, index, config), make_episode(7, index, config)
        assert a == b
        episode = a
        count = len(episode.scenario.obstacles)
        assert config.obstacles[0] <= count <= config.obstacles[1]
        assert all(config.speed[0] <= s <= config.speed[1] for s in episode.speeds)
        assert episode.max_speed <= config.speed[1] * (1 + 1e-3)
        state = chain.state(np.array(episode.scenario.q0), np.zeros(4))
        start = episode.scenario.path.trajectory([0.0])[0][0]
        # The arm starts on its path (the paper's own q(0) is given to four digits: 3e-5 m off).
        np.testing.assert_allclose(state.ee, start, atol=1e-9 if episode.path == "random-circle" else 1e-4)
        assert np.abs(episode.scenario.q0).max() < 2.0
        for obstacle in episode.scenario.obstacles:
            assert obstacle.solid
            pos = obstacle.motion.trajectory(times)[0]
            assert np.linalg.norm(pos, axis=1).min() >= config.min_base_distance
            from armsim.controller import nearest_points

            assert nearest_points(state.points, pos[:1]).distance.min() >= config.safety_distance + 0.02
        kinds.update(episode.motions)
        paths.add(episode.path)
    assert kinds == {"line", "circle", "waypoints"} and paths == {"circle", "three-ring", "random-circle"}
    assert make_episode(8, 0, config) != make_episode(7, 0, config)


@pytest.mark.parametrize("field,value", [("obstacles", (0, 2)), ("speed", (0.1, 0.05)), ("motions", ("zigzag",)),
                                         ("duration", -1.0)])
def test_bad_stress_config_is_refused(field, value):
    from armsim.controller.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match=field):
        StressConfig(**{field: value})


# ------------------------------------------------------------------------------------------------ safety first

def _squeeze_qp():
    """Link 2 with an obstacle 0.1 m away closing at 1 m/s: no ddq within the bounds meets its row (the paper's
    rows: the reactive controller's rows never ask more than the bounds give, tests/test_joint_limits.py)."""
    chain, params = PlanarChain(PAPER_LINK_LENGTHS), Params().for_controller("paper")
    q = np.array(SCENARIOS["circle-static"].q0)
    state = chain.state(q, np.zeros(4))
    direction = (state.points[2] - state.points[1]) / np.linalg.norm(state.points[2] - state.points[1])
    normal = np.array([-direction[1], direction[0]])
    centre = 0.5 * (state.points[1] + state.points[2]) + 0.1 * normal
    obstacles = ObstacleState(centre[None], -1.0 * normal[None], np.zeros((1, 2)))
    qp, _, _ = build_qp(state, q, PathSample(state.ee, np.zeros(2), np.zeros(2)), obstacles, params)
    return qp, params


@pytest.mark.parametrize("solver", ["qp", "rnn"])
def test_infeasible_obstacle_rows_keep_the_bounds_and_minimise_the_violation(solver):
    qp, params = _squeeze_qp()
    least = minimum_obstacle_violation(qp)
    assert least > 1.0  # really infeasible
    controller_solver = make_solver(solver, params, "daqp")
    for _ in range(100):  # the network carries its state over steps; the exact QP gets it at once
        result = controller_solver.solve(qp)
    assert np.all(np.isfinite(result.ddq))
    assert np.all(result.ddq >= qp.lo - 1e-9) and np.all(result.ddq <= qp.hi + 1e-9)
    assert result.infeasible and result.status == "infeasible"
    assert result.obstacle_violation == pytest.approx(least, rel=1e-6)


def _blocked_path_scenario():
    """The paper's circle, an obstacle that comes up from below, sits on the path's bottom, then leaves."""
    base = SCENARIOS["circle-static"]
    motion = WaypointMotion(((0.647, -0.12), (0.647, 0.19), (0.652, 0.205), (0.95, -0.25)), (0.0, 5.0, 10.0, 13.0))
    return base.with_changes(name="blocked-path", obstacles=(Obstacle(motion),), duration=18.0)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["rnn", "qp"])
def test_blocked_path_relaxes_tracking_keeps_safety_and_recovers(solver):
    from armsim.sim.run import run_scenario

    scenario = _blocked_path_scenario()
    result = run_scenario(scenario, RunOptions(solver=solver, qp_solver="daqp", controller="reactive"))
    log, summary = result.log, result.summary
    t = log["t"]
    error = np.linalg.norm(log["ee"] - log["ee_des"], axis=1)
    blocked = (t > 7.0) & (t < 11.0)
    assert error[blocked].max() > 0.03  # the path really was blocked: the tip left it
    assert log["tracking_relaxed"][blocked].sum() > 500
    assert summary["min_distance"] >= 0.1 - 0.002
    assert summary["contact_steps"] == 0 and summary["joint_limit_violations"] == 0
    assert error[t > 15.0].max() < 3e-3  # tracking is back once the obstacle has passed


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["rnn", "qp"])
def test_obstacle_too_fast_to_flee_is_a_recorded_collision(solver):
    base = SCENARIOS["circle-static"]
    chain = PlanarChain(base.link_lengths)
    points = chain.state(np.array(base.q0), np.zeros(4)).points
    target = 0.5 * (points[1] + points[2])
    along = (points[2] - points[1]) / np.linalg.norm(points[2] - points[1])
    from armsim.sim.scenarios import LinearMotion

    speed = -2.0 * np.array([-along[1], along[0]])  # 2 m/s (200x the paper's) at link 2, arriving at t = 0.3 s
    motion = LinearMotion(tuple(target - 0.3 * speed), tuple(speed))
    scenario = base.with_changes(name="bullet", obstacles=(Obstacle(motion),), duration=1.0)
    row = scenario_row(scenario, RunOptions(solver=solver, qp_solver="daqp"))
    assert row["error"] == "" and row["nonfinite"] is False
    assert row["collision"] is True and row["contact_steps"] > 0
    assert 0.25 < row["first_contact_time"] < 0.35
    assert row["min_clearance"] < 0.085  # link radius + sphere radius: they touched
    assert "rows_infeasible" in row["collision_conditions"]
    assert row["collision_cause"] == "outrun"  # infeasible while still far: too fast to brake
    assert 0.25 < row["infeasible_since"] <= row["first_contact_time"] + 1e-9 and row["joints_at_limit"] == ""
    assert row["pre_contact_min_clearance"] >= row["min_clearance"]
    assert row["infeasible_steps"] > 0 and row["max_obstacle_violation"] > 0


# ------------------------------------------------------------------------------------------------ sweeps

@pytest.mark.slow
@pytest.mark.parametrize("solver", ["rnn", "qp"])
def test_one_slow_obstacle_never_collides_nor_intrudes_over_100_episodes(tmp_path, solver):
    options = SweepOptions(episodes=100, seed=1, workers=2, solver=solver, videos=0, config=SAFE_CONFIG)
    summary = stress(tmp_path / "sweep", options, progress=False)
    rows = read_rows(tmp_path / "sweep" / "episodes.csv")
    assert len(rows) == 100 and summary["errors"] == 0 and summary["nonfinite_episodes"] == 0
    assert [int(r["episode"]) for r in rows] == list(range(100))
    assert all(float(r["max_speed"]) <= 0.05 + 1e-6 for r in rows)
    assert not [r["episode"] for r in rows if r["collision"] == "true"]
    worst = min(float(r["min_clearance"]) for r in rows)
    # The default (refuge) controller's 1 kHz loop follows its plan; its worst here was 2.4 mm inside d (network)
    assert worst >= 0.1 - 0.003, worst
    assert all(int(r["joint_limit_violations"]) == 0 for r in rows)
    assert summary["with_avoidance"]["collisions"] == 0


@pytest.fixture(scope="module")
def crowded_sweep(tmp_path_factory):
    """Up to 5 obstacles at up to 0.2 m/s, with the baseline, and the worst episode re-run with video."""
    out = tmp_path_factory.mktemp("crowded") / "sweep"
    options = SweepOptions(episodes=12, seed=5, workers=2, baseline=True, videos=1,
                           config=StressConfig(duration=4.0))
    return out, options, stress(out, options, progress=False)


@pytest.mark.slow
def test_many_fast_obstacles_no_crash_no_nan_and_every_collision_explained(crowded_sweep):
    out, _, summary = crowded_sweep
    rows = read_rows(out / "episodes.csv")
    assert len(rows) == 24 and summary["errors"] == 0 and summary["nonfinite_episodes"] == 0
    assert {int(r["n_obstacles"]) for r in rows} - {1, 2, 3, 4, 5} == set()
    for row in rows:
        assert set(row) == set(COLUMNS)
        assert row["error"] == "" and row["nonfinite"] == "false"
        nominal = int(row["n_obstacles"]) <= 2 and float(row["max_speed"]) <= 0.1
        assert row["stratum"] == ("nominal" if nominal else "hard")
        assert float(row["pre_contact_min_clearance"]) >= float(row["min_clearance"])
        if row["collision"] == "true":
            assert row["collision_cause"] in CAUSES and row["first_contact_time"] != ""
            assert float(row["infeasible_since"]) <= float(row["first_contact_time"]) + 1e-9
            assert (row["collision_cause"] == "cornered_at_joint_limit") == (
                row["avoidance"] == "true" and row["joints_at_limit"] != "")
        else:
            assert row["collision_cause"] == "" and float(row["pre_contact_min_clearance"]) == float(
                row["min_clearance"])
    with_rows = [r for r in rows if r["avoidance"] == "true"]
    without = [r for r in rows if r["avoidance"] == "false"]
    assert all("no_avoidance" in r["collision_cause"] for r in without if r["collision"] == "true")
    hits = sum(r["collision"] == "true" for r in with_rows), sum(r["collision"] == "true" for r in without)
    assert hits[0] < hits[1]  # avoidance prevents collisions
    assert summary["with_avoidance"]["collisions"] == hits[0] and summary["without_avoidance"]["collisions"] == hits[1]
    for arm in ("with_avoidance", "without_avoidance"):
        assert sum(v["episodes"] for v in summary[arm]["by_stratum"].values()) == 12
        assert sum(summary[arm]["collision_causes"].values()) == summary[arm]["collisions"]
        assert sum(v["episodes"] for v in summary[arm]["by_max_speed"].values()) == 12
        assert sum(v["episodes"] for v in summary[arm]["by_obstacle_count"].values()) == 12


@pytest.mark.slow
def test_sweep_figures_and_worst_episode_video(crowded_sweep):
    import imageio.v2 as imageio

    out, options, summary = crowded_sweep
    for name in ("clearance_histogram", "collision_rates", "tracking_error_vs_speed"):
        path = out / summary["figures"][name]
        assert path.is_file() and path.stat().st_size > 5000
    rows = [r for r in read_rows(out / "episodes.csv") if r["avoidance"] == "true"]
    worst = min(rows, key=lambda r: float(r["min_clearance"]))
    (video,) = summary["videos"]
    assert video["episode"] == int(worst["episode"])
    with imageio.get_reader(out / video["video"]) as reader:
        assert sum(1 for _ in reader) == pytest.approx(options.config.duration * 30, abs=1)
    # The re-run is the same episode: its log has the sweep's clearance.
    rerun = json.loads((out / video["video"]).with_name("summary.json").read_text())
    assert rerun["min_distance"] == pytest.approx(float(worst["min_clearance"]), abs=1e-9)


@pytest.mark.slow
def test_same_seed_same_rows_across_runs_and_backends(tmp_path):
    pytest.importorskip("ray")
    config = StressConfig(duration=1.5)
    local = [stress(tmp_path / name, SweepOptions(episodes=6, seed=11, workers=2, videos=0, config=config),
                    progress=False) for name in ("a", "b")]
    ray_summary = stress(tmp_path / "ray", SweepOptions(episodes=6, seed=11, workers=2, videos=0, config=config,
                                                         backend="ray"), progress=False)
    rows = {name: _deterministic(read_rows(tmp_path / name / "episodes.csv")) for name in ("a", "b", "ray")}
    assert len(rows["a"]) == 6
    assert rows["a"] == rows["b"] == rows["ray"]
    assert local[0]["rows"] == ray_summary["rows"] == 6


#: Episodes of the interrupted sweep: enough that the rest cannot all finish between the second row and the signal.
SWEEP_EPISODES = 30


def _as_in_a_terminal() -> None:
    """In the child: SIGINT as a foreground process in a terminal has it. A test run started in the background of
    a non-interactive shell inherits SIGINT ignored, and then Ctrl-C never reaches the sweep."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_sweep(out, *extra):
    args = [sys.executable, "-m", "armsim.sim.cli", "stress", "--episodes", str(SWEEP_EPISODES), "--seed", "4",
            "--workers", "1",
            "--duration", "2", "--videos", "0", "--quiet", "--out", str(out), *extra]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_as_in_a_terminal)


def _wait_for_rows(path, count, process, timeout=240):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and len(path.read_text().splitlines()) - 1 >= count:
            return
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    raise AssertionError("the sweep did not get going")


@pytest.fixture(scope="module")
def reference_sweep(tmp_path_factory):
    """The sweep that :func:`_start_sweep` runs, uninterrupted (one for every way of interrupting it)."""
    reference = tmp_path_factory.mktemp("reference")
    stress(reference, SweepOptions(episodes=SWEEP_EPISODES, seed=4, workers=1, videos=0,
                                   config=StressConfig(duration=2.0)), progress=False)
    return reference


@pytest.mark.slow
@pytest.mark.parametrize("how", ["kill", "ctrl-c", "sigterm"])
def test_interrupted_sweep_keeps_its_rows_and_resume_finishes_it(tmp_path, how, reference_sweep):
    reference = reference_sweep
    out = tmp_path / "interrupted"
    process = _start_sweep(out)
    _wait_for_rows(out / "episodes.csv", 2, process)
    if how == "sigterm":
        os.kill(process.pid, signal.SIGTERM)  # the parent only, as `kill PID` does
    else:
        os.killpg(process.pid, signal.SIGKILL if how == "kill" else signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    kept = read_rows(out / "episodes.csv")
    assert 2 <= len(kept) < SWEEP_EPISODES
    if how in ("ctrl-c", "sigterm"):
        assert process.returncode == (130 if how == "ctrl-c" else 143)
        assert "interrupted" in stderr and "--resume" in stderr and "Traceback" not in stderr
    resumed = _start_sweep(out, "--resume")
    _, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes_run_now"] == SWEEP_EPISODES - len(kept)  # nothing redone
    assert _deterministic(read_rows(out / "episodes.csv")) == _deterministic(read_rows(reference / "episodes.csv"))


# ------------------------------------------------------------------------------------------------ bad input

def _one_line(capsys, code, *fragments):
    assert code not in (0, None)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for fragment in fragments:
        assert fragment in err[0], err[0]


@pytest.mark.parametrize("args,fragments", [
    (["--episodes", "0"], ["--episodes 0", ">= 1"]),
    (["--episodes", "-3"], ["--episodes -3"]),
    (["--episodes", "2", "--backend", "slurm"], ["--backend 'slurm'", "local, ray"]),
    (["--episodes", "2", "--workers", "0"], ["--workers 0"]),
    (["--episodes", "2", "--solver", "qp", "--qp-solver", "nosuch"], ["nosuch", "installed"]),
    (["--episodes", "2", "--obstacles", "3", "1"], ["obstacles"]),
])
def test_bad_stress_options_are_one_clear_line(tmp_path, capsys, args, fragments):
    out = tmp_path / "out"
    _one_line(capsys, main(["stress", "--out", str(out), "--videos", "0", *args]), *fragments)
    assert not out.exists()


def test_existing_sweep_folder_needs_resume_or_force(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    _one_line(capsys, main(["stress", "--episodes", "1", "--out", str(out), "--videos", "0", "--quiet"]),
              "not empty", "--force")
    _one_line(capsys, main(["stress", "--episodes", "1", "--out", str(out), "--videos", "0", "--resume"]),
              "no sweep")
    assert (out / "mine.txt").read_text() == "keep me"


def test_resume_with_other_options_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    common = ["stress", "--episodes", "1", "--duration", "0.2", "--out", str(out), "--videos", "0", "--quiet"]
    assert main(common) == 0
    capsys.readouterr()
    _one_line(capsys, main([*common, "--resume", "--seed", "9"]), "seed", "same options")


def test_ray_missing_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as if not installed
    out = tmp_path / "out"
    _one_line(capsys, main(["stress", "--episodes", "1", "--backend", "ray", "--out", str(out), "--videos", "0"]),
              "Ray", '.[cluster]')
    assert not out.exists()


def test_unreachable_ray_address_fails_fast(tmp_path, capsys):
    pytest.importorskip("ray")
    start = time.monotonic()
    code = main(["stress", "--episodes", "1", "--backend", "ray", "--address", "127.0.0.1:9", "--out",
                 str(tmp_path / "out"), "--videos", "0", "--quiet"])
    assert time.monotonic() - start < 15
    _one_line(capsys, code, "cannot reach", "127.0.0.1:9")


def test_episode_row_has_every_column_in_order():
    row = run_episode(EpisodeTask(3, 0, StressConfig(duration=0.3)))
    assert list(row) == list(COLUMNS)
    assert row["error"] == "" and row["wall_time"] > 0 and row["seed"] == 3


def test_resume_drops_a_row_cut_short_and_redoes_only_that_episode(tmp_path):
    config = StressConfig(duration=0.3)
    reference, out = tmp_path / "reference", tmp_path / "cut"
    stress(reference, SweepOptions(episodes=3, seed=2, workers=1, videos=0, config=config), progress=False)
    stress(out, SweepOptions(episodes=3, seed=2, workers=1, videos=0, config=config), progress=False)
    lines = (out / "episodes.csv").read_text().splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines[:3]) + lines[3][:25])  # killed while writing the last row
    summary = stress(out, SweepOptions(episodes=3, seed=2, workers=1, videos=0, config=config), resume=True,
                     progress=False)
    assert summary["episodes_run_now"] == 1
    assert _deterministic(read_rows(out / "episodes.csv")) == _deterministic(read_rows(reference / "episodes.csv"))


def test_a_sweep_of_the_older_columns_resumes_and_gains_the_task_figures(tmp_path):
    """A sweep written before ``on_path_fraction`` resumes: its rows are kept with the new column empty, the file
    gets this version's header before rows are appended, and the episodes run now have the figure (the share of
    steps with the tip within 5 mm of its path, which a run's own log gives again)."""
    import csv

    from armsim.sim.stress.metrics import ON_PATH
    from armsim.sim.stress.store import COLUMNS

    config = StressConfig(duration=0.3)
    out = tmp_path / "old"
    stress(out, SweepOptions(episodes=3, seed=2, workers=1, videos=0, config=config), progress=False)
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert all(0.0 <= float(r["on_path_fraction"]) <= 1.0 for r in rows)
    with open(out / "episodes.csv", "w", newline="") as handle:  # as the earlier version wrote it, one row short
        writer = csv.DictWriter(handle, fieldnames=COLUMNS[:-1], lineterminator="\n", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows[:2])
    summary = stress(out, SweepOptions(episodes=3, seed=2, workers=1, videos=0, config=config), resume=True,
                     progress=False)
    assert summary["episodes_run_now"] == 1
    again = list(csv.DictReader(open(out / "episodes.csv")))
    assert tuple(again[0]) == COLUMNS
    assert [r["on_path_fraction"] for r in again] == ["", "", rows[2]["on_path_fraction"]]
    # The figure from the episode's own run: the share of its steps within ON_PATH of the path.
    from armsim.sim.stress.episodes import make_episode

    episode = make_episode(2, 2, config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_scenario(episode.scenario, RunOptions(controller=SweepOptions(episodes=1).controller),
                           params=config.controller_params()).log
    error = np.linalg.norm(log["ee"] - log["ee_des"], axis=1)
    assert float(again[2]["on_path_fraction"]) == pytest.approx(np.mean(error <= ON_PATH), abs=1e-6)
    assert summary["with_avoidance"]["task"]["collision_free_episodes"] <= 1  # only the row that has the figure
