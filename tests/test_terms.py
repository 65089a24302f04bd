"""The QP's pieces, inspected without solving."""

import numpy as np
import pytest

from armsim.controller import ObstacleState, Params, PathSample, build_qp, nearest_points
from armsim.controller.terms import acceleration_bounds, bicriteria_objective, obstacle_rows, tracking_rows


def test_tracking_row_is_the_feedback_law(chain, params, rng):
    q, dq = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
    state = chain.state(q, dq)
    target = PathSample(np.array([0.6, 0.3]), np.array([0.01, 0.05]), np.array([-0.02, 0.0]))
    J, b = tracking_rows(state, target, params)
    expected = (target.ddr - state.ee_jdot_dq() - params.beta * (J @ dq - target.dr)
                - params.gamma * (state.ee - target.r))
    np.testing.assert_allclose(b, expected)
    # With ddq meeting the row, the tip error obeys e'' + beta e' + gamma e = 0.
    ddq = np.linalg.pinv(J) @ b
    tip_acc = J @ ddq + state.ee_jdot_dq()
    err, derr = state.ee - target.r, J @ dq - target.dr
    np.testing.assert_allclose(tip_acc - target.ddr, -params.beta * derr - params.gamma * err, atol=1e-12)


def _barrier_identity(barrier, G_row, h_row, ddq, params, step=1e-4):
    """Both sides of ``mu - J_o ddq = h'' + (k1+k2) h' + k1 k2 h``, with ``h(t)`` differentiated numerically."""
    f = [barrier(s * step) for s in (-1, 0, 1)]
    d1 = (f[2] - f[0]) / (2 * step)
    d2 = (f[2] - 2 * f[1] + f[0]) / step**2
    return h_row - G_row @ ddq, d2 + (params.k1 + params.k2) * d1 + params.k1 * params.k2 * f[1]


def test_paper_obstacle_row_is_the_barrier_of_the_fixed_material_point(chain, rng):
    """``mu - J_o ddq = h'' + (k1+k2) h' + k1 k2 h`` for h = |A - B| - d with lam fixed, by finite differences."""
    params = Params(barrier="paper", obstacle_rows="second_order")  # the barrier row alone
    for _ in range(10):
        q, dq, ddq = rng.uniform(-1.5, 1.5, 4), rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
        B, dB, ddB = rng.uniform(-0.5, 0.5, (2, 2)), rng.uniform(-0.2, 0.2, (2, 2)), rng.uniform(-0.5, 0.5, (2, 2))
        state = chain.state(q, dq)
        obstacles = ObstacleState(B, dB, ddB)
        near = nearest_points(state.points, B)
        G, h = obstacle_rows(state, near, obstacles, params)
        assert G.shape == (8, 4) and h.shape == (8,)

        def barrier(t, link, k, lam, q=q, dq=dq, ddq=ddq, B=B, dB=dB, ddB=ddB):
            qt = q + dq * t + 0.5 * ddq * t * t
            a = chain.state(qt, dq).material_points(np.array([link]), np.array([lam]))[0]
            return np.linalg.norm(a - (B[k] + dB[k] * t + 0.5 * ddB[k] * t * t)) - params.safety_distance

        for link in range(4):
            for k in range(2):
                lam = near.lam[link, k]
                lhs, rhs = _barrier_identity(lambda t, link=link, k=k, lam=lam: barrier(t, link, k, lam),
                                             G[link * 2 + k], h[link * 2 + k], ddq, params)
                assert abs(lhs - rhs) < 1e-4 * max(1.0, abs(rhs)), (link, k, lhs, rhs)


def test_bounds_fold_angle_velocity_and_acceleration_limits(params):
    p = params.for_controller("paper").replace(angle_damping=0.0)  # the paper's form
    q = np.array([0.0, 1.85, -1.85, 0.0])
    dq = np.array([0.0, 0.0, 0.0, 1.95])
    lo, hi, crossed = acceleration_bounds(q, dq, p)
    assert not crossed
    np.testing.assert_allclose(hi, [2.0, p.kappa1 * (2 - 0.1 - 1.85), 2.0, p.kappa2 * (2 - 1.95)])
    np.testing.assert_allclose(lo, [-2.0, -2.0, p.kappa1 * (-2 + 0.1 + 1.85), -2.0])


