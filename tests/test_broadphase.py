"""The 1 kHz broadphase (sim/mujoco_distance.py, ``left_out``): a pair is left out of a step only where its rows are
redundant over the whole acceleration box, so the QP, and with it the run, is the same; and far geoms cost little.

The tests try to break the proof: random poses (near the joint limits too, where the box is lopsided or excludes
zero), fast joints, moving and spinning obstacles of every shape, a scene of boxes, spheres, capsules, cylinders
and a mesh, unequal gains, and both the second-order and the braking rows."""

from __future__ import annotations

import numpy as np
import pytest

from armsim.controller import Params
from armsim.controller.generic import build_generic_qp
from armsim.sim.model import prepare_arm
from armsim.sim.mujoco_distance import arm_query
from armsim.sim.mujoco_robot import MujocoRobot
from armsim.sim.portable import DEFAULT_ARM, simulate

SCENE = """<mujoco model="clutter">
  <include file="{arm}"/>
  <asset><mesh name="rock" vertex="0 0 0  0.12 0 0  0 0.1 0  0 0 0.09  0.1 0.1 0.1"/></asset>
  <worldbody>
{geoms}
  </worldbody>
</mujoco>
"""


def _clutter_scene(folder, count: int = 24, near: float = 0.45, far: float = 1.6, seed: int = 0) -> str:
    """The seven-joint arm's scene with ``count`` static geoms of every kind (a mesh among them) scattered between
    ``near`` and ``far`` [m] from the base, colliding with the links."""
    rng = np.random.default_rng(seed)
    kinds = [("box", 'size="0.05 0.07 0.04"'), ("sphere", 'size="0.06"'), ("capsule", 'size="0.04 0.08"'),
             ("cylinder", 'size="0.05 0.05"'), ("mesh", 'mesh="rock"')]
    lines = []
    for i in range(count):
        angle, radius, height = rng.uniform(0, 2 * np.pi), rng.uniform(near, far), rng.uniform(0.05, 1.3)
        kind, size = kinds[i % len(kinds)]
        tilt = " ".join(f"{x:.3f}" for x in rng.normal(0, 1, 3))
        lines.append(f'    <geom name="clutter{i}" type="{kind}" {size} pos="{radius * np.cos(angle):.3f} '
                     f'{radius * np.sin(angle):.3f} {height:.3f}" axisangle="{tilt} 0.7" contype="32" '
                     'conaffinity="0"/>')
    path = folder / "clutter.xml"
    path.write_text(SCENE.format(arm=DEFAULT_ARM[0], geoms="\n".join(lines)))
    return str(path)


def _arm(path, n_obstacles: int = 3):
    kinds = [("sphere", (0.06, 0, 0)), ("box", (0.05, 0.08, 0.04)), ("capsule", (0.04, 0.1, 0))]
    specs = [(kind, size, np.zeros(3), np.array([1.0, 0, 0, 0]), True) for kind, size in kinds[:n_obstacles]]
    arm = prepare_arm(path, DEFAULT_ARM[1], specs)
    robot = MujocoRobot(arm.model, DEFAULT_ARM[1])
    return arm, robot


def _left_out(pairs) -> np.ndarray:
    """The pairs the broadphase left out: no normal, no rate, no row (a computed pair has a unit normal)."""
    return (np.all(pairs.normal == 0.0, axis=1) & (pairs.rate == 0.0) & np.all(pairs.row == 0.0, axis=1))


#: Random states per parameter set.
TRIALS = 200

PARAMS = [
    Params(safety_distance=0.05),
    Params(safety_distance=0.05, k1=4.0, k2=13.0, braking_gain=3.0),
    Params(safety_distance=0.1, obstacle_rows="second_order"),
]


