"""The paper's scenarios and experiments end to end in kinematic mode (the ideal double integrator)."""

import numpy as np
import pytest

from armsim.controller import NeuralDynamicsSolver, QPSolver, Solver
from armsim.sim.builtin import SCENARIOS, experiments, get_scenario
from armsim.sim.scenarios import RunOptions, UnknownScenarioError
from tests.conftest import cached_run

AVOIDING = {"circle-static": 0.098, "circle-dynamic": 0.098, "three-ring": 0.098}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_with_avoidance_the_safety_distance_and_tracking_hold(name):
    s = cached_run(name, mode="kinematic").summary
    assert s["min_distance"] >= AVOIDING[name]
    assert s["max_tracking_error"] <= 3e-3
    assert s["joint_limit_violations"] == 0
    assert s["solver_failures"] == 0


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_without_avoidance_the_arm_intrudes(name):
    """The paper's avoidance experiment, with the paper's controller (as `reproduce` runs it)."""
    s = cached_run(name, mode="kinematic", avoidance=False, controller="paper").summary
    with_rows = cached_run(name, mode="kinematic", controller="paper").summary
    assert s["min_distance"] < 0.08 < with_rows["min_distance"]
    assert s["max_tracking_error"] <= 3e-3
    assert s["joint_limit_violations"] == 0


def test_circle_dynamic_without_avoidance_nearly_collides():
    """The paper's near-collision: the moving obstacle comes within millimetres of the arm's centre line."""
    s = cached_run("circle-dynamic", mode="kinematic", avoidance=False).summary
    assert s["min_distance"] < 5e-3


@pytest.mark.parametrize("solver", ["qp"])
def test_exact_qp_keeps_distance_and_relaxes_only_at_the_start(solver):
    result = cached_run("circle-dynamic", mode="kinematic", solver=solver)
    s, log = result.summary, result.log
    assert s["min_distance"] >= 0.098 and s["max_tracking_error"] <= 3e-3
    relaxed_times = log["t"][log["tracking_relaxed"]]
    assert 0 < s["relaxed_steps"] < 60 and relaxed_times.max() < 0.06  # roughly the first 20 ms
    assert not log["infeasible"].any()


def test_bicriteria_returns_every_period_man_drifts():
    specs = {spec.options.objective: spec for spec in experiments("kinematic")["rmp-vs-man"]}
    rmp = cached_run("circle-static", mode="kinematic", duration=specs["bicriteria"].options.duration).summary
    man = cached_run("circle-static", mode="kinematic", duration=specs["man"].options.duration,
                     objective="man").summary
    assert len(rmp["drift_at_periods"]) == 2
    assert all(p["drift"] < 0.01 for p in rmp["drift_at_periods"])
    assert all(p["drift"] > 0.1 for p in man["drift_at_periods"])
    assert rmp["joint_limit_violations"] == man["joint_limit_violations"] == 0


def test_three_ring_rmp_likewise():
    rmp = cached_run("three-ring", mode="kinematic", duration=40.0, d1=15.0).summary
    man = cached_run("three-ring", mode="kinematic", duration=40.0, d1=15.0, objective="man").summary
    assert len(rmp["drift_at_periods"]) == 2
    assert all(p["drift"] < 0.01 for p in rmp["drift_at_periods"])
    assert all(p["drift"] > 0.1 for p in man["drift_at_periods"])
    assert rmp["min_distance"] >= 0.098
    assert rmp["joint_limit_violations"] == man["joint_limit_violations"] == 0


class _Shadow(Solver):
    """Drives the loop with the network and solves the very same QP exactly beside it."""

    name = "shadow"

    def __init__(self, eps=0.002, substeps=4):
        self.network = NeuralDynamicsSolver(eps=eps, substeps=substeps)
        self.exact = QPSolver("daqp" if "daqp" in __import__("qpsolvers").available_solvers else "osqp")
        self.difference = []

    def solve(self, qp):
        out = self.network.solve(qp)
        self.difference.append(np.abs(out.ddq - self.exact.solve(qp).ddq).max())
        return out


def _shadow_run(objective, eps, substeps, duration=3.0):
    import armsim.sim.run

    shadow = _Shadow(eps, substeps)
    original = armsim.sim.run.make_solver
    armsim.sim.run.make_solver = lambda *args, **kwargs: shadow
    try:
        armsim.sim.run.run_scenario(get_scenario("circle-static"),
                             RunOptions(mode="kinematic", avoidance=False, objective=objective, duration=duration,
                                        controller="reactive"))  # the one-step QP, the one both solve
    finally:
        armsim.sim.run.make_solver = original
    return np.array(shadow.difference)


