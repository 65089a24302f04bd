"""The certifier: each collision episode of a sweep gets a class, with its evidence.

- *unavoidable*: a reachability bound proves that, at some instant, every pose of the whole chain that the joint
  limits let the arm reach from its start has some link touching an obstacle. The bound is an outer one: each
  joint is a double integrator with ``|ddq| <= ddq_max``, ``|dq| <= dq_max``, ``|q| <= q_max`` (the hard limits,
  not the controllers' margins), and its reachable angles at time t lie in the interval that full acceleration
  towards each side would sweep, so every reachable pose lies in the box of those intervals. The box is split
  (branch and bound, :func:`_box_in_contact`) until every part is proven in contact: a part is, when at its
  centre some link's surface distance to an obstacle is below minus the Lipschitz margin of the part (a point of
  link i moves at most ``sum over j <= i of (the chain's length from joint j to link i's end) x half-width j``),
  so the proof holds for every pose of the part, not its centre alone. One pose found clear ends the instant.
  Where no witness is found either, a second proof follows the set through time
  (:func:`swept_reachability_proof`): the poses of the first two links that the arm can be in without having
  touched, on a grid of joint cells that grows by one cell per time a joint at its speed limit takes to cross
  one, each cell dropped once the same split proves every pose of it in contact; when none is left, every motion
  has touched. It proves an arm trapped between obstacles that close in, though poses beyond them are in reach
  at every instant.
- *avoidable*: an offline planner that knows the obstacles' true future (the predictive controller with an exact
  predictor and a safety distance just above contact, tried with a few settings) found a motion within the
  limits, and its run in MuJoCo physics had zero contacts and no joint past its limit by more than the servo
  error. That run is the certificate: it is kept as a run folder (``log.npz``, ``summary.json``), which
  ``armsim render`` turns into a video. Where every planner setting fails, a global search for a joint-space
  route to a pose that stays clear, then for legs and waits in time (:mod:`~sim.stress.routes`), is tried; the
  run that follows it is the witness then.
- *undetermined*: neither.

An episode the controller itself ran without contact and within the limits is avoidable by its own run.
"""

from __future__ import annotations

import functools
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from armsim.controller import Params
from armsim.controller.geometry import _nearest_points
from armsim.controller.kernel_cache import source_hash
from armsim.controller.kinematics import _forward
from armsim.controller.predictive import HorizonSettings
from armsim.sim.figures import _pyplot, _save
from armsim.sim.model import DEFAULT_SCENE, load_scene
from armsim.sim.output import _write_atomically
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import RunOptions, Scenario, obstacle_trajectories
from armsim.sim.stress.episodes import StressConfig, make_episode
from armsim.sim.stress.errors import StressError
from armsim.sim.stress.routes import TrueFuture, keep_certificate, route_witness
from armsim.sim.stress.store import csv_flag as _flag
from armsim.sim.workers import completed, process_pool

CLASSES = ("unavoidable", "avoidable", "undetermined")

#: The planner's safety distance is the contact distance (link radius + sphere radius) plus this [m].
PLANNER_CLEARANCE = 0.007

#: Settings the certifier's planner tries, in order, until one run has zero contacts. Each is a valid witness on
#: its own; trying several only finds more of them (measured on seed 0: docs/lab_notes/safety_log.md,
#: Certified: earlier versions).
PLANNER_SETTINGS: tuple[dict, ...] = (
    {"tracking_weight": 10.0},
    {"tracking_weight": 10.0, "horizon": 3.0, "intervals": 15},
    {"tracking_weight": 1.0, "posture_weight": 0.0},
    {"tracking_weight": 10.0, "band": 1.0, "band_weight": 10000.0},
    {"tracking_weight": 10.0, "proximal_weight": 0.0},
    {"tracking_weight": 10.0, "horizon": 3.0, "intervals": 15, "proximal_weight": 0.0},
)

#: Time step of the reachability check [s].
REACH_DT = 0.01
#: Parts of the box split at one instant before the check gives that instant up.
REACH_BUDGET = 20_000
#: Random poses tried first at each instant: one that is clear ends the instant at once.
REACH_PROBES = 64


# ------------------------------------------------------------------------------------------- reachability


