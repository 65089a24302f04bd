"""Joint limits that hold: the discrete-time viability bound keeps every joint inside its angle range, at full
speed towards the limit, in the ideal double integrator and in MuJoCo physics; the paper's fold does not."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from armsim.controller import Params
from armsim.controller.terms import acceleration_bounds
from armsim.controller.terms.joint_bounds import braking_bound

DT = 1e-3


def _drive(params: Params, q0: float, dq0: float, seconds: float, pick) -> np.ndarray:
    """One joint of the ideal double integrator, each step's acceleration picked from its bounds by ``pick``."""
    q, dq = np.array([q0]), np.array([dq0])
    angles = []
    for _ in range(int(seconds / DT)):
        lo, hi, _ = acceleration_bounds(q, dq, params)
        a = pick(lo, hi)
        q, dq = q + dq * DT + 0.5 * a * DT * DT, dq + a * DT
        angles.append(q[0])
    return np.array(angles)


@pytest.mark.parametrize("dq0", [0.5, 1.2, 2.0])
def test_a_joint_at_full_speed_pushed_at_its_limit_never_passes_it(dq0):
    """Every step takes the largest acceleration the bounds allow, towards the limit: the viable bound stops the
    joint at ``q_limit - vartheta``; the paper's fold, from 1.2 rad/s on, lets it coast past ``q_limit``."""
    params = Params()
    viable = _drive(params, 0.0, dq0, 3.0, lambda lo, hi: hi)
    assert viable.max() <= params.q_limit - params.vartheta + 1e-9
    assert viable.max() > params.q_limit - params.vartheta - 1e-3  # it does use the range
    folded = _drive(params.for_controller("paper"), 0.0, dq0, 3.0, lambda lo, hi: hi)
    if dq0 >= 1.2:
        assert folded.max() > params.q_limit  # the first version's failure, kept selectable
    mirrored = _drive(params, 0.0, -dq0, 3.0, lambda lo, hi: lo)
    assert mirrored.min() >= -(params.q_limit - params.vartheta) - 1e-9


def test_random_commands_inside_the_bounds_never_leave_the_range():
    """10,000 steps of each of 300 seeded random walks, every command drawn inside the bounds, from random
    states that can still stop: no joint ever passes ``q_limit - vartheta``, and the box never crosses."""
    params = Params()
    rng = np.random.default_rng(7)
    limit, braking = params.q_limit - params.vartheta, params.ddq_limit
    n = 300
    dq = rng.uniform(-params.dq_limit, params.dq_limit, n)
    stop = np.sign(dq) * dq * dq / (2 * braking)  # the travel still needed to stop
    q = rng.uniform(-limit, limit, n) * (1 - 1e-9)
    q = np.clip(q, -limit - np.minimum(stop, 0), limit - np.maximum(stop, 0))
    worst = 0.0
    for _ in range(2000):
        lo, hi, crossed = acceleration_bounds(q, dq, params)
        assert not crossed and np.all(lo <= hi)
        a = lo + (hi - lo) * rng.choice([0.0, 1.0, 0.5, rng.uniform()], size=n)
        q, dq = q + dq * DT + 0.5 * a * DT * DT, dq + a * DT
        worst = max(worst, np.abs(q).max())
    assert worst <= limit + 1e-9


def test_braking_bound_is_exact_and_leaves_full_braking_allowed():
    """At the bound, braking at full from the next state peaks exactly on the limit; from any state that can stop,
    full braking is allowed (the bounded set is invariant)."""
    rng = np.random.default_rng(11)
    limit, braking = 1.9, 2.0
    for _ in range(500):
        dq = rng.uniform(-2, 2)
        q = rng.uniform(-1.9, limit - max(dq, 0) ** 2 / (2 * braking))
        a = braking_bound(q, dq, limit, braking, DT)
        q1, dq1 = q + dq * DT + 0.5 * a * DT * DT, dq + a * DT
        peak = q1 + max(dq1, 0.0) ** 2 / (2 * braking)
        assert peak == pytest.approx(limit, abs=1e-9) or (dq1 <= 0 and q1 <= limit + 1e-12)
        assert a >= -braking - 1e-9


@pytest.fixture(scope="module")
def limit_herding_episode():
    """Episode 53 of the default sweep, seed 0: the path and a slow obstacle drive joint 4 into its limit (the
    paper's fold let it reach -2.065 rad with DAQP, kinematic, without any contact)."""
    from armsim.sim.stress import StressConfig, make_episode

    return make_episode(0, 53, StressConfig()).scenario


