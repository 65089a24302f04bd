"""The MuJoCo arm's compiled step (sim/mujoco_step.py) builds the same QP as the numpy generic path, and the
vectorised inputs of the generic loop equal their one-time-at-a-time originals."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from armsim.controller import Params, make_solver
from armsim.controller.errors import InvalidParameterError
from armsim.controller.generic import GenericController
from armsim.controller.surface_kernel import symmetric_lstsq
from armsim.sim.generic_run import quaternion
from armsim.sim.model import prepare_arm
from armsim.sim.mujoco_distance import MujocoGeomDistance
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.mujoco_step import CompiledArmController
from armsim.sim.portable import DEFAULT_ARM, lay_out, obstacle_specs
from armsim.sim.scenarios import spun

FIELDS = ("H", "c", "A", "b", "G", "h", "lo", "hi")


def _scene(name="mixed-obstacles"):
    arm = prepare_arm(DEFAULT_ARM[0], DEFAULT_ARM[1], obstacle_specs(name))
    robot = MujocoRobot(arm.model, DEFAULT_ARM[1])
    return arm, robot, lay_out(name, arm.model, robot, arm.home)


# Unequal pairs (beta/gamma, k1/k2, kappa1/kappa2, w1/w2): a swapped unpack would show.
UNEQUAL = dict(beta=7.0, gamma=31.0, k1=4.0, k2=9.0, kappa1=3.0, kappa2=11.0, w1=0.3, w2=0.7, d1=2.5)


@pytest.mark.parametrize("params", [
    Params(safety_distance=0.05),
    Params(safety_distance=0.05, **UNEQUAL),
    Params(safety_distance=0.05, barrier="paper", joint_limits="paper", obstacle_rows="second_order"),
    Params(safety_distance=0.05, avoidance=False),
], ids=["default", "unequal-pairs", "paper-forms", "no-avoidance"])
def test_compiled_step_builds_the_numpy_qp(params):
    """Along mixed-obstacles (a static sphere, a crossing box, a spinning capsule), at random arm states near the
    start pose: every array of the QP and every pair's distance, rates and row agree within 1e-9 (relative to
    max(1, |value|))."""
    arm, robot, scenario = _scene()
    names = [f"obstacle{k}" for k in range(len(scenario.obstacles))]
    twin = MujocoRobot(arm.model, DEFAULT_ARM[1])
    fast_query, slow_query = MujocoGeomDistance(robot, names), MujocoGeomDistance(twin, names)
    fast = CompiledArmController(robot, params, make_solver("qp", params), arm.home, fast_query)
    slow = GenericController(twin, params, make_solver("qp", params), arm.home, slow_query)
    rng = np.random.default_rng(3)
    worst, pairs_seen, near = 0.0, 0, 0
    for t in np.linspace(0.0, scenario.duration, 25):
        q = arm.home + rng.normal(0.0, 0.3, robot.n)
        q = np.clip(q, robot.limits.lower + 0.01, robot.limits.upper - 0.01)
        dq = rng.normal(0.0, 0.6, robot.n)
        r, dr, ddr = scenario.path(t)
        centres, vel, acc, quats, spins = scenario.poses(t)
        for query in (fast_query, slow_query):
            query.orientation, query.spin = quats, spins
        try:
            _, _, qp_slow, pairs_slow = slow.step(q, dq, r, dr, ddr, centres, vel, acc)
        except InvalidParameterError:  # a random state whose link touches an obstacle: no rates; both refuse it
            with pytest.raises(InvalidParameterError):
                fast.step(q, dq, r, dr, ddr, centres, vel, acc)
            continue
        _, _, qp_fast, pairs_fast = fast.step(q, dq, r, dr, ddr, centres, vel, acc)
        for name in FIELDS:
            a, b = getattr(qp_fast, name), getattr(qp_slow, name)
            assert a.shape == b.shape, name
            finite = np.isfinite(b)
            assert np.array_equal(finite, np.isfinite(a)), name
            worst = max(worst, float(np.max(np.abs(a - b)[finite] / np.maximum(1.0, np.abs(b[finite])),
                                            initial=0.0)))
        if params.avoidance:
            for name in ("distance", "rate", "drift", "sliding", "row", "normal", "point"):
                a, b = getattr(pairs_fast, name), getattr(pairs_slow, name)
                worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))))
            pairs_seen += pairs_slow.distance.size
            near += int(np.count_nonzero(pairs_slow.distance < slow_query.detection))
        assert np.allclose(fast.state.tip(), slow.state.tip(), atol=1e-12)
    assert worst < 1e-9
    if params.avoidance:
        assert pairs_seen > 300 and near > 50  # the sliding terms (within the detection distance) were exercised


def test_arm_controller_compiles_the_one_step_controllers_only():
    from armsim.controller.predictive import PredictiveController
    from armsim.sim.mujoco_plan import arm_controller

    arm, robot, scenario = _scene("crossing-sphere")
    params = Params(safety_distance=0.05)
    query = MujocoGeomDistance(robot, ["obstacle0"])
    solver = make_solver("rnn", params)
    assert isinstance(arm_controller("reactive", robot, params, solver, arm.home, query, scenario.path),
                      CompiledArmController)
    plain = arm_controller("reactive", robot, params, solver, arm.home, query, scenario.path, compiled=False)
    assert type(plain) is GenericController
    predictive = arm_controller("predictive", robot, params, solver, arm.home, query, scenario.path)
    assert isinstance(predictive, PredictiveController)
    follower = predictive.follower
    assert isinstance(follower.inner, CompiledArmController) and follower.inner.follow is follower.term
    plain = arm_controller("predictive", robot, params, solver, arm.home, query, scenario.path, compiled=False)
    assert type(plain.follower.inner) is GenericController


def test_compiled_step_with_the_follow_term_builds_the_numpy_qp():
    """The predictive controller's 1 kHz QP (FollowPlanTerm in the bi-criteria term's place), compiled and numpy,
    with unequal parameter pairs: the same QP within 1e-9."""
    from armsim.controller.generic import BarrierTerm, JointLimitTerm, TrackingTerm
    from armsim.controller.predictive import FollowPlanTerm

    arm, robot, scenario = _scene()
    names = [f"obstacle{k}" for k in range(len(scenario.obstacles))]
    params = Params(safety_distance=0.05, **UNEQUAL)
    twin = MujocoRobot(arm.model, DEFAULT_ARM[1])
    follow = FollowPlanTerm()
    fast = CompiledArmController(robot, params, make_solver("rnn", params), arm.home, MujocoGeomDistance(robot, names),
                                 follow=follow)
    slow = GenericController(twin, params, make_solver("rnn", params), arm.home, MujocoGeomDistance(twin, names),
                             terms=(TrackingTerm(), JointLimitTerm(), follow, BarrierTerm()))
    rng = np.random.default_rng(8)
    for t in np.linspace(0.0, 4.0, 6):
        q, dq = arm.home + rng.normal(0.0, 0.1, robot.n), rng.normal(0.0, 0.3, robot.n)
        follow.target = rng.normal(0.0, 1.0, robot.n)
        r, dr, ddr = scenario.path(t)
        centres, vel, acc, quats, spins = scenario.poses(t)
        for controller in (fast, slow):
            controller.query.orientation, controller.query.spin = quats, spins
        qp_fast, qp_slow = fast.step(q, dq, r, dr, ddr, centres, vel, acc)[2], slow.step(q, dq, r, dr, ddr, centres,
                                                                                          vel, acc)[2]
        assert np.abs(qp_fast.c).max() > 0.1  # the follow term's, not the bi-criteria one's
        for name in FIELDS:
            a, b = getattr(qp_fast, name), getattr(qp_slow, name)
            finite = np.isfinite(b)
            assert np.allclose(a[finite], b[finite], rtol=1e-9, atol=1e-9), name


def test_symmetric_lstsq_is_lstsq():
    """The sliding correction's small solve equals numpy's lstsq (minimum norm, the same cut-off), on random
    symmetric matrices up to 6 x 6: definite, singular (rank k - 1), zero."""
    rng = np.random.default_rng(0)
    for k in range(1, 7):
        for trial in range(100):
            if trial % 10 == 0:
                S = np.zeros((k, k))
            elif trial % 2:
                B = rng.normal(size=(k, k))
                S = B @ B.T + 0.1 * np.eye(k)
            else:
                U = rng.normal(size=(k, max(1, k - 1)))
                S = U @ U.T
            b = rng.normal(size=k)
            expected = np.linalg.lstsq(S, b, rcond=1e-10)[0]
            assert np.allclose(symmetric_lstsq(S, b, 1e-10), expected, rtol=1e-8, atol=1e-8)


def test_vectorised_inputs_equal_the_pointwise_ones():
    """The loop's precomputed inputs: the spun quaternions equal MuJoCo's product of quaternions, and a portable
    scenario's timeline equals its poses(t) and path(t) at every time."""
    rng = np.random.default_rng(5)
    spin, base = rng.normal(size=(3, 3)), rng.normal(size=(3, 4))
    spin[1] = 0.0  # one that does not turn
    base /= np.linalg.norm(base, axis=1, keepdims=True)
    times = np.linspace(0.0, 7.0, 11)
    table = spun(times, spin, base)
    for i, t in enumerate(times):
        for k in range(3):
            expected = np.zeros(4)
            mujoco.mju_mulQuat(expected, quaternion(spin[k] * t), base[k])
            assert np.allclose(table[i, k], expected, atol=1e-14)
    _, _, scenario = _scene()
    pos, vel, acc, quats, spins = scenario.timeline(times)
    r, dr, ddr = scenario.path.trajectory(times)
    for i, t in enumerate(times):
        for got, expected in zip((pos[i], vel[i], acc[i], quats[i], spins[i]), scenario.poses(t), strict=True):
            assert np.allclose(got, expected, atol=1e-12)
        for got, expected in zip((r[i], dr[i], ddr[i]), scenario.path(t), strict=True):
            assert np.allclose(got, expected, atol=1e-12)