def reachable_interval(q0: float, dq0: float, t: float, q_max: float, dq_max: float,
                       ddq_max: float) -> tuple[float, float]:
    """An outer bound of the angles [rad] a joint can be at after ``t`` [s] from ``q0`` [rad], ``dq0`` [rad/s]
    (:func:`reachable_range` with the symmetric range ``[-q_max, q_max]``)."""
    return reachable_range(q0, dq0, t, -q_max, q_max, dq_max, ddq_max)


def reachable_range(q0: float, dq0: float, t: float, lower: float, upper: float, dq_max: float,
                    ddq_max: float) -> tuple[float, float]:
    """An outer bound of the positions one joint can be at after ``t`` [s] from ``q0``, ``dq0``, within its range
    ``[lower, upper]``, speed ``dq_max`` and acceleration ``ddq_max`` limits.

    Full acceleration towards a side until the velocity limit, then coasting, sweeps the farthest angle on that
    side; clipped to the range.
    """
    def farthest(v0: float) -> float:
        v0 = min(v0, dq_max)
        rise = max(0.0, (dq_max - v0) / ddq_max)
        if t <= rise:
            return v0 * t + 0.5 * ddq_max * t * t
        return v0 * rise + 0.5 * ddq_max * rise * rise + dq_max * (t - rise)

    return max(lower, q0 - farthest(-dq0)), min(upper, q0 + farthest(dq0))


@dataclass(frozen=True)
class ReachProof:
    """A proof of unavoidability: at ``time`` [s] every reachable pose of the chain has a link in contact;
    ``links``: the links the contacts were found on (1-based), ``parts``: how many parts of the box it took."""

    time: float
    links: tuple[int, ...]
    parts: int = 1

    def text(self) -> str:
        which = ", ".join(str(k) for k in self.links)
        return (f"reachability: at t = {self.time:.2f} s every pose of the chain within the limits touches an "
                f"obstacle (with link {which}; {self.parts} parts of the box of reachable angles)")


def reachability_proof(scenario: Scenario, params: Params, until: float | None = None,
                       link_radius=None) -> ReachProof | None:
    """A proof that every motion within the limits collides (see the module's description), or None. A link is in
    contact with a sphere where their surfaces overlap (centre-line distance below the capsule's radius plus the
    sphere's).

    Args:
        until: look up to this time [s] (default: the episode's end).
        link_radius: (n,) the links' capsule radii [m] (default: the paper arm's model).
    """
    lengths = np.asarray(scenario.link_lengths, dtype=float)
    radii = np.asarray(paper_link_radius() if link_radius is None else link_radius, dtype=float)
    obstacle_radii = np.array([o.radius for o in scenario.obstacles], dtype=float)
    q0, dq0 = np.asarray(scenario.q0, dtype=float), np.asarray(scenario.dq0, dtype=float)
    end = scenario.duration if until is None else min(until, scenario.duration)
    times = np.arange(0.0, end + 1e-9, REACH_DT)
    centres = np.ascontiguousarray(obstacle_trajectories(scenario.obstacles, times)[0])  # (T, K, 2)
    limits = (params.q_limit, params.dq_limit, params.ddq_limit)
    probes = np.random.default_rng(0).uniform(size=(REACH_PROBES, q0.size))
    lo, hi, links = np.empty(q0.size), np.empty(q0.size), np.zeros(q0.size, dtype=np.int64)
    for k, t in enumerate(times):
        for j in range(q0.size):
            lo[j], hi[j] = reachable_interval(q0[j], dq0[j], t, *limits)
        links[:] = 0
        parts = _box_in_contact(lo, hi, lengths, radii, centres[k], obstacle_radii, probes, REACH_BUDGET, links)
        if parts > 0:
            return ReachProof(float(t), tuple(int(i) + 1 for i in np.flatnonzero(links)), int(parts))
    return None


@njit(cache=True)
def _link_distances(q, lengths, radii, centres, obstacle_radii, out):  # pragma: no cover - compiled
    """``out[i]``: the least surface distance [m] of link i (a capsule of ``radii[i]`` about the segment of the
    planar chain at ``q``) to the spheres at ``centres`` (K, 2) of ``obstacle_radii``: the controllers' own
    kinematics and nearest points (:mod:`~controller.kinematics`, :mod:`~controller.geometry`)."""
    points = _forward(q, np.zeros_like(q), lengths)[2]
    distance = _nearest_points(points, centres)[2]  # (n, K), centre line to centre
    for i in range(q.size):
        least = np.inf
        for o in range(centres.shape[0]):
            least = min(least, distance[i, o] - radii[i] - obstacle_radii[o])
        out[i] = least


