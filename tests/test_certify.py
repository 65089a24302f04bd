"""The certifier: its reachability bound holds every motion within the limits, a constructed unavoidable episode is
proven unavoidable (and every controller does hit it), an escapable one is not, a known avoidable episode gets its
certificate (a physics run with zero contacts, kept as a run folder), and a sweep with --certify reports classes
and the headline consistently."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from armsim.controller import Params
from armsim.sim.builtin import get_scenario
from armsim.sim.output import load_log, load_summary
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import CircularMotion, LinearMotion, Obstacle, RunOptions
from armsim.sim.stress import StressConfig, SweepOptions, stress
from armsim.sim.stress.certify import (
    CLASSES,
    CertifyTask,
    certificate_fingerprint,
    certify_episode,
    load_certificates,
    reachability_proof,
    reachable_interval,
    swept_reachability_proof,
)
from armsim.sim.stress.episodes import make_episode
from armsim.sim.stress.store import read_rows

CONTACT = 0.025 + 0.06  # link radius + sphere radius [m]


def test_reachable_interval_holds_every_motion_within_the_limits():
    """Random accelerations within the limits, with the velocity limit kept: the angle never leaves the interval,
    and full acceleration from rest reaches its ends."""
    rng = np.random.default_rng(3)
    q_max, dq_max, ddq_max, dt = 2.0, 2.0, 2.0, 1e-3
    for _ in range(40):
        q0, dq0 = rng.uniform(-1.5, 1.5), rng.uniform(-2.0, 2.0)
        q, dq = q0, dq0
        switch = rng.integers(1, 400)
        a = rng.uniform(-ddq_max, ddq_max)
        for k in range(1, 1500):
            if k % switch == 0:
                a = rng.choice([-ddq_max, ddq_max, rng.uniform(-ddq_max, ddq_max)])
            step = min(max(a, (-dq_max - dq) / dt), (dq_max - dq) / dt)
            q, dq = q + dq * dt + 0.5 * step * dt * dt, dq + step * dt
            if abs(q) > q_max:  # past the angle limit: not a motion within the limits any more
                break
            lo, hi = reachable_interval(q0, dq0, k * dt, q_max, dq_max, ddq_max)
            assert lo - 1e-9 <= q <= hi + 1e-9, (q0, dq0, k, q, lo, hi)
    # full acceleration from rest for 0.5 s: 0.25 rad either way
    assert reachable_interval(0.0, 0.0, 0.5, q_max, dq_max, ddq_max) == pytest.approx((-0.25, 0.25))


def _thrown_sphere(speed: float = 3.0, arrival: float = 0.1):
    """A sphere thrown across the middle of link 1 of the paper's circle start, arriving after ``arrival``."""
    base = get_scenario("circle-static")
    q1 = base.q0[0]
    middle = 0.148 * np.array([math.cos(q1), math.sin(q1)])
    velocity = speed * np.array([math.cos(q1 + math.pi / 2), math.sin(q1 + math.pi / 2)])
    start = middle - arrival * velocity
    return base.with_changes(obstacles=(Obstacle(LinearMotion(tuple(start), tuple(velocity))),), duration=0.6)