def _both_loops(run, solver: str):
    """``run(controller, table)`` with the compiled controller (and the scenario's timeline), then the numpy one,
    on mixed-obstacles: their two logs."""
    arm, _, scenario = _scene()
    names = [f"obstacle{k}" for k in range(len(scenario.obstacles))]
    params = Params(safety_distance=0.05)
    logs = []
    for compiled in (True, False):
        own = MujocoRobot(arm.model, DEFAULT_ARM[1])
        kind = CompiledArmController if compiled else GenericController
        controller = kind(own, params, make_solver(solver, params), arm.home, MujocoGeomDistance(own, names))
        logs.append(run(controller, arm, scenario, scenario.timeline if compiled else None))
    return logs


def test_the_compiled_controller_runs_as_the_numpy_one_in_the_physics_loop():
    """run_physics with the compiled controller and with the numpy controller (its ``step`` behind ``step_into``,
    in the same loop): the same physics run of mixed-obstacles' first 0.4 s, step for step (the two QPs differ by
    rounding only), and the same log: joints, tip, distances and MuJoCo's, servo error, solver status, no
    contact."""
    from armsim.sim.generic_run import run_physics

    logs = _both_loops(lambda controller, arm, scenario, table: run_physics(
        controller, arm.model, scenario.path, scenario.poses, 0.4, table=table), "rnn")
    fast, slow = logs
    for name in ("q", "dq", "tip", "tip_des", "min_distance", "mj_distance", "servo_error"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0, atol=1e-7, err_msg=name)
    assert np.array_equal(fast.nearest_link, slow.nearest_link)
    assert fast.status == slow.status
    assert not fast.contacts.any() and not slow.contacts.any()
    assert np.max(np.abs(fast.mj_distance - fast.min_distance)) < 1e-9  # MuJoCo's distance is the controller's