@njit(cache=True)
def _box_in_contact(lo, hi, lengths, radii, centres, obstacle_radii, probes, budget,
                    links):  # pragma: no cover - compiled
    """Whether every pose in the box ``[lo, hi]`` of joint angles has a link in contact (surface distance < 0)
    with a sphere: the number of parts it was split into to show it (``links[i]`` set for each link a part was
    proven on), or 0 if a pose of the box is clear (one of the ``probes``, tried first, or a part's centre), or
    the box needs more than ``budget`` parts (:func:`_split_in_contact`)."""
    n = lo.size
    distance, q = np.empty(n), np.empty(n)
    for p in range(probes.shape[0]):  # one clear pose ends it at once
        for j in range(n):
            q[j] = lo[j] + probes[p, j] * (hi[j] - lo[j])
        _link_distances(q, lengths, radii, centres, obstacle_radii, distance)
        if distance.min() >= 0.0:
            return 0
    stack_lo, stack_hi = np.empty((budget + 1, n)), np.empty((budget + 1, n))
    return _split_in_contact(lo, hi, lengths, radii, centres, obstacle_radii, budget, links, stack_lo, stack_hi)[0]


@njit(cache=True)
def _split_in_contact(lo, hi, lengths, radii, centres, obstacle_radii, budget, links, stack_lo,
                      stack_hi):  # pragma: no cover - compiled
    """Branch and bound: whether every pose in the box ``[lo, hi]`` has a link in contact with a sphere.

    Returns ``(parts, value)``: ``parts`` > 0 when proven (``links[i]`` set for each link a part was proven on),
    and ``value`` the least depth [m] by which a part was proven (each pose of the box stays in contact while no
    obstacle moves that far); ``parts`` = 0 when a part's centre is clear, ``value`` its clearance [m] (>= 0), or
    when more than ``budget`` parts would be needed, ``value`` -1. ``stack_lo``, ``stack_hi``: (budget + 1, n)
    scratch.

    A part is proven when at its centre ``c`` some link i has ``distance_i(c) + M_i < 0``, ``M_i = sum over j <= i
    of (lengths[j] + ... + lengths[i]) x half-width_j``: every point of link i is within ``M_i`` of where it is at
    ``c`` for every pose of the part (each joint turns what follows it about itself), and a point's distance to a
    sphere changes no faster than the point moves. Parts are split in two across the joint whose half-width moves
    the chain most."""
    n = lo.size
    distance, q = np.empty(n), np.empty(n)
    reach = np.empty(n)  # the chain's length from joint j to its end
    total = 0.0
    for j in range(n - 1, -1, -1):
        total += lengths[j]
        reach[j] = total
    stack_lo[0], stack_hi[0] = lo, hi
    top, parts, depth = 1, 0, np.inf
    while top > 0:
        top -= 1
        parts += 1
        if parts > budget:
            return 0, -1.0
        part_lo, part_hi = stack_lo[top].copy(), stack_hi[top].copy()
        for j in range(n):
            q[j] = 0.5 * (part_lo[j] + part_hi[j])
        _link_distances(q, lengths, radii, centres, obstacle_radii, distance)
        if distance.min() >= 0.0:
            return 0, distance.min()  # its centre is a clear pose
        proven = False
        for i in range(n):
            margin = 0.0
            for j in range(i + 1):
                margin += (reach[j] - reach[i] + lengths[i]) * 0.5 * (part_hi[j] - part_lo[j])
            if distance[i] + margin < 0.0:
                links[i] = 1
                depth = min(depth, -(distance[i] + margin))
                proven = True
                break
        if proven:
            continue
        split, widest = 0, -1.0
        for j in range(n):
            weight = reach[j] * (part_hi[j] - part_lo[j])
            if weight > widest:
                split, widest = j, weight
        middle = 0.5 * (part_lo[split] + part_hi[split])
        if top + 2 > budget:
            return 0, -1.0
        stack_lo[top], stack_hi[top] = part_lo, part_hi
        stack_hi[top, split] = middle
        stack_lo[top + 1], stack_hi[top + 1] = part_lo, part_hi
        stack_lo[top + 1, split] = middle
        top += 2
    return parts, depth


