"""Nearest points of links to obstacle centres: exact in all three cases, vectorised."""

import numpy as np

from armsim.controller import nearest_points


def _brute_force(p1, p2, centre, samples=200001):
    lam = np.linspace(0, 1, samples)
    pts = p1 + lam[:, None] * (p2 - p1)
    d = np.linalg.norm(pts - centre, axis=1)
    i = int(np.argmin(d))
    return lam[i], pts[i], d[i]


def test_three_cases_inside_before_start_past_end():
    joints = np.array([[0.0, 0.0], [1.0, 0.0]])
    centres = np.array([[0.3, 0.2], [-0.5, 0.1], [1.4, -0.3]])
    near = nearest_points(joints, centres)
    np.testing.assert_allclose(near.lam[0], [0.3, 0.0, 1.0])
    np.testing.assert_allclose(near.point[0], [[0.3, 0.0], [0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(near.distance[0], [0.2, np.hypot(0.5, 0.1), 0.5])
    np.testing.assert_allclose(np.linalg.norm(near.normal[0], axis=1), 1.0)
    np.testing.assert_allclose(near.point[0] - centres, near.normal[0] * near.distance[0][:, None], atol=1e-15)


def test_every_link_every_obstacle_matches_brute_force(chain, rng):
    state = chain.state(rng.uniform(-2, 2, 4), np.zeros(4))
    centres = rng.uniform(-0.8, 0.8, (5, 2))
    near = nearest_points(state.points, centres)
    assert near.distance.shape == (4, 5) and near.point.shape == (4, 5, 2)
    for link in range(4):
        for k in range(5):
            lam, point, dist = _brute_force(state.points[link], state.points[link + 1], centres[k])
            assert abs(near.distance[link, k] - dist) < 1e-9
            np.testing.assert_allclose(near.point[link, k], point, atol=1e-5)


def test_centre_on_the_centre_line_gives_a_unit_normal():
    near = nearest_points(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.5, 0.0]]))
    assert near.distance[0, 0] == 0.0
    assert np.isclose(np.linalg.norm(near.normal[0, 0]), 1.0)