def test_the_compiled_controller_runs_as_the_numpy_one_in_the_kinematic_loop():
    """run_kinematic with the compiled controller and with the numpy one: the same 0.4 s of mixed-obstacles, step
    for step."""
    from armsim.sim.generic_run import run_kinematic

    logs = _both_loops(lambda controller, arm, scenario, table: run_kinematic(
        controller, scenario.path, scenario.poses, 0.4, table=table), "qp")
    fast, slow = logs
    for name in ("q", "dq", "tip", "tip_des", "min_distance"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0, atol=1e-7, err_msg=name)
    assert fast.status == slow.status and np.isfinite(fast.min_distance).all()


@pytest.mark.parametrize("name, mode", [("predictive", "physics"), ("refuge", "kinematic")])
def test_the_plan_following_controllers_run_as_with_the_numpy_one_step_controller(name, mode):
    """``predictive`` and ``refuge`` on a MuJoCo arm follow their plan with the compiled one-step controller (they
    fell into a Python loop, at about 3x real time); the one loop runs them, and with the numpy one-step controller
    (``compiled=False``, its ``step`` behind ``step_into``) the same: mixed-obstacles' first 1.5 s, with the plan
    followed (the tip blended towards it) from early on, equal but for the two QPs' rounding."""
    from armsim.controller.predictive import PredictiveController
    from armsim.sim import generic_run
    from armsim.sim.mujoco_plan import arm_controller

    arm, _, scenario = _scene()
    names = [f"obstacle{k}" for k in range(len(scenario.obstacles))]
    params = Params(safety_distance=0.05)

    def run(compiled):
        own = MujocoRobot(arm.model, DEFAULT_ARM[1])
        controller = arm_controller(name, own, params, make_solver("qp", params), arm.home,
                                    MujocoGeomDistance(own, names), scenario.path, compiled=compiled)
        assert isinstance(controller, PredictiveController)
        run = generic_run.run_physics if mode == "physics" else None
        if run is not None:
            return controller, run(controller, arm.model, scenario.path, scenario.poses, 1.5,
                                   table=scenario.timeline)
        return controller, generic_run.run_kinematic(controller, scenario.path, scenario.poses, 1.5,
                                                     table=scenario.timeline)

    (fast_controller, fast), (slow_controller, slow) = run(True), run(False)
    assert fast_controller.diagnostics()["tracking_given_up_steps"] > 0  # the blend towards the plan was exercised
    assert fast_controller.diagnostics() == slow_controller.diagnostics()
    for field in ("q", "dq", "tip", "min_distance"):
        np.testing.assert_allclose(getattr(fast, field), getattr(slow, field), rtol=0, atol=1e-6, err_msg=field)
    assert fast.status == slow.status