def test_angle_damping_only_acts_when_moving_towards_a_limit(params):
    params = params.for_controller("paper")  # the damping term belongs to the paper's fold
    q = np.array([1.8, 1.8, -1.8, 0.0])
    dq = np.array([0.5, -0.5, -0.5, 0.5])
    lo, hi, _ = acceleration_bounds(q, dq, params)
    paper_lo, paper_hi, _ = acceleration_bounds(q, dq, params.replace(angle_damping=0.0))
    assert hi[0] < paper_hi[0] and hi[1] == paper_hi[1]
    assert lo[2] > paper_lo[2] and lo[3] == paper_lo[3]


def test_crossed_bounds_are_resolved_within_the_acceleration_limits(params, rng):
    for _ in range(200):
        q, dq = rng.uniform(-2.5, 2.5, 4), rng.uniform(-3, 3, 4)
        lo, hi, _ = acceleration_bounds(q, dq, params)
        assert np.all(lo <= hi)
        assert np.all(lo >= -params.ddq_limit) and np.all(hi <= params.ddq_limit)
    # A joint past its upper velocity limit below its lower angle margin: the bounds cross; slowing down wins.
    lo, hi, crossed = acceleration_bounds(np.array([-1.99, 0, 0, 0]), np.array([2.2, 0, 0, 0]), params)
    assert crossed and lo[0] == hi[0] == -params.ddq_limit


def test_bicriteria_objective_and_man(params):
    q_home = np.array([0.1, 0.2, 0.3, 0.4])
    q = q_home + np.array([0.01, -0.02, 0.0, 0.03])
    H, c = bicriteria_objective(q, q_home, params)
    np.testing.assert_allclose(H, np.eye(4))
    np.testing.assert_allclose(c, params.w2 * params.d1 * (q - q_home))
    H, c = bicriteria_objective(q, q_home, params.replace(w2=0.0))
    np.testing.assert_allclose(H, params.w1 * np.eye(4))
    assert np.all(c == 0)


def test_build_qp_assembles_every_link_and_every_obstacle(chain, params):
    state = chain.state(np.array([np.pi / 2, -np.pi / 3, -np.pi / 4, 0.0]), np.zeros(4))
    obstacles = ObstacleState(np.array([[-0.1, 0.3], [0.5, 0.1], [0.2, 0.6]]), np.zeros((3, 2)), np.zeros((3, 2)))
    target = PathSample(state.ee.copy(), np.zeros(2), np.zeros(2))
    qp, near, _ = build_qp(state, state.q, target, obstacles, params)
    assert qp.A.shape == (2, 4) and qp.G.shape == (12, 4) and qp.h.shape == (12,)
    assert near.distance.shape == (4, 3)
    qp_off, near_off, _ = build_qp(state, state.q, target, obstacles, params.replace(avoidance=False))
    assert qp_off.G.shape == (0, 4)
    np.testing.assert_allclose(near_off.distance, near.distance)


#: Parameters whose paired gains differ (the paper's come in equal pairs: beta = gamma, k1 = k2, kappa1 = kappa2,
#: w1 = w2), so that a kernel reading one for the other is caught; and the paper's fold and fixed-point barrier.
UNEQUAL_PAIRS = (
    {"beta": 13.0, "gamma": 31.0, "k1": 4.0, "k2": 9.0, "kappa1": 17.0, "kappa2": 26.0, "w1": 0.3, "w2": 0.7,
     "d1": 6.0, "safety_distance": 0.09, "braking_gain": 5.0, "braking_band": 0.003},
    {"beta": 40.0, "gamma": 5.0, "k1": 11.0, "k2": 2.5, "kappa1": 9.0, "kappa2": 30.0, "w1": 0.9, "w2": 0.1,
     "joint_limits": "paper", "obstacle_rows": "second_order", "barrier": "paper", "angle_damping": 3.0,
     "q_limit": 1.8, "dq_limit": 1.5, "ddq_limit": 2.5, "vartheta": 0.2},
)


@pytest.mark.parametrize("changes", [{}, *UNEQUAL_PAIRS], ids=["paper", "unequal", "unequal-paper-forms"])
def test_build_qp_is_exactly_its_terms(chain, rng, changes):
    params = Params().replace(**changes)
    for _ in range(5):
        q, dq = rng.uniform(-1.5, 1.5, 4), rng.uniform(-1, 1, 4)
        state, home = chain.state(q, dq), rng.uniform(-1, 1, 4)
        obstacles = ObstacleState(rng.uniform(-0.5, 0.8, (3, 2)), rng.uniform(-0.2, 0.2, (3, 2)),
                                  rng.uniform(-0.5, 0.5, (3, 2)))
        target = PathSample(rng.uniform(0.3, 0.7, 2), rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.1, 0.1, 2))
        qp, near, _ = build_qp(state, home, target, obstacles, params)
        H, c = bicriteria_objective(q, home, params)
        A, b = tracking_rows(state, target, params)
        lo, hi, _ = acceleration_bounds(q, dq, params)
        pieces = nearest_points(state.points, obstacles.pos)
        G, h = obstacle_rows(state, pieces, obstacles, params)
        for built, piece in ((qp.H, H), (qp.c, c), (qp.A, A), (qp.b, b), (qp.lo, lo), (qp.hi, hi), (qp.G, G),
                             (qp.h, h), (near.point, pieces.point), (near.distance, pieces.distance)):
            np.testing.assert_array_equal(built, piece)


