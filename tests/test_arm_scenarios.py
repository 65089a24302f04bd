"""The seven-joint arm's scenarios (sim/portable.py), in MuJoCo physics with MuJoCo's surface distances: the
clearance is kept within 2 mm of d, 0 contacts, 0 steps past a joint limit, the tip within 5 mm of its path after
1 s, MuJoCo's distance of the controller's nearest pair equal to the controller's; without avoidance the same
scenario comes well inside d; and repetitive motion keeps the joints from drifting on the periodic path."""

from __future__ import annotations

import warnings

import mujoco
import pytest

from armsim.sim.portable import CLEARANCE, DEFAULT_ARM, simulate

MOVING = ["crossing-sphere", "sweeping-bar", "spinning-capsule"]


def _run(name, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(name, DEFAULT_ARM[0], DEFAULT_ARM[1], **options)


@pytest.mark.slow
@pytest.mark.parametrize("name,solver", [("elbow-sphere", "qp"), ("crossing-sphere", "qp"), ("sweeping-bar", "qp"),
                                         ("spinning-capsule", "qp"), ("crossing-sphere", "rnn")])
def test_a_seven_joint_scenario_keeps_its_clearance_in_physics(name, solver):
    s = _run(name, solver=solver).summary
    assert s["contact_steps"] == 0
    assert s["min_distance"] >= CLEARANCE - 2e-3, s["min_distance"]
    if name in MOVING:
        assert s["min_distance"] < CLEARANCE + 5e-3, s["min_distance"]  # the obstacle came close: the rows acted
    assert s["joint_limit_violations"] == 0
    assert s["max_tracking_error_after_1s"] <= 5e-3, s["max_tracking_error_after_1s"]
    assert s["max_distance_disagreement"] <= 1e-9, s["max_distance_disagreement"]
    assert s["max_servo_error"] < 2e-3, s["max_servo_error"]


@pytest.mark.slow
@pytest.mark.parametrize("name", MOVING)
def test_without_avoidance_the_scenario_comes_inside_d(name):
    """Tracking alone (kinematic, no rows) takes the arm at least 1 cm inside d: each scenario tests the rows."""
    run = _run(name, solver="qp", mode="kinematic", avoidance=False)
    assert run.summary["min_distance"] < CLEARANCE - 0.01, run.summary["min_distance"]
    # The log's clearance without rows is MuJoCo's least pair distance, measured again here step by step.
    model, robot = run.arm.model, run.robot
    data = mujoco.MjData(model)
    geoms = [model.geom(n).id for n in run.names]
    mocap = [int(model.body_mocapid[model.geom_bodyid[g]]) for g in geoms]
    for row in range(0, run.arrays["t"].size, 97):
        data.qpos[robot.qpos] = run.arrays["q"][row]
        data.mocap_pos[mocap] = run.arrays["obstacle_pos"][row]
        data.mocap_quat[mocap] = run.arrays["obstacle_quat"][row]
        mujoco.mj_kinematics(model, data)
        least = min(mujoco.mj_geomDistance(model, data, int(a), b, 10.0, None) for a in robot.link_geoms for b in geoms)
        assert run.arrays["mj_distance"][row] == pytest.approx(least, abs=1e-9), row
    assert run.summary["min_distance"] == pytest.approx(run.arrays["mj_distance"].min())


@pytest.mark.slow
def test_repetitive_motion_keeps_the_joints_from_drifting_on_the_periodic_path():
    """Two of the three turns of the tilted circle past the elbow sphere (kinematic: the drift is the
    controller's): with the bi-criteria objective the joints come back within 0.02 rad at every turn; with minimum
    acceleration norm alone they drift by more than ten times that, and more with every turn."""
    periodic = _run("periodic-circle", solver="qp", mode="kinematic", duration=16.0).summary
    drifting = _run("periodic-circle", solver="qp", mode="kinematic", objective="man", duration=16.0).summary
    assert len(periodic["joint_drift"]) == 2
    assert max(periodic["joint_drift"]) < 0.02, periodic["joint_drift"]
    assert drifting["joint_drift"][-1] > 10 * max(periodic["joint_drift"]), drifting["joint_drift"]
    assert drifting["joint_drift"][0] < drifting["joint_drift"][1]
    assert periodic["min_distance"] >= CLEARANCE - 2e-3 and periodic["joint_limit_violations"] == 0