def test_constructed_unavoidable_episode_is_proven_and_every_controller_hits_it():
    scenario = _thrown_sphere()
    proof = reachability_proof(scenario, Params())
    assert proof is not None and proof.links == (1,) and proof.time <= 0.1
    assert "link 1" in proof.text()
    # The proof's claim, tried: no controller escapes it.
    for controller in ("reactive", "predictive"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_scenario(scenario, RunOptions(controller=controller, solver="qp"))
        assert result.summary["contact_steps"] > 0, controller


def test_no_proof_where_an_escape_exists():
    """The paper's moving obstacle, which every controller here avoids, and a thrown sphere that arrives late
    enough to dodge: no proof."""
    assert reachability_proof(get_scenario("circle-dynamic"), Params()) is None
    late = _thrown_sphere(speed=0.5, arrival=1.5).with_changes(duration=2.0)
    assert reachability_proof(late, Params()) is None


def _thrown_at(link: int, arrival: float, speed: float = 3.0, radius: float = 0.06):
    """A sphere thrown across the middle of link ``link`` (1-based) of the circle start, arriving after
    ``arrival`` [s]."""
    base = get_scenario("circle-static")
    angles = np.cumsum(base.q0)
    lengths = np.asarray(base.link_lengths)
    joints = np.vstack([np.zeros(2), np.cumsum(lengths[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1), 0)])
    middle = 0.5 * (joints[link - 1] + joints[link])
    velocity = speed * np.array([math.cos(angles[link - 1] + math.pi / 2), math.sin(angles[link - 1] + math.pi / 2)])
    return base.with_changes(obstacles=(Obstacle(LinearMotion(tuple(middle - arrival * velocity), tuple(velocity)),
                                                 radius=radius),), duration=0.8)


def _least_surface_distance(scenario, q: np.ndarray, t: float) -> np.ndarray:
    """(P,) each pose's least capsule-sphere surface distance at ``t`` [m], in plain numpy."""
    from armsim.sim.model import load_scene
    from armsim.sim.scenarios import obstacle_trajectories

    radii = load_scene().link_radius
    centres = obstacle_trajectories(scenario.obstacles, np.array([t]))[0][0]  # (K, 2)
    angles = np.cumsum(q, axis=1)
    steps = np.asarray(scenario.link_lengths)[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    ends = np.cumsum(steps, axis=1)
    starts = ends - steps
    least = np.full(q.shape[0], np.inf)
    for i in range(q.shape[1]):
        a, b = starts[:, i, None, :], ends[:, i, None, :]
        u = np.clip(np.sum((centres - a) * (b - a), -1) / np.sum((b - a) ** 2, -1), 0.0, 1.0)[..., None]
        gap = np.linalg.norm(a + u * (b - a) - centres, axis=-1) - radii[i] - np.array(
            [o.radius for o in scenario.obstacles])
        least = np.minimum(least, gap.min(axis=1))
    return least


@pytest.mark.parametrize("link", [1, 2, 3, 4])
def test_the_whole_chain_bound_proves_a_sphere_thrown_at_any_link_and_every_reachable_pose_touches(link):
    """A sphere thrown across any link, the distal ones too (which a bound on links 1-2 cannot see), is proven
    unavoidable; the proof is tried hard: 20,000 random poses of the box of reachable angles at its instant, its
    corners and its faces' centres, each touches (a plain numpy distance, not the proof's); and a sphere arriving
    late enough to dodge is not proven."""
    from armsim.sim.stress.certify import reachable_interval

    params, scenario = Params(), _thrown_at(link, 0.1)
    proof = reachability_proof(scenario, params)
    assert proof is not None and proof.links == (link,) and proof.time <= 0.1, proof
    box = np.array([reachable_interval(q, dq, proof.time, params.q_limit, params.dq_limit, params.ddq_limit)
                    for q, dq in zip(scenario.q0, scenario.dq0, strict=True)])
    rng = np.random.default_rng(link)
    corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(len(box), -1).T
    faces = np.repeat(box.mean(axis=1)[None], 2 * len(box), axis=0)
    for j in range(len(box)):
        faces[2 * j, j], faces[2 * j + 1, j] = box[j]
    poses = np.vstack([rng.uniform(box[:, 0], box[:, 1], (20_000, len(box))), corners, faces])
    assert np.all(_least_surface_distance(scenario, poses, proof.time) < 0.0)
    assert reachability_proof(_thrown_at(link, 1.5, speed=0.5).with_changes(duration=2.0), params) is None


def test_the_reachable_box_holds_every_motion_within_the_limits():
    """Random bang-bang motions of the paper's arm within its acceleration and speed limits (from the circle start,
    at rest): at every time their angles lie in the box the proof splits."""
    from armsim.sim.stress.certify import reachable_interval

    params, q0 = Params(), np.asarray(get_scenario("circle-static").q0)
    rng, dt = np.random.default_rng(4), 1e-3
    q, dq = np.repeat(q0[None], 500, axis=0), np.zeros((500, q0.size))
    sign = rng.choice([-1.0, 1.0], size=q.shape)
    for k in range(1, 801):
        flip = rng.random(q.shape) < 0.005
        sign[flip] = -sign[flip]
        faster = np.clip(dq + sign * params.ddq_limit * dt, -params.dq_limit, params.dq_limit)
        q, dq = q + 0.5 * (dq + faster) * dt, faster  # exact for a constant acceleration within the step
        if k % 100 == 0:
            for j in range(q0.size):
                lo, hi = reachable_interval(q0[j], 0.0, k * dt, params.q_limit, params.dq_limit, params.ddq_limit)
                inside = (q[:, j] >= lo - 1e-9) & (q[:, j] <= hi + 1e-9)
                assert inside[np.abs(q[:, j]) <= params.q_limit].all()


def _closing_on_link_1(duration: float, alpha0: float = 0.9, rate: float = 0.1):
    """Two spheres on a circle of 0.2 m about the base, ``alpha0`` [rad] either side of link 1 of the circle start,
    closing in on it at ``rate`` [rad/s] each: link 1 (the circle start's, straight up) touches one where its
    angle is within asin(0.085 / 0.2) = 0.439 rad of a sphere's, so from 4.61 s no angle between them is clear,
    and the link cannot pass a sphere to the clear angles beyond."""
    base = get_scenario("circle-static")
    up = base.q0[0]
    spheres = (Obstacle(CircularMotion((0.0, 0.0), 0.2, -rate, up + alpha0)),
               Obstacle(CircularMotion((0.0, 0.0), 0.2, rate, up - alpha0)))
    return base.with_changes(obstacles=spheres, duration=duration)


def _random_motions(scenario, params, count: int, until: float, seed: int, dt: float = 2e-3):
    """(count, T, n) angles of random motions from the scenario's start within the limits (piecewise constant
    accelerations, full or random, switched at random; speeds clipped; a joint at its angle limit stops)."""
    rng = np.random.default_rng(seed)
    q = np.repeat(np.asarray(scenario.q0, dtype=float)[None], count, axis=0)
    dq = np.repeat(np.asarray(scenario.dq0, dtype=float)[None], count, axis=0)
    a = rng.uniform(-1, 1, q.shape) * params.ddq_limit
    out = []
    for _ in range(int(round(until / dt)) + 1):
        out.append(q.copy())
        switch = rng.random(q.shape) < dt / rng.uniform(0.05, 0.5, q.shape)
        a = np.where(switch, rng.choice([-1.0, 1.0, 0.5, -0.5, 0.0], q.shape) * params.ddq_limit, a)
        faster = np.clip(dq + a * dt, -params.dq_limit, params.dq_limit)
        q, dq = q + 0.5 * (dq + faster) * dt, faster
        beyond = np.abs(q) > params.q_limit
        q, dq = np.clip(q, -params.q_limit, params.q_limit), np.where(beyond, 0.0, dq)
    return np.stack(out, axis=1), np.arange(len(out)) * dt


def test_the_swept_bound_proves_a_link_trapped_between_spheres_that_close_in_and_no_motion_escapes():
    """Two spheres closing in on link 1 from either side: the instant bound cannot prove it (poses beyond the
    spheres are in reach), the bound through time does, no sooner than the spheres close (4.61 s) and within 0.2 s
    of it; 3,000 random motions within the limits, and the arm held still, each touch with link 1 or 2 by the
    proof's time (a plain numpy distance over the first two links, not the proof's). The same spheres with the
    episode ending at 4.3 s (the arm held still clears them by 6 mm to the end) are not proven."""
    params = Params()
    trapped = _closing_on_link_1(6.0)
    assert reachability_proof(trapped, params) is None
    proof = swept_reachability_proof(trapped, params)
    assert proof is not None and proof.links == 2 and 4.61 <= proof.time <= 4.81, proof
    assert "through time" in proof.text() and "links 1 to 2" in proof.text()
    two = trapped.with_changes(link_lengths=trapped.link_lengths[:2], q0=trapped.q0[:2], dq0=trapped.dq0[:2])
    motions, times = _random_motions(two, params, 3000, proof.time, seed=5)
    motions = np.concatenate([motions, np.repeat(np.asarray(two.q0)[None, None], len(times), axis=1)])
    touched = np.zeros(motions.shape[0], dtype=bool)
    for k in range(0, len(times), 5):
        touched |= _least_surface_distance(two, motions[:, k], times[k]) < 0.0
    touched |= _least_surface_distance(two, motions[:, -1], times[-1]) < 0.0
    assert touched.all(), int((~touched).sum())

    escapable = _closing_on_link_1(4.3)
    still = min(_least_surface_distance(escapable, np.asarray(escapable.q0)[None], t)[0]
                for t in np.arange(0.0, 4.3 + 1e-9, 0.01))
    assert still > 0.005
    assert swept_reachability_proof(escapable, params) is None


def test_a_sweep_episode_only_the_swept_bound_proves_is_unavoidable_and_no_random_motion_escapes(monkeypatch,
                                                                                                  tmp_path):
    """Episode 127 of seed 0 (every controller collides; no witness is found): the instant bound proves nothing,
    the bound through time proves links 1 and 2 touch by about 2.9 s, and 3,000 random motions within the limits
    touch by then. The certifier calls it unavoidable with that proof where no witness is found (the witness
    searches stubbed here: they take half a minute on this episode and find none)."""
    import armsim.sim.stress.certify as certify

    config = StressConfig()
    params, scenario = config.controller_params(), make_episode(0, 127, config).scenario
    assert reachability_proof(scenario, params) is None
    proof = swept_reachability_proof(scenario, params)
    assert proof is not None and 2.5 < proof.time < 3.5, proof
    two = scenario.with_changes(link_lengths=scenario.link_lengths[:2], q0=scenario.q0[:2], dq0=scenario.dq0[:2])
    motions, times = _random_motions(two, params, 3000, proof.time, seed=6)
    touched = np.zeros(motions.shape[0], dtype=bool)
    for k in range(0, len(times), 5):
        touched |= _least_surface_distance(two, motions[:, k], times[k]) < 0.0
    assert touched.all(), int((~touched).sum())
    monkeypatch.setattr(certify, "planner_witness", lambda *a, **k: (False, "planner: none"))
    monkeypatch.setattr(certify, "route_witness", lambda *a, **k: (False, "route: none"))
    row = certify_episode(CertifyTask(0, 127, config, str(tmp_path)))
    assert row["certificate"] == "unavoidable" and row["certificate_detail"] == proof.text()


@pytest.mark.parametrize("index", [97, 188])
def test_the_swept_bound_proves_no_episode_that_has_a_witness(index):
    """Episodes 97 and 188 of seed 0 collide with the controllers, and their only witnesses are timed routes
    (legs and waits in joint space) that the certifier replays in physics with zero contacts: the bound through
    time must not prove them."""
    config = StressConfig()
    assert swept_reachability_proof(make_episode(0, index, config).scenario, config.controller_params()) is None


@pytest.mark.slow
def test_known_avoidable_episode_gets_its_certificate(tmp_path):
    """Episode 11 of seed 0 collides with the reactive controller (454 contact steps with DAQP); the planner that
    knows the obstacles' future avoids it, and its physics run, kept as a run folder, has zero contacts."""
    config = StressConfig()
    episode = make_episode(0, 11, config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reactive = run_scenario(episode.scenario, RunOptions(controller="reactive", solver="qp"))
    assert reactive.summary["contact_steps"] > 0
    folder = tmp_path / "certificate"
    result = certify_episode(CertifyTask(0, 11, config, str(folder)))
    assert result["certificate"] == "avoidable", result
    log, summary = load_log(folder), load_summary(folder)  # a run folder that `armsim render` can replay
    assert int(log["contacts"].sum()) == 0
    assert summary["joint_limit_violations"] == 0 and summary["certificate"]["class"] == "avoidable"
    assert log["min_distance"].min() > CONTACT
    assert np.abs(log["q"]).max() <= Params().q_limit


@pytest.mark.slow
def test_sweep_with_certify_classes_every_episode_and_reports_the_headline(tmp_path):
    out = tmp_path / "sweep"
    options = SweepOptions(episodes=6, seed=5, workers=2, videos=0, certify=True, controller="reactive",
                           solver="qp", config=StressConfig(duration=4.0))
    summary = stress(out, options, progress=False)
    rows = read_rows(out / "episodes.csv")
    assert all(r["certificate"] in CLASSES and r["certificate_detail"] for r in rows)
    for r in rows:
        if r["collision"] == "false":
            assert r["certificate"] == "avoidable" and r["certificate_detail"].startswith("own run")
    cert = summary["certification"]
    collided = [r for r in rows if r["collision"] == "true"]
    assert collided  # there is something to certify
    assert sum(cert["collision_episodes"].values()) == len(collided)
    assert cert["avoidable_episodes"] == sum(r["certificate"] == "avoidable" for r in rows)
    assert cert["collisions_in_avoidable_episodes"] == cert["collision_episodes"]["avoidable"]
    # The headline counts every collision: the undetermined ones in the upper bound, over every episode but the
    # proven unavoidable ones.
    open_episodes = sum(r["certificate"] != "unavoidable" for r in rows)
    assert cert["episodes_not_proven_unavoidable"] == open_episodes
    assert cert["collision_rate_upper_bound"] == pytest.approx(
        sum(r["certificate"] != "unavoidable" for r in collided) / open_episodes)
    assert (out / summary["figures"]["certification"]).is_file()
    stored = json.loads((out / "certificates.json").read_text())
    assert stored["fingerprint"] == certificate_fingerprint(5, StressConfig(duration=4.0))
    assert sorted(int(k) for k in stored["certificates"]) == sorted(int(r["episode"]) for r in collided)
    for r in rows:
        if r["certificate"] == "avoidable" and r["collision"] == "true":
            assert (out / "certificates" / f"episode_{int(r['episode']):05d}" / "log.npz").is_file()


def test_stored_certificates_hold_only_for_their_fingerprint(tmp_path):
    """A certificate depends on the code, the model, the seed and the generator: one stored for another is not
    reused."""
    config = StressConfig(duration=4.0)
    fingerprint = certificate_fingerprint(5, config)
    assert fingerprint != certificate_fingerprint(6, config)
    assert fingerprint != certificate_fingerprint(5, StressConfig(duration=5.0))
    store = tmp_path / "certificates.json"
    store.write_text(json.dumps({"fingerprint": fingerprint, "certificates": {"3": ["avoidable", "x"]}}))
    assert load_certificates(store, fingerprint) == {"3": ["avoidable", "x"]}
    assert load_certificates(store, certificate_fingerprint(6, config)) == {}
    store.write_text(json.dumps({"3": ["avoidable", "x"]}))  # the layout before fingerprints
    assert load_certificates(store, fingerprint) == {}
    store.write_text("{not json")
    assert load_certificates(store, fingerprint) == {}


@pytest.mark.slow
def test_an_episode_every_planner_setting_loses_gets_a_route_certificate(tmp_path):
    """Episode 85 of seed 4 with one slow obstacle: its sphere slides along the arm into the pocket at the base, and
    every planner setting collides (a local plan goes round the wrong way). The route witness finds a joint-space
    route to a pose that keeps clear of the sphere's whole path, and its physics run, kept as a run folder, has
    zero contacts and keeps the limits."""
    from armsim.sim.stress.certify import PLANNER_CLEARANCE, contact_distance
    from armsim.sim.stress.routes import find_route

    config = StressConfig(obstacles=(1, 1), speed=(0.01, 0.05))
    scenario = make_episode(4, 85, config).scenario
    contact = contact_distance(config)
    params = Params(safety_distance=contact + PLANNER_CLEARANCE)
    route, least = find_route(scenario, params, contact + PLANNER_CLEARANCE + 0.01)
    assert route is not None and least >= contact + PLANNER_CLEARANCE + 0.01
    assert np.abs(route.points).max() <= params.q_limit  # within the limits, and so is every pose between them
    folder = tmp_path / "certificate"
    result = certify_episode(CertifyTask(4, 85, config, str(folder)))
    # The detail is the route witness's only if every planner setting failed first.
    assert result["certificate"] == "avoidable" and result["certificate_detail"].startswith("route witness"), result
    log, summary = load_log(folder), load_summary(folder)
    assert int(log["contacts"].sum()) == 0 and summary["joint_limit_violations"] == 0
    assert log["min_distance"].min() > CONTACT
    assert np.abs(log["q"]).max() <= params.q_limit
    # The run followed the route (the same, seeded search) to the pose it waits at.
    np.testing.assert_allclose(summary["certificate"]["settings"]["route"], route.points)
    assert np.abs(log["q"][-1] - route.points[-1]).max() < 0.2, (log["q"][-1], route.points[-1])


def test_a_route_leg_timed_by_move_time_keeps_the_joint_limits_and_bad_routes_are_refused():
    """Every leg of a route starts and ends at rest, reaches its pose, and timed by move_time keeps each joint's
    speed and acceleration limits (finite differences of the sampled motion); settings with a malformed route are
    refused in one line."""
    from armsim.controller.errors import InvalidParameterError
    from armsim.controller.predictive import HorizonSettings
    from armsim.controller.routes import Route, move_time

    rng = np.random.default_rng(3)
    velocity, acceleration = np.array([2.0, 1.0, 0.5]), np.array([2.0, 4.0, 1.0])
    points = rng.uniform(-2.0, 2.0, (4, 3))
    durations = move_time(np.diff(points, axis=0), velocity, acceleration)
    route = Route(1.0, points, durations)
    dt = 1e-4
    times = np.arange(0.5, route.end + 0.5, dt)
    q = route.poses(times)
    dq, ddq = np.diff(q, axis=0) / dt, np.diff(q, n=2, axis=0) / dt ** 2
    assert np.all(np.abs(dq) <= velocity * (1 + 1e-3))
    assert np.all(np.abs(ddq) <= acceleration * (1 + 1e-2))
    assert np.abs(dq).max(axis=0).max() > 0.5 * velocity.min()  # it does move, at the pace of the slowest joint
    starts = 1.0 + np.concatenate([[0.0], np.cumsum(durations)])
    np.testing.assert_allclose(route.poses(starts), points, atol=1e-12)  # through every pose, then held
    np.testing.assert_allclose(route.poses([route.end + 5.0])[0], points[-1])
    for bad in ({"route": ((0.0, 0.0), (1.0, 1.0)), "route_durations": ()},
                {"route": ((0.0, 0.0), (1.0,)), "route_durations": (1.0,)},
                {"route": ((0.0, float("nan")), (1.0, 1.0)), "route_durations": (1.0,)},
                {"route": ((0.0, 0.0), (1.0, 1.0)), "route_durations": (0.0,)}):
        with pytest.raises(InvalidParameterError, match="route"):
            HorizonSettings(**bad)


def _row(episode: int, avoidance: bool, collision: bool, limits: int = 0) -> dict:
    return {"episode": str(episode), "avoidance": "true" if avoidance else "false",
            "collision": "true" if collision else "false", "joint_limit_violations": str(limits), "error": "",
            "certificate": "", "certificate_detail": ""}


def test_the_headline_counts_every_collision_and_the_baseline_takes_its_episode_s_class(tmp_path):
    """Own-run classes, stored certificates, the --baseline rows classed as their episodes; the two bounds over the
    episodes not proven unavoidable, the undetermined collisions in the upper one."""
    from armsim.sim.stress.certify import CERTIFICATES_FILE, certification_summary, certify_sweep_rows

    rows = [_row(0, True, False), _row(1, True, True), _row(2, True, True), _row(3, True, True),
            _row(4, True, False, limits=3)] + [_row(k, False, True) for k in range(5)]
    known = {"1": ["avoidable", "a witness"], "2": ["undetermined", "none found"], "3": ["unavoidable", "a proof"]}
    (tmp_path / CERTIFICATES_FILE).write_text(json.dumps({"fingerprint": "fp", "certificates": known}))
    certify_sweep_rows(rows, tmp_path, "fp", None, None, workers=1, desc="certify", progress=False)
    assert [r["certificate"] for r in rows] == ["avoidable", "avoidable", "undetermined", "unavoidable",
                                                "undetermined"] * 2
    assert all(r["certificate_detail"].startswith("the episode's") for r in rows[5:])
    c = certification_summary(rows)
    assert c["collision_episodes"] == {"unavoidable": 1, "avoidable": 1, "undetermined": 1}
    assert c["episodes_not_proven_unavoidable"] == 4
    assert (c["collision_rate_lower_bound"], c["collision_rate_upper_bound"]) == (0.25, 0.5)
    assert c["collision_rate_in_avoidable_episodes"] == 0.5  # the older headline: 1 of the 2 avoidable
    b = c["without_avoidance"]
    assert b["collision_episodes"] == {"unavoidable": 1, "avoidable": 2, "undetermined": 2}
    assert (b["collision_rate_lower_bound"], b["collision_rate_upper_bound"]) == (0.5, 1.0)


def test_the_upper_bound_never_improves_when_the_certifier_gets_weaker():
    """Over random classed sweeps, every weakening of the certifier (a witness lost: avoidable to undetermined; a
    proof lost: unavoidable to undetermined) leaves the upper bound where it was or raises it, and a lost witness
    never raises the lower bound."""
    from armsim.sim.stress.certify import collision_bounds

    rng = np.random.default_rng(11)
    for _ in range(300):
        rows = []
        for k in range(int(rng.integers(1, 30))):
            collision = bool(rng.random() < 0.4)
            name = str(rng.choice(CLASSES)) if collision else "avoidable"
            rows.append({**_row(k, True, collision), "certificate": name})
        before = collision_bounds(rows)
        weaker = [dict(r) for r in rows]
        for r in weaker:
            if r["certificate"] != "undetermined" and rng.random() < 0.3:
                r["certificate"] = "undetermined"
        after = collision_bounds(weaker)
        if before["collision_rate_upper_bound"] is None:
            continue
        assert after["collision_rate_upper_bound"] >= before["collision_rate_upper_bound"] - 1e-12
        lost_proofs = any(a["certificate"] == "unavoidable" and b["certificate"] != "unavoidable"
                          for a, b in zip(rows, weaker, strict=True))
        if not lost_proofs:
            assert after["collision_rate_lower_bound"] <= before["collision_rate_lower_bound"] + 1e-12


def test_a_timed_route_with_waits_keeps_clear_where_no_single_route_does():
    """Episode 92 of the default sweep's seed 0: no one route to a pose held to the end keeps the route witness's
    clearance (the search of find_route), but legs and waits searched in time do: the route starts at the start
    pose at rest, keeps the clearance at every time it was checked at, stays within the joint limits and keeps
    each leg within the speed and acceleration limits (its replay in physics had 0 contacts: the note of issue
    38)."""
    from armsim.controller import PlanarChain
    from armsim.controller.predictive import HorizonSettings, PlanarLinearizer, PlanLimits
    from armsim.controller.routes import move_time
    from armsim.sim.scenarios import obstacle_trajectories
    from armsim.sim.stress.certify import PLANNER_CLEARANCE, contact_distance
    from armsim.sim.stress.routes import ROUTE_MARGIN, ROUTE_STEP, find_route, first_contact, timed_route

    config = StressConfig()
    scenario = make_episode(0, 92, config).scenario
    params = Params(safety_distance=contact_distance(config) + PLANNER_CLEARANCE)
    keep = params.safety_distance + ROUTE_MARGIN
    assert find_route(scenario, params, keep)[0] is None
    route = timed_route(scenario, params, keep)
    # it covers the episode (a last leg that reaches the end clear may finish after it)
    assert route is not None and route.start == 0.0 and route.end >= scenario.duration - 1e-9
    np.testing.assert_array_equal(route.points[0], scenario.q0)
    grid = np.arange(0.0, scenario.duration + 1e-9, ROUTE_STEP)
    poses = route.poses(grid)
    centres = obstacle_trajectories(scenario.obstacles, grid)[0]
    chain = PlanarChain(scenario.link_lengths)
    assert first_contact(PlanarLinearizer(chain), poses, centres, keep) == grid.size
    limits = PlanLimits.symmetric(chain.n, params, HorizonSettings())
    assert np.all(poses >= limits.lower - 1e-12) and np.all(poses <= limits.upper + 1e-12)
    legs = np.diff(route.points, axis=0)
    assert np.all(route.durations + 1e-9 >= move_time(legs, limits.velocity, limits.acceleration))
    assert len(route.points) > 3  # more than one leg and its wait: a way out in time
