"""MuJoCo in the loop: the paper's scenarios under physics, cross-checked against MuJoCo's own geometry."""

import numpy as np
import pytest

from tests.conftest import cached_run

SCENARIOS = ["circle-dynamic", "circle-static", "three-ring"]

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", SCENARIOS)
def test_physics_with_avoidance_keeps_the_distance_cleanly(name):
    result = cached_run(name, mode="physics")
    s, log = result.summary, result.log
    assert s["min_distance"] >= 0.097
    assert s["max_tracking_error"] <= 5e-3
    assert s["contact_steps"] == 0 and s["mujoco_warnings"] == 0
    assert s["max_distance_disagreement"] <= 1e-6 and s["max_nearest_point_disagreement"] <= 1e-6
    assert s["joint_limit_violations"] == 0 and s["solver_failures"] == 0
    assert log["joint_tracking_error"].max() < 1e-3  # the servos follow the reference
    assert log["mj_distance"].shape == log["link_distance"].shape


@pytest.mark.parametrize("name", SCENARIOS)
def test_physics_and_kinematic_agree_on_the_nearest_point(name):
    physics = cached_run(name, mode="physics").log
    kinematic = cached_run(name, mode="kinematic").log
    gap = np.linalg.norm(physics["nearest_point"] - kinematic["nearest_point"], axis=1)
    assert gap.max() <= 5e-3


@pytest.mark.parametrize("name", SCENARIOS)
def test_solid_obstacle_without_avoidance_collides_and_pushes_the_arm_off_its_path(name):
    solid = cached_run(name, mode="physics", avoidance=False)
    ghost_like = cached_run(name, mode="kinematic", avoidance=False)
    s, log = solid.summary, solid.log
    assert s["obstacles"][0]["kind"] == "solid"
    assert s["contact_steps"] > 0
    contact = log["contacts"] > 0
    error = np.linalg.norm(log["ee"] - log["ee_des"], axis=1)
    free_error = np.linalg.norm(ghost_like.log["ee"] - ghost_like.log["ee_des"], axis=1)
    assert error[contact].max() > 3 * free_error.max()  # pushed off its path while in contact
    # The surfaces touch: centre-line distance at about link radius + obstacle radius, not below it by much.
    radii = 0.025 + s["obstacles"][0]["radius"]
    assert radii - 0.01 < s["min_distance"] < radii + 1e-3
    assert s["mujoco_warnings"] == 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_ghost_obstacle_without_avoidance_reproduces_the_kinematic_run(name):
    ghost = cached_run(name, mode="physics", avoidance=False, obstacle_kind="ghost")
    kinematic = cached_run(name, mode="kinematic", avoidance=False)
    assert ghost.summary["obstacles"][0]["kind"] == "ghost"
    assert ghost.summary["contact_steps"] == 0
    gap = np.linalg.norm(ghost.log["nearest_point"] - kinematic.log["nearest_point"], axis=1)
    assert gap.max() <= 5e-3
    assert abs(ghost.summary["min_distance"] - kinematic.summary["min_distance"]) < 2e-3