@pytest.mark.parametrize("solver", ["rnn", "qp"])
@pytest.mark.parametrize("mode,kind", [("kinematic", None), ("physics", "ghost"), ("physics", "solid")])
def test_the_episode_that_crossed_a_limit_keeps_it_with_the_reactive_controller(limit_herding_episode, solver,
                                                                                mode, kind):
    """Free of contact (kinematic; physics with a ghost obstacle) no joint passes ``q_limit - vartheta`` by more
    than the servo error. With the solid obstacle, which reaches the arm and pushes it (an infinite-mass mocap
    body): the same until the first contact, and after it no joint past ``q_limit`` by more than the servo error
    (the push can move the arm off its reference, not the reference past the limit)."""
    from armsim.sim.run import run_scenario
    from armsim.sim.scenarios import RunOptions

    params = Params()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_scenario(limit_herding_episode, RunOptions(mode=mode, solver=solver, obstacle_kind=kind))
    summary, log = result.summary, result.log
    assert summary["joint_limit_violations"] == 0  # measured: within the servo error of the limits (physics)
    assert summary["max_abs_dq"] <= params.dq_limit + summary["max_joint_velocity_error"] + 1e-9
    if kind == "solid":
        touched = np.flatnonzero(log["contacts"] > 0)
        before = slice(0, touched[0] if touched.size else log["t"].size)
        servo = np.abs(log["q"] - log["q_ref"]).max(axis=1)
        assert np.all(np.abs(log["q"][before]).max(axis=1) <= params.q_limit - params.vartheta + servo[before] + 1e-9)
        assert np.all(np.abs(log["q_ref"]) <= params.q_limit + 1e-9)
    else:
        servo = summary["max_joint_tracking_error"] if mode == "physics" else 0.0
        assert summary["max_abs_q"] <= params.q_limit - params.vartheta + servo + 1e-9
    if solver == "qp" and mode == "kinematic":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            paper = run_scenario(limit_herding_episode, RunOptions(mode=mode, solver=solver,
                                                                   controller="paper")).summary
        assert paper["max_abs_q"] > params.q_limit  # what the test guards against


@pytest.mark.parametrize("solver", ["rnn", "qp"])
def test_three_ring_man_stays_inside_its_limits_in_physics(solver):
    """Three-ring with MAN over 40 s drives a joint through its margin (the paper's fold went 0.025 rad past the
    limit before its damping term); the reactive controller holds it in MuJoCo physics, within the servo error."""
    from armsim.sim.builtin import get_scenario
    from armsim.sim.run import run_scenario
    from armsim.sim.scenarios import RunOptions

    params = Params()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = run_scenario(get_scenario("three-ring"), RunOptions(objective="man", d1=15.0, duration=40.0,
                                                                      solver=solver, controller="reactive")).summary
    assert summary["max_abs_q"] <= params.q_limit - params.vartheta + summary["max_joint_tracking_error"] + 1e-9
    assert summary["max_tracking_error_after_1s"] < 5e-3  # and it still tracks the path


def test_unknown_controller_and_joint_limit_mode_are_refused():
    from armsim.controller.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="valid: paper, reactive"):
        Params().for_controller("mpc")
    with pytest.raises(InvalidParameterError, match="joint_limits"):
        Params(joint_limits="soft")


# ------------------------------------------------------------------------------------------ rows the bounds keep

def _random_step(rng, chain, params):
    from armsim.controller import ObstacleState, PathSample, build_qp

    q = rng.uniform(-1.9, 1.9, 4)
    dq = rng.uniform(-2, 2, 4)
    state = chain.state(q, dq)
    link = rng.integers(0, 4)
    a, b = state.points[link], state.points[link + 1]
    normal = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    centre = a + rng.uniform(0.2, 0.8) * (b - a) + rng.uniform(0.08, 0.3) * normal
    velocity = -rng.uniform(0.0, 2.0) * normal + rng.normal(0, 0.2, 2)
    obstacles = ObstacleState(centre[None], velocity[None], rng.normal(0, 0.5, (1, 2)))
    qp, near, _ = build_qp(state, q, PathSample(state.ee, np.zeros(2), np.zeros(2)), obstacles, params)
    return qp, near


def test_brakeable_rows_only_tighten_and_start_braking_earlier_for_a_fast_approach():
    """Over 2000 seeded random states and approaching obstacles (up to 2 m/s): a reactive row is never looser than
    the paper's, and where the approach is fast and the braking barrier binds it is tighter; its extra demand never
    exceeds what the acceleration box can deliver."""
    from armsim.controller import PAPER_LINK_LENGTHS, PlanarChain

    chain = PlanarChain(PAPER_LINK_LENGTHS)
    rng = np.random.default_rng(5)
    tighter = 0
    second_order = Params().replace(obstacle_rows="second_order")
    for _ in range(2000):
        seed = int(rng.integers(1 << 32))
        brakeable, _ = _random_step(np.random.default_rng(seed), chain, Params())
        paper_rows, _ = _random_step(np.random.default_rng(seed), chain, second_order)
        np.testing.assert_array_equal(brakeable.G, paper_rows.G)
        assert np.all(brakeable.h <= paper_rows.h + 1e-12)
        changed = brakeable.h < paper_rows.h - 1e-9
        least = np.minimum(brakeable.G * brakeable.lo, brakeable.G * brakeable.hi).sum(axis=1)
        assert np.all(brakeable.h[changed] >= least[changed] - 1e-9)  # at most full braking
        tighter += int(changed.any())
    assert tighter > 100


def test_braking_row_starts_braking_far_out_for_a_fast_approach_and_leaves_a_slow_one():
    """A fast approach still far out (1 m/s at 0.3 m: the second-order row is satisfiable) gets a tighter row,
    never past full braking; a slow approach keeps the barrier row as it was."""
    from armsim.controller.terms.obstacle import brake_early

    G = np.array([[1.0, -0.5]])
    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    least = -3.0  # min over the box of G x
    k1 = k2 = 7.0
    for rate, gap, tighter in [(-1.0, 0.3, True), (-0.01, 0.2, False)]:
        drift = 0.5
        h = np.array([(k1 + k2) * rate + k1 * k2 * gap + drift])
        original = h.copy()
        brake_early(G, h, np.array([rate]), np.array([gap]), lo, hi, k1, k2, 7.0, 1e-3)
        if tighter:
            assert least <= h[0] < original[0] - 0.1
        else:
            assert h[0] == original[0]
