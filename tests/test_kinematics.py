"""Planar-chain kinematics against finite differences."""

import numpy as np
import pytest

from armsim.controller import InvalidParameterError, PlanarChain


def _point(chain, q, link, lam):
    return chain.state(q, np.zeros(chain.n)).material_points(np.array([link]), np.array([lam]))[0]


def test_joint_points_and_tip_of_a_known_pose(chain):
    state = chain.state([np.pi / 2, -np.pi / 2, 0.0, 0.0], np.zeros(4))
    np.testing.assert_allclose(state.points[1], [0.0, 0.296], atol=1e-12)
    np.testing.assert_allclose(state.points[2], [0.296, 0.296], atol=1e-12)
    np.testing.assert_allclose(state.ee, [0.296 + 0.296 + 0.212, 0.296], atol=1e-12)


def test_circle_scenario_starts_on_its_path(chain):
    from armsim.sim.builtin import get_scenario

    for name in ("circle-static", "three-ring"):
        scenario = get_scenario(name)
        ee = chain.state(scenario.q0, scenario.dq0).ee
        assert np.linalg.norm(ee - scenario.path.sample(0.0).r) < 2e-3, name


def test_point_jacobian_matches_finite_differences(chain, rng):
    step = 1e-6
    for _ in range(20):
        q = rng.uniform(-2, 2, 4)
        link = int(rng.integers(0, 4))
        lam = float(rng.uniform(0, 1))
        jac = chain.state(q, np.zeros(4)).point_jacobian([link], [lam])[0]
        numeric = np.column_stack([
            (_point(chain, q + step * e, link, lam) - _point(chain, q - step * e, link, lam)) / (2 * step)
            for e in np.eye(4)])
        np.testing.assert_allclose(jac, numeric, atol=1e-8)
        assert np.all(jac[:, link + 1:] == 0.0)


def test_jdot_dq_matches_finite_differences(chain, rng):
    step = 1e-6
    for _ in range(20):
        q, dq = rng.uniform(-2, 2, 4), rng.uniform(-2, 2, 4)
        link, lam = int(rng.integers(0, 4)), float(rng.uniform(0, 1))
        analytic = chain.state(q, dq).point_jdot_dq([link], [lam])[0]
        plus = chain.state(q + step * dq, dq).point_jacobian([link], [lam])[0]
        minus = chain.state(q - step * dq, dq).point_jacobian([link], [lam])[0]
        np.testing.assert_allclose(analytic, (plus - minus) @ dq / (2 * step), atol=1e-7)


def test_tip_jacobian_and_jdot_are_the_last_links_end(chain, rng):
    q, dq = rng.uniform(-2, 2, 4), rng.uniform(-2, 2, 4)
    state = chain.state(q, dq)
    np.testing.assert_allclose(state.ee_jacobian(), state.point_jacobian([3], [1.0])[0])
    np.testing.assert_allclose(state.ee_jdot_dq(), state.point_jdot_dq([3], [1.0])[0], atol=1e-14)


@pytest.mark.parametrize("lengths", [[], [0.3, -0.1], [0.3, float("nan")]])
def test_bad_link_lengths_are_refused(lengths):
    with pytest.raises(InvalidParameterError, match="link_lengths"):
        PlanarChain(lengths)


def test_wrong_state_shape_is_refused(chain):
    with pytest.raises(InvalidParameterError, match="shape"):
        chain.state(np.zeros(3), np.zeros(4))
