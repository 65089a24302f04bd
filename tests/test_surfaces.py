"""The distance between two moving primitives and its derivatives (controller/surfaces.py), against MuJoCo: along
random rigid motions (translation, spin, both accelerating), the predicted first and second derivatives equal
finite differences of ``mj_geomDistance`` in time."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from armsim.controller.errors import InvalidParameterError
from armsim.controller.surfaces import Primitive, distance_rates, rigid_motion

SIZES = {"sphere": (0.05, 0.0, 0.0), "capsule": (0.04, 0.12, 0.0), "box": (0.06, 0.1, 0.04),
         "cylinder": (0.05, 0.08, 0.0), "ellipsoid": (0.05, 0.09, 0.07)}
#: The pairs the any-arm issue names, and the link capsule against the two MuJoCo solves by its convex solver.
PAIRS = [("capsule", "sphere"), ("capsule", "box"), ("capsule", "capsule"), ("box", "sphere"),
         ("cylinder", "capsule"), ("capsule", "cylinder"), ("capsule", "ellipsoid")]


def _expm(w):
    th = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-14:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K


def _model(kind_a, kind_b):
    def geom(name, kind):
        size = " ".join(str(v) for v in SIZES[kind])
        return f'<body name="{name}" mocap="true"><geom name="{name}" type="{kind}" size="{size}"/></body>'

    m = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{geom('a', kind_a)}{geom('b', kind_b)}</worldbody>"
                                       "</mujoco>")
    m.opt.ccd_tolerance, m.opt.ccd_iterations = 1e-12, 500  # the convex solver's pairs, to rounding
    return m


def _trial(model, data, kinds, rng):
    """(mj distance, predicted rates, finite-difference D', D'') of one random configuration and motion, or None
    where a feature switch falls within the difference's window (D is not twice differentiable there)."""
    bodies = []
    for i in range(2):
        p0 = rng.uniform(-0.05, 0.05, 3)
        if i == 1:
            direction = rng.normal(size=3)
            p0 = p0 + direction / np.linalg.norm(direction) * rng.uniform(0.2, 0.3)
        bodies.append((p0, _expm(rng.normal(size=3)), rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3),
                       rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)))
    fromto, quat = np.zeros(6), np.zeros(4)

    def distance(t):
        for i, (p0, R0, v, a, w, alpha) in enumerate(bodies):
            data.mocap_pos[i] = p0 + v * t + 0.5 * a * t * t
            mujoco.mju_mat2Quat(quat, (_expm(w * t + 0.5 * alpha * t * t) @ R0).ravel())
            data.mocap_quat[i] = quat
        mujoco.mj_kinematics(model, data)
        return mujoco.mj_geomDistance(model, data, 0, 1, 10.0, fromto)

    d0 = distance(0.0)
    if d0 <= 1e-3:
        return None
    ends = fromto.copy()
    prims = [Primitive(kinds[i], SIZES[kinds[i]], b[0], b[1]) for i, b in enumerate(bodies)]
    motions = [rigid_motion(p0, v, a, w, alpha) for p0, _, v, a, w, alpha in bodies]
    rates = distance_rates(prims[0], prims[1], ends[:3], ends[3:], motions[0], motions[1])

    def second(h):
        return (distance(h) - 2 * d0 + distance(-h)) / h ** 2

    def first(h):
        return (distance(h) - distance(-h)) / (2 * h)

    h = 2e-3  # Richardson's extrapolation of central differences: error O(h^4)
    coarse, fine = (4 * second(h / 2) - second(h)) / 3, (4 * second(h / 4) - second(h / 2)) / 3
    if abs(coarse - fine) > 1e-4 * max(abs(fine), 1e-2):
        return None
    return d0, rates, (4 * first(h / 2) - first(h)) / 3, fine


@pytest.mark.parametrize("kinds", PAIRS, ids=[f"{a}-{b}" for a, b in PAIRS])
def test_predicted_second_derivative_equals_mujocos_finite_difference(kinds):
    model = _model(*kinds)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(sum(map(ord, "".join(kinds))))
    checked, slid = 0, 0
    for _ in range(40):
        trial = _trial(model, data, kinds, rng)
        if trial is None:
            continue
        d0, rates, rate, curvature = trial
        assert abs(rates.distance - d0) < 1e-9  # |fromto| and the returned distance, to the solver's rounding
        assert abs(rates.rate - rate) <= 1e-6 * max(1.0, abs(rate)), (rates.rate, rate)
        assert abs(rates.drift - curvature) <= 1e-3 * max(abs(curvature), 1e-2), (rates.drift, curvature)
        checked += 1
        slid += abs(rates.sliding) > 1e-3
    assert checked >= 30, checked
    assert slid >= 10, slid  # the nearest points slid in most trials: the correction was tested, not idle


def test_a_material_point_pair_alone_misses_the_sliding():
    """Without the sliding correction the second derivative is wrong by far more than the tolerance: the test
    above can fail."""
    model = _model("capsule", "box")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        trial = _trial(model, data, ("capsule", "box"), rng)
        if trial is not None:
            _, rates, _, curvature = trial
            worst = max(worst, abs(rates.drift + rates.sliding - curvature) / max(abs(curvature), 1e-2))
    assert worst > 1e-2


def test_touching_primitives_and_unknown_kinds_are_refused():
    eye = np.eye(3)
    with pytest.raises(InvalidParameterError, match="kind"):
        Primitive("torus", (0.1,), np.zeros(3), eye)
    a = Primitive("sphere", (0.1, 0, 0), np.zeros(3), eye)
    still = rigid_motion(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidParameterError, match="touch"):
        distance_rates(a, a, np.zeros(3), np.zeros(3), still, still)