# ------------------------------------------------------------------------- reachability through time

#: The swept proof's chain: its first this many links and joints (the 2D grid of joints 1 and 2).
SWEPT_LINKS = 2
#: Width of the swept proof's grid cells [rad]; its time step is the time a joint at its speed limit takes to
#: cross one.
SWEPT_CELL = 0.02
#: Parts one cell may be split into at one step before it counts as clear.
SWEPT_BUDGET = 8
#: A cell that could be neither proven in contact nor shown clear counts as clear until the obstacles have moved
#: this far [m] (counting a cell clear only makes the set larger: the proof stays sound, only weaker).
SWEPT_HOLD = 0.002


@dataclass(frozen=True)
class SweptProof:
    """A proof of unavoidability through time: from the start, the poses the first ``links`` links can be in
    without a contact, followed on a grid of ``cell`` [rad] cells, run out at ``time`` [s]."""

    time: float
    links: int
    cell: float

    def text(self) -> str:
        return (f"reachability through time: every motion of links 1 to {self.links} within the limits touches "
                f"an obstacle by t = {self.time:.2f} s (the poses they can reach without a contact, followed from "
                f"the start on a grid of {self.cell:g} rad cells, run out)")


def swept_reachability_proof(scenario: Scenario, params: Params, links: int = SWEPT_LINKS,
                             cell: float = SWEPT_CELL, link_radius=None) -> SweptProof | None:
    """A proof that every motion within the limits collides, which may come after the instant the obstacles close
    in on the arm's first ``links`` links, or None (see :func:`_sweep_cells`). Where :func:`reachability_proof`
    asks whether, at one instant, every pose the limits reach touches, this follows the set of poses the arm can
    be in without having touched: a pose trapped between two obstacles that close in is proven though poses beyond
    them are in reach at every instant.

    Args:
        links: the chain's first links (and joints) the proof follows; what the later ones do cannot save them.
        cell: the grid's cell width [rad].
        link_radius: (n,) the links' capsule radii [m] (default: the paper arm's model).
    """
    n = min(int(links), len(scenario.link_lengths))
    q0, dq0 = np.asarray(scenario.q0, dtype=float)[:n], np.asarray(scenario.dq0, dtype=float)[:n]
    lengths = np.asarray(scenario.link_lengths, dtype=float)[:n]
    radii = np.asarray(paper_link_radius() if link_radius is None else link_radius, dtype=float)[:n]
    obstacle_radii = np.array([o.radius for o in scenario.obstacles], dtype=float)
    q_max, dq_max, ddq_max = params.q_limit, params.dq_limit, params.ddq_limit
    times = np.arange(0.0, scenario.duration + 1e-9, cell / dq_max)  # a step moves a joint one cell at most
    centres = np.ascontiguousarray(obstacle_trajectories(scenario.obstacles, times)[0])  # (T, K, 2)
    moved = np.zeros(times.size)  # how far the obstacles can have moved by each step, summed over steps [m]
    moved[1:] = np.cumsum(np.linalg.norm(np.diff(centres, axis=0), axis=-1).max(axis=-1))
    box = np.array([[reachable_range(q0[j], dq0[j], t, -q_max, q_max, dq_max, ddq_max) for j in range(n)]
                    for t in times])  # (T, n, 2): the outer box of each instant
    shape = np.full(n, int(math.ceil(2.0 * q_max / cell - 1e-9)), dtype=np.int64)
    start = np.minimum(np.floor((q0 + q_max) / cell).astype(np.int64), shape - 1)
    k = _sweep_cells(start, shape, -q_max, cell, np.ascontiguousarray(box[:, :, 0]),
                     np.ascontiguousarray(box[:, :, 1]), lengths, radii, centres, obstacle_radii, moved,
                     SWEPT_BUDGET, SWEPT_HOLD)
    return None if k < 0 else SweptProof(float(times[k]), n, float(cell))