def test_the_plans_held_and_moving_least_distances_skip_nothing_that_counts():
    """The plan's least distances on a MuJoCo arm (the refuge search's and the route checks' cost): a held pose's
    arm placed once and pairs skipped by their bounding spheres give the distances of placing the whole scene at
    every time and querying every pair, to the bit, over random poses in the limits and obstacle courses."""
    from armsim.controller.predictive import Linearizer
    from armsim.sim.mujoco_plan import MujocoLinearizer

    arm, _, scenario = _scene()
    robot = MujocoRobot(arm.model, DEFAULT_ARM[1])
    names = [f"obstacle{k}" for k in range(len(scenario.obstacles))]
    linearizer = MujocoLinearizer(robot, MujocoGeomDistance(robot, names))
    rng = np.random.default_rng(11)
    lower, upper = np.maximum(robot.limits.lower, -3.0), np.minimum(robot.limits.upper, 3.0)
    poses = rng.uniform(lower, upper, size=(40, robot.n))
    centres = scenario.timeline(np.linspace(0.0, 4.0, 9))[0].reshape(9, -1, 3)
    held = linearizer.least_distances_held(poses, centres)
    reference = Linearizer.least_distances_held(linearizer, poses, centres)  # the base class: every time placed
    assert np.array_equal(held, reference)
    assert held.min() < 0.1 < held.max() < 1.0  # near and far poses both came up
    # Ranking only the clearest (the refuge search's): those (and any as clear) exact, every other below them.
    pruned = 0
    for keep in (1, 5, 39):
        ranked = linearizer.least_distances_held(poses, centres, keep=keep)
        pruned += int(np.sum(ranked > reference))  # left early: a value above the pose's least, below the cut
        cut = np.sort(reference)[-keep]  # the keep-th clearest (a link turning about its own axis makes ties)
        top = reference >= cut
        assert np.array_equal(ranked[top], reference[top])
        assert np.all(ranked[~top] < cut) and np.all(ranked[~top] >= reference[~top])
    assert pruned > 0
    moving = rng.uniform(lower, upper, size=(12, 9, robot.n))
    every_pair = np.array([min(linearizer.linearize(moving[c], centres, 1.0).distance, default=1.0)
                           for c in range(12)])
    assert np.array_equal(linearizer.least_distances(moving, centres), np.minimum(every_pair, 1.0))