@pytest.mark.parametrize("field,value", [("dt", 0.0), ("safety_distance", -0.1), ("w1", float("nan")),
                                         ("rnn_substeps", 0), ("d1", -1.0), ("eps", "fast")])
def test_invalid_parameters_name_the_field_and_value(field, value):
    with pytest.raises(ValueError, match=f"{field}={value!r}"):
        Params(**{field: value})


def test_unknown_parameter_is_refused(params):
    with pytest.raises(ValueError, match="unknown parameter"):
        params.replace(gain=3.0)


def test_exact_obstacle_row_is_the_barrier_of_the_true_distance_to_the_link(chain, params, rng):
    """Default rows: the same identity for h = min over the link of |A - B| - d (the nearest point slides)."""
    params = params.replace(obstacle_rows="second_order")  # the barrier row alone (the braking row: test_joint_limits)
    from armsim.controller.geometry import nearest_points as nearest

    checked_inside = 0
    for _ in range(20):
        q, dq, ddq = rng.uniform(-1.5, 1.5, 4), rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
        B, dB, ddB = rng.uniform(-0.5, 0.5, (2, 2)), rng.uniform(-0.2, 0.2, (2, 2)), rng.uniform(-0.5, 0.5, (2, 2))
        state = chain.state(q, dq)
        near = nearest(state.points, B)
        G, h = obstacle_rows(state, near, ObstacleState(B, dB, ddB), params)

        def barrier(t, link, k, q=q, dq=dq, ddq=ddq, B=B, dB=dB, ddB=ddB):
            points = chain.state(q + dq * t + 0.5 * ddq * t * t, dq).points
            centre = (B + dB * t + 0.5 * ddB * t * t)[k:k + 1]
            return nearest(points, centre).distance[link, 0] - params.safety_distance

        for link in range(4):
            for k in range(2):
                if not 1e-3 < near.lam[link, k] < 1 - 1e-3:
                    continue  # at a joint the nearest point is a fixed material point (the other test)
                checked_inside += 1
                lhs, rhs = _barrier_identity(lambda t, link=link, k=k: barrier(t, link, k), G[link * 2 + k],
                                             h[link * 2 + k], ddq, params)
                assert abs(lhs - rhs) < 1e-3 * max(1.0, abs(rhs)), (link, k, lhs, rhs)
    assert checked_inside >= 10


def test_the_kernel_reads_each_parameter_and_flag_by_its_own_name():
    """The compiled step reads its parameter vector, and the solvers write their verdict, by named indices; the
    names must sit where the vectors put them."""
    from armsim.controller import flags, workspace
    from armsim.controller.solvers.base import SolverResult

    for index, name in enumerate(workspace.KERNEL_PARAMS):
        assert getattr(workspace, name.upper()) == index, name
    params = Params().replace(**UNEQUAL_PAIRS[0])
    vector = workspace.parameter_vector(params)
    for name in ("beta", "gamma", "k1", "k2", "kappa1", "kappa2", "w1", "w2", "braking_gain", "braking_band"):
        assert vector[getattr(workspace, name.upper())] == getattr(params, name), name
    assert vector[workspace.VIABLE] == 1.0 and vector[workspace.BRAKEABLE] == 1.0 and vector[workspace.SLIDING] == 1.0
    for index, name in enumerate(flags.RESULT_FIELDS):
        assert getattr(flags, {"status": "STATUS"}.get(name, name.upper() if "_" in name else "IS_" + name.upper())) \
            == index, name
    result = SolverResult(np.zeros(4), "settling", 0.25, 0.5, relaxed=True, infeasible=False, failed=True)
    verdict = np.array(result.flags(), dtype=float)
    assert verdict[flags.STATUS] == flags.SETTLING and verdict[flags.TRACKING_RESIDUAL] == 0.25
    assert verdict[flags.OBSTACLE_VIOLATION] == 0.5 and verdict[flags.IS_FAILED] == 1.0
    assert SolverResult.from_flags(result.ddq, verdict) == result