@njit(cache=True)
def _sweep_cells(start, shape, lower, cell, box_lo, box_hi, lengths, radii, centres, obstacle_radii, moved,
                 budget, hold):  # pragma: no cover - compiled
    """The first step at which no cell of the grid is left, or -1.

    The grid: cells of width ``cell`` from ``lower`` [rad] along each of the chain's joints, ``shape`` of them.
    At step 0 the start's cell is alive. Each step takes the time a joint at its speed limit crosses one cell, so
    from an alive cell the arm can reach only it and its neighbours (one cell either way along every joint): the
    alive cells grow by one, are cut to the box ``box_lo[k], box_hi[k]`` that the acceleration limits reach
    (:func:`reachable_range`), and every cell whose every pose is in contact at step k (:func:`_split_in_contact`,
    obstacles at ``centres[k]``) dies. Every motion within the limits that has not touched is in an alive cell at
    every step; when none is left, every motion has touched. A cell counts as alive wherever it is not proven dead,
    so the alive cells only ever over-cover. Reuse over steps: a cell shown clear with clearance c stays alive
    until the obstacles have moved c (``moved``, summed per step), one that could not be decided stays alive for
    ``hold`` [m], and a whole cell (one the box does not cut) proven dead by a depth p stays dead until they have
    moved p."""
    d = shape.size
    strides = np.empty(d, dtype=np.int64)
    size = 1
    for a in range(d - 1, -1, -1):
        strides[a] = size
        size *= shape[a]
    alive, grown = np.zeros(size, dtype=np.uint8), np.zeros(size, dtype=np.uint8)
    alive_until, dead_until = np.full(size, -1.0), np.full(size, -1.0)
    first = 0
    for a in range(d):
        first += start[a] * strides[a]
    alive[first] = 1
    stack_lo, stack_hi = np.empty((budget + 1, d)), np.empty((budget + 1, d))
    lo, hi, links = np.empty(d), np.empty(d), np.zeros(d, dtype=np.int64)
    for k in range(1, centres.shape[0]):
        grown[:] = alive
        for a in range(d):  # one cell either way along each joint in turn: every neighbour, diagonals too
            stride, before = strides[a], grown.copy()
            for i in range(size):
                if before[i]:
                    c = (i // stride) % shape[a]
                    if c > 0:
                        grown[i - stride] = 1
                    if c < shape[a] - 1:
                        grown[i + stride] = 1
        left = 0
        for i in range(size):
            alive[i] = 0
            if not grown[i]:
                continue
            inside, whole = True, True
            for a in range(d):
                c = (i // strides[a]) % shape[a]
                lo[a] = max(lower + c * cell, box_lo[k, a])
                hi[a] = min(lower + (c + 1) * cell, box_hi[k, a])
                inside = inside and lo[a] <= hi[a]
                whole = whole and lo[a] == lower + c * cell and hi[a] == lower + (c + 1) * cell
            if not inside or dead_until[i] > moved[k]:
                continue
            if alive_until[i] <= moved[k]:
                parts, value = _split_in_contact(lo, hi, lengths, radii, centres[k], obstacle_radii, budget,
                                                 links, stack_lo, stack_hi)
                if parts > 0:
                    if whole:  # a cell the box cuts grows with it: its proof holds only for the part it had
                        dead_until[i] = moved[k] + value
                    continue
                alive_until[i] = moved[k] + (value if value > 0.0 else hold)
            alive[i] = 1
            left += 1
        if left == 0:
            return k
    return -1


# ------------------------------------------------------------------------------------------------ planner


@dataclass(frozen=True)
class CertifyTask:
    """One collision episode to certify (small and picklable: the episode is rebuilt from it)."""

    seed: int
    index: int
    config: StressConfig
    folder: str


@functools.cache
def paper_link_radius() -> np.ndarray:
    """(n,) the capsule radii of the paper arm's links in its model [m], read once."""

    return load_scene().link_radius.copy()


def contact_distance(config: StressConfig) -> float:
    """Centre-line distance below which a link touches a sphere of ``config``: link radius + sphere radius [m]."""
    return float(paper_link_radius().max()) + config.radius


def planner_witness(scenario: Scenario, contact: float, options: RunOptions, folder: Path | None = None,
                    settings: tuple[dict, ...] = PLANNER_SETTINGS) -> tuple[bool, str]:
    """Run the offline planner (knowing the obstacles' future) with each of ``settings`` until one run in
    physics has zero contacts and keeps the joint limits; its run folder goes to ``folder``.

    Returns:
        (found, detail): whether a witness was found, and what it showed (or the best try).
    """

    base = Params(safety_distance=contact + PLANNER_CLEARANCE)
    best = None
    for number, changes in enumerate(settings, 1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run_scenario(scenario, options, params=base, predictor=TrueFuture(scenario.obstacles),
                                  settings=HorizonSettings(**changes))
        s = result.summary
        ok = s["contact_steps"] == 0 and s["joint_limit_violations"] == 0
        detail = (f"planner try {number} ({json.dumps(changes, sort_keys=True)}): {s['contact_steps']} contact "
                  f"steps, min clearance {s['min_distance']:.4f} m, max |q| {s['max_abs_q']:.3f} rad")
        if ok:
            keep_certificate(result, folder, detail, changes, base.safety_distance)
            return True, detail
        if best is None or s["contact_steps"] < best[0]:
            best = (s["contact_steps"], detail)
    return False, best[1] if best else "no planner settings"


def certify_episode(task: CertifyTask) -> dict:
    """The class of one collision episode and its evidence: ``{"episode", "certificate", "certificate_detail"}``."""
    episode = make_episode(task.seed, task.index, task.config)
    contact = contact_distance(task.config)
    params = task.config.controller_params()
    proof = reachability_proof(episode.scenario, params)
    if proof is not None:
        return {"episode": task.index, "certificate": "unavoidable", "certificate_detail": proof.text()}
    # The class is the episode's, whatever ran it: the planner always uses the exact QP.
    options = RunOptions(mode="physics", solver="qp", controller="predictive")
    found, detail = planner_witness(episode.scenario, contact, options, Path(task.folder))
    if not found:  # the planner is local: a global search for a route to a pose that stays clear

        found, route_detail = route_witness(episode.scenario, contact, options, Path(task.folder),
                                            clearance=PLANNER_CLEARANCE)
        detail = route_detail if found else f"{detail}; {route_detail}"
    if not found:  # the costlier proof, for the episodes no witness was found for
        swept = swept_reachability_proof(episode.scenario, params)
        if swept is not None:
            return {"episode": task.index, "certificate": "unavoidable", "certificate_detail": swept.text()}
    return {"episode": task.index, "certificate": "avoidable" if found else "undetermined",
            "certificate_detail": detail}


# ------------------------------------------------------------------------------------------- in the sweep

#: Certificates of a sweep's collision episodes, kept so that a rerun or a resume does not redo them.
CERTIFICATES_FILE = "certificates.json"


def certificate_fingerprint(seed: int, config: StressConfig) -> str:
    """What a certificate depends on besides its episode: this project's code, the arm's model files, the seed
    and the episode generator's configuration. A stored certificate of another fingerprint is stale (a witness
    found in one physics need not hold in another: the servo-gain fix of the four-link arm turned one witness
    into a collision)."""
    import hashlib

    digest = hashlib.sha256(source_hash().encode())
    for path in sorted(DEFAULT_SCENE.parent.glob("*.xml")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    digest.update(repr((seed, config)).encode())
    return digest.hexdigest()[:16]


def load_certificates(store: Path, fingerprint: str) -> dict:
    """The certificates kept in ``store`` for ``fingerprint``; none if the file is missing, unreadable, of an
    older layout or of another fingerprint."""
    try:
        data = json.loads(store.read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("fingerprint") != fingerprint:
        return {}
    return dict(data.get("certificates", {}))


def own_run_certificate(row: dict) -> tuple[str, str] | None:
    """A collision-free episode that kept the joint limits is avoidable by the controller's own run."""
    if row.get("error") or not _flag(row, "avoidance") or _flag(row, "collision"):
        return None
    if int(row["joint_limit_violations"] or 0) > 0:
        return "undetermined", "own run: no contact, but a joint past its limit"
    return "avoidable", "own run: 0 contact steps in physics, joint limits kept"


def certify_rows(rows: list[dict], out: Path, seed: int, config: StressConfig, workers: int,
                 progress: bool = True) -> list[dict]:
    """:func:`certify_sweep_rows` for a sweep of the paper's arm (:func:`certify_episode`)."""
    return certify_sweep_rows(rows, out, certificate_fingerprint(seed, config), certify_episode,
                              lambda episode, folder: CertifyTask(seed, episode, config, folder), workers, "certify",
                              progress)


def certify_sweep_rows(rows: list[dict], out: Path, fingerprint: str, function, job_of, workers: int, desc: str,
                       progress: bool = True) -> list[dict]:
    """Give every row with avoidance its class (``certificate``, ``certificate_detail``), in place: ``avoidable``
    by its own run (:func:`own_run_certificate`), else by ``function(job_of(episode, folder))`` in parallel, each
    episode once: ``certificates.json`` in the sweep folder ``out`` keeps them, under the ``fingerprint`` they hold
    for (:func:`certify_in_pool`). Every arm family's sweep certifies through this."""
    store = out / CERTIFICATES_FILE
    known = load_certificates(store, fingerprint)
    pending = []  # collision episodes, each certified once
    for row in rows:
        own = own_run_certificate(row)
        if own is not None:
            row["certificate"], row["certificate_detail"] = own
        elif not row.get("error") and _flag(row, "avoidance"):
            pending.append(row)
    todo = [job_of(int(row["episode"]), str(out / "certificates" / f"episode_{int(row['episode']):05d}"))
            for row in pending if str(int(row["episode"])) not in known]
    certify_in_pool(function, todo, store, fingerprint, known, workers, desc, progress)
    for row in pending:
        row["certificate"], row["certificate_detail"] = known[str(int(row["episode"]))]
    # A run without avoidance (--baseline) has its episode's class: the class is the episode's, whatever ran it (a
    # collision-free run with avoidance is a witness for both).
    classed = {int(r["episode"]): r for r in rows if _flag(r, "avoidance") and r.get("certificate")}
    for row in rows:
        episode = classed.get(int(row["episode"]))
        if not _flag(row, "avoidance") and episode is not None:
            row["certificate"] = episode["certificate"]
            row["certificate_detail"] = f"the episode's, from its run with avoidance: {episode['certificate_detail']}"
    return rows


def score_rows(rows: list[dict], store) -> dict:
    """Score episode rows of any controller (a sweep's ``episodes.csv`` as its ``read_rows`` gives it, or rows of
    one's own with its columns) against a shared certificate file ``store`` (a sweep's ``certificates.json``, of the
    same seed and episode options): a collision-free run that kept its limits is its own witness; a collision
    episode takes the class the file gives the episode, and one the file has no class for counts as undetermined,
    so that a missing certificate raises the upper bound and never lowers it. Returns :func:`collision_bounds` of
    the rows with avoidance, with ``unclassed``, the collision episodes the file had no class for (certify them with
    ``armsim stress ... --certify`` on a copy of the file to class them)."""
    try:
        known = json.loads(Path(store).read_text()).get("certificates", {})
    except (OSError, ValueError, AttributeError) as error:
        raise StressError(f"{store}: not a certificate file ({error})") from None
    scored, unclassed = [], []
    for row in rows:
        if row.get("error") or not _flag(row, "avoidance"):
            continue
        row = dict(row)
        own = own_run_certificate(row)
        if own is not None:
            row["certificate"] = own[0]
        elif str(int(row["episode"])) in known:
            row["certificate"] = known[str(int(row["episode"]))][0]
        else:
            row["certificate"] = "undetermined"
            unclassed.append(int(row["episode"]))
        scored.append(row)
    return {**collision_bounds(scored), "unclassed": unclassed}


def certify_in_pool(function, jobs: list, store: Path, fingerprint: str, known: dict, workers: int, desc: str,
                    progress: bool = True) -> None:
    """Run ``function(job)`` (a dict with ``episode``, ``certificate``, ``certificate_detail``) for every job in a
    process pool, with progress; each result goes into ``known`` and ``store`` (under ``fingerprint``) as it comes,
    so an interrupted certification keeps what it found. ``store`` is written even when there is nothing to run."""
    from tqdm import tqdm

    def save() -> None:
        text = json.dumps({"fingerprint": fingerprint, "certificates": known}, indent=1, sort_keys=True) + "\n"
        _write_atomically(store, lambda tmp: tmp.write_text(text))

    if jobs:
        bar = tqdm(total=len(jobs), unit="episode", desc=desc, disable=not progress)
        try:
            with process_pool(max(1, min(workers, len(jobs)))) as pool:
                futures = [pool.submit(function, job) for job in jobs]
                for future in completed(pool, futures):
                    result = future.result()
                    known[str(result["episode"])] = (result["certificate"], result["certificate_detail"])
                    save()
                    bar.update(1)
        finally:
            bar.close()
    else:
        save()


def certification_summary(rows: list[dict]) -> dict | None:
    """The sweep's safety figures by the certifier's classes, for the runs with avoidance (and under
    ``without_avoidance`` the ``--baseline`` runs): :func:`collision_bounds`, and the older headline, collisions in
    the episodes classed avoidable (``collisions_in_avoidable_episodes``, ``collision_rate_in_avoidable_episodes``:
    it leaves the undetermined collisions out of both counts, so a weaker certifier flatters it; kept for the
    sweeps that read it)."""
    arm = [r for r in rows if not r.get("error") and _flag(r, "avoidance") and r.get("certificate")]
    if not arm:
        return None
    avoidable = [r for r in arm if r["certificate"] == "avoidable"]
    hit = [r for r in avoidable if _flag(r, "collision")]
    summary = {
        **collision_bounds(arm),
        "avoidable_episodes": len(avoidable),
        "avoidable_by_own_run": sum(not _flag(r, "collision") for r in avoidable),
        "collisions_in_avoidable_episodes": len(hit),
        "collision_rate_in_avoidable_episodes": len(hit) / len(avoidable) if avoidable else None,
        "unavoidable_episodes": sum(r["certificate"] == "unavoidable" for r in arm),
    }
    baseline = [r for r in rows if not r.get("error") and not _flag(r, "avoidance") and r.get("certificate")]
    if baseline:
        summary["without_avoidance"] = collision_bounds(baseline)
    return summary


def collision_bounds(rows: list[dict]) -> dict:
    """The safety figure that cannot flatter, over classed ``rows`` of one controller: its collision episodes by
    class, and two collision rates over the episodes not proven unavoidable (where a way out may exist): the lower
    bound counts the collisions with a witness (avoidable), the upper bound those and the undetermined ones. A
    collision the certifier cannot class raises the upper bound; it never leaves both counts."""
    collided = [r for r in rows if _flag(r, "collision")]
    counts = {name: sum(r["certificate"] == name for r in collided) for name in CLASSES}
    episodes = sum(r["certificate"] != "unavoidable" for r in rows)
    lower, upper = counts["avoidable"], counts["avoidable"] + counts["undetermined"]
    return {"episodes": len(rows), "collision_episodes": counts, "episodes_not_proven_unavoidable": episodes,
            "collisions_with_a_witness": lower, "collisions_with_a_witness_or_undetermined": upper,
            "collision_rate_lower_bound": lower / episodes if episodes else None,
            "collision_rate_upper_bound": upper / episodes if episodes else None}


def describe_bounds(bounds: dict) -> str:
    """:func:`collision_bounds` in one line: the classes and the two rates."""
    c, n = bounds["collision_episodes"], bounds["episodes_not_proven_unavoidable"]
    line = (f"collisions: avoidable {c['avoidable']}, undetermined {c['undetermined']}, unavoidable "
            f"{c['unavoidable']}; of the {n} episodes not proven unavoidable, {bounds['collisions_with_a_witness']} "
            f"to {bounds['collisions_with_a_witness_or_undetermined']} collide")
    if n:
        line += (f" ({100 * bounds['collision_rate_lower_bound']:.1f}% to "
                 f"{100 * bounds['collision_rate_upper_bound']:.1f}%)")
    return line


def certification_figure(summary: dict, path: Path) -> str:
    """Bars: the collision episodes by class, beside the collision-free ones (``summary`` from
    :func:`certification_summary`)."""

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    labels = ["no collision\n(own run)", "collision:\navoidable", "collision:\nundetermined", "collision:\nunavoidable"]
    counts = [summary["avoidable_by_own_run"], summary["collision_episodes"]["avoidable"],
              summary["collision_episodes"]["undetermined"], summary["collision_episodes"]["unavoidable"]]
    ax.bar(labels, counts, color=["tab:green", "tab:red", "tab:gray", "k"])
    for x, c in enumerate(counts):
        ax.text(x, c, str(c), ha="center", va="bottom")
    n, low, high = (summary["episodes_not_proven_unavoidable"], summary["collision_rate_lower_bound"],
                    summary["collision_rate_upper_bound"])
    ax.set_title(f"collision rate where a way out may exist ({n} episodes not proven unavoidable): "
                 + (f"{100 * low:.1f}% to {100 * high:.1f}%" if n else "-")
                 + "\n(lower: collisions with a witness; upper: with the undetermined ones)", fontsize=8)
    ax.set_ylabel("episodes")
    ax.set_ylim(0, 1.15 * max(max(counts), 1))
    return _save(fig, path)