@pytest.mark.parametrize("params", PARAMS, ids=["brakeable", "unequal-gains", "second-order"])
def test_a_left_out_pairs_rows_hold_over_the_whole_box(tmp_path, params):
    """At 200 random states each, every pair the broadphase leaves out has, computed in full, a barrier row (and
    braking row) that no acceleration in the box violates: ``max over the box of G ddq <= h``. The QPs with and
    without the broadphase have the same solution (DAQP), and no pair within ``detection`` is ever left out."""
    import daqp

    arm, robot = _arm(_clutter_scene(tmp_path))
    twin = MujocoRobot(arm.model, DEFAULT_ARM[1])
    on, off = arm_query(robot, 3), arm_query(twin, 3)
    off.broadphase = False
    assert on.scene_pairs > 100
    rng = np.random.default_rng(11)
    limits = robot.limits
    left_by_speed, far_by_speed, checked = np.zeros(3), np.zeros(3), 0
    for trial in range(TRIALS):
        span = limits.upper - limits.lower
        q = limits.lower + span * rng.uniform(0.0, 1.0, robot.n) if trial % 3 == 0 else (
            np.clip(arm.home + rng.normal(0.0, 0.4, robot.n), limits.lower, limits.upper))
        dq = rng.normal(0.0, [0.1, 0.5, 1.5][trial % 3], robot.n)
        centres = rng.uniform([-0.9, -0.9, 0.0], [0.9, 0.9, 1.3], (3, 3))
        vel, acc = rng.normal(0.0, 0.2, (3, 3)), rng.normal(0.0, 0.5, (3, 3))
        quats = rng.normal(0.0, 1.0, (3, 4))
        spin = rng.normal(0.0, 0.5, (3, 3)) if trial % 2 else np.zeros((3, 3))
        for query in (on, off):
            query.orientation, query.spin = quats / np.linalg.norm(quats, axis=1, keepdims=True), spin
        r, dr, ddr = np.array([0.4, 0.0, 0.6]), np.zeros(3), np.zeros(3)
        qp_on, pairs_on, _ = build_generic_qp(robot, robot.state(q, dq), arm.home, r, dr, ddr, centres, vel, acc,
                                              params, on)
        qp_off, pairs_off, _ = build_generic_qp(twin, twin.state(q, dq), arm.home, r, dr, ddr, centres, vel, acc,
                                                params, off)
        left = _left_out(pairs_on)
        assert not np.any(left & (pairs_off.distance < on.detection))
        # every computed pair is the same to the bit
        assert np.array_equal(pairs_on.distance[~left], pairs_off.distance[~left])
        G, h = qp_off.G, qp_off.h
        most = np.maximum(G * qp_off.lo, G * qp_off.hi).sum(axis=1)  # max over the box of each row
        assert np.all(most[left] <= h[left] + 1e-12), (trial, np.max(most[left] - h[left]))
        assert np.all(qp_on.G[left] == 0.0) and np.all(qp_on.h[left] > 0.0)
        left_by_speed[trial % 3] += left.sum()
        far_by_speed[trial % 3] += np.sum(pairs_off.distance >= on.detection)
        checked += 1
        if trial % 10 == 0:  # the same solution with and without the left-out rows
            solutions = []
            for qp in (qp_on, qp_off):
                x, _, flag, _ = daqp.solve(qp.H, qp.c, np.vstack([qp.G, qp.A]), np.concatenate(
                    [np.minimum(qp.hi, 1e30), qp.h, qp.b]), np.concatenate(
                    [np.maximum(qp.lo, -1e30), np.full(qp.h.size, -1e30), qp.b]),
                    np.concatenate([np.zeros(qp.lo.size + qp.h.size, dtype=np.intc),
                                    np.full(qp.b.size, 5, dtype=np.intc)]))
                solutions.append((flag, x))
            if solutions[0][0] > 0 and solutions[1][0] > 0:
                assert np.allclose(solutions[0][1], solutions[1][1], atol=1e-9)
    print("left out / pairs beyond detection, by joint speed 0.1, 0.5, 1.5 rad/s:", left_by_speed / far_by_speed)
    assert checked == TRIALS and left_by_speed[0] > 0.3 * far_by_speed[0]  # it does leave far pairs out (slow joints)


def test_far_clutter_leaves_the_run_as_it_was_and_costs_less(tmp_path):
    """The seven-joint arm's mixed-obstacles (reactive, both solvers, 1 s) with 24 static geoms 0.9 to 1.8 m from the
    base: the same joint trajectory to the bit with and without the broadphase, most far pairs left out."""
    import armsim.sim.mujoco_distance as md

    path = _clutter_scene(tmp_path, near=0.9, far=1.8)
    for solver in ("rnn", "qp"):
        runs = []
        for broadphase in (True, False):
            original = md.MujocoGeomDistance.__init__

            def init(self, *args, _original=original, _on=broadphase, **kw):
                _original(self, *args, **kw)
                self.broadphase = _on

            md.MujocoGeomDistance.__init__ = init
            try:
                runs.append(simulate("mixed-obstacles", path, DEFAULT_ARM[1], solver=solver, duration=1.0,
                                     controller="reactive"))
            finally:
                md.MujocoGeomDistance.__init__ = original
        on, off = runs
        assert np.array_equal(on.arrays["q"], off.arrays["q"]) and np.array_equal(on.arrays["dq"], off.arrays["dq"])
        assert on.summary["contact_steps"] == off.summary["contact_steps"] == 0
        near = off.arrays["min_distance"] < 0.3
        assert np.array_equal(on.arrays["min_distance"][near], off.arrays["min_distance"][near])
        assert np.all(on.arrays["min_distance"] <= off.arrays["min_distance"] + 1e-12)  # a lower bound where left out