@pytest.mark.parametrize("objective,eps,substeps,tolerance", [
    ("man", 0.002, 4, 1e-3),          # the paper's network: b changes slowly, it keeps up within 1e-3
    ("bicriteria", 0.002, 4, 1.5e-2),  # eta = d1 (q - q0) moves fast; the network's slow mode (~21 ms) trails it
    ("bicriteria", 0.0002, 10, 1e-3),  # ... and the lag shrinks with eps: it is the network's, not the solver's
])
def test_network_agrees_with_exact_qp_in_steady_tracking(objective, eps, substeps, tolerance):
    """The same QP at every step, solved by the network (driving the loop) and exactly, away from the limits."""
    difference = _shadow_run(objective, eps, substeps)
    assert difference[:5].max() > 1e-2  # the cold start is a real transient
    assert difference[500:].max() < tolerance  # after 0.5 s (250 eps of the paper's network)


@pytest.mark.parametrize("name,window", [("circle-static", 3.0), ("three-ring", 20.0)])
def test_pinv_compare_network_norm_coincides_with_pseudo_inverse(name, window):
    """MAN without obstacle rows: the network's |ddq| is the pseudo-inverse's until a joint bound engages."""
    network = cached_run(name, mode="kinematic", avoidance=False, objective="man").log
    pinv = cached_run(name, mode="kinematic", avoidance=False, objective="man", solver="pinv").log
    span = (network["t"] >= 0.5) & (network["t"] <= window)
    norm_network = np.linalg.norm(network["ddq"][span], axis=1)
    norm_pinv = np.linalg.norm(pinv["ddq"][span], axis=1)
    assert np.abs(norm_network - norm_pinv).max() < 1e-3


def test_pseudo_inverse_ignores_joint_limits_the_network_keeps_them():
    network = cached_run("circle-static", mode="kinematic", avoidance=False, objective="man").summary
    pinv = cached_run("circle-static", mode="kinematic", avoidance=False, objective="man", solver="pinv").summary
    assert network["joint_limit_violations"] == 0 < pinv["joint_limit_violations"]


def test_experiments_cover_the_paper():
    table = experiments("kinematic")
    assert set(table) == {"avoidance", "rmp-vs-man", "three-ring-rmp", "pinv-compare", "paper-network", "controllers"}
    assert [s.options.controller for s in table["controllers"]] == ["paper", "reactive"] * (len(SCENARIOS) + 1)
    assert all(s.options.controller == "paper" for name, specs in table.items() if name != "controllers"
               for s in specs)  # the paper's tables come from the paper's controller
    assert len(table["avoidance"]) == 2 * len(SCENARIOS)
    assert {spec.options.d1 for spec in table["three-ring-rmp"]} == {15.0}
    assert [(s.scenario, s.options.solver, s.options.avoidance) for s in table["paper-network"]] == [
        ("circle-dynamic", "rnn-paper", True), ("circle-dynamic", "rnn-paper", False)]


def test_unknown_scenario_lists_valid_names():
    with pytest.raises(UnknownScenarioError, match="valid: circle-static, circle-dynamic, three-ring"):
        get_scenario("circle")


def test_obstacle_inside_the_safety_distance_at_start_warns_and_is_pushed_out():
    from armsim.sim.run import run_scenario
    from armsim.sim.scenarios import LinearMotion, Obstacle

    base = get_scenario("circle-static")
    scenario = base.with_changes(name="too-close", obstacles=(Obstacle(LinearMotion((-0.06, 0.3))),))
    with pytest.warns(UserWarning, match="inside the safety distance"):
        result = run_scenario(scenario, RunOptions(mode="kinematic", duration=3.0))
    s, log = result.summary, result.log
    assert s["initial_intrusion"] and "0.06" in s["initial_intrusion"][0]
    assert log["min_distance"][0] < 0.07
    assert log["min_distance"][-1] > log["min_distance"][0] + 0.02  # pushed out, no crash
    assert np.all(np.isfinite(log["ddq"])) and s["joint_limit_violations"] == 0


@pytest.mark.parametrize("solver", ["rnn", "qp"])
def test_mujoco_holding_the_state_in_kinematic_mode_is_the_exact_double_integrator(solver):
    """MuJoCo holding the state (``--mode kinematic``) changes nothing: every step's state is the numpy double
    integrator's of the step before and its command, bit for bit."""
    from armsim.sim.run import run_scenario
    from armsim.sim.servo import integrate_reference

    scenario = get_scenario("circle-dynamic")
    options = RunOptions(mode="kinematic", solver=solver, qp_solver="daqp", duration=1.0)
    log = run_scenario(scenario, options).log
    for k in range(log["q"].shape[0] - 1):
        q, dq = integrate_reference(log["q"][k], log["dq"][k], log["ddq"][k], 1e-3)
        np.testing.assert_array_equal(log["q"][k + 1], q, err_msg=f"step {k}")
        np.testing.assert_array_equal(log["dq"][k + 1], dq, err_msg=f"step {k}")
    np.testing.assert_array_equal(log["q_ref"], log["q"])  # the reference is the state
    assert log["active_rows"].max() >= 1 and log["tracking_relaxed"].any()  # the columns carry real content
