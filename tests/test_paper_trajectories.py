"""The paper arm's runs do not move: each built-in paper scenario with each controller (the solver and the mode
rotating so that every pair of them comes up) keeps the joint trajectory stored from the code before the one
pipeline (tests/data/paper_trajectories.json, the angles every 0.25 s).

The stored check has a tolerance, 1e-9 rad: numpy's SIMD kernels round the last bits otherwise on other processors
(on the machine that stored them the runs are the same to the bit). Store them again only where a change is meant
to move the paper arm's runs, and say so in the commit:

    python -m tests.test_paper_trajectories --write
"""

from __future__ import annotations

import json
import platform
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from armsim.sim.builtin import get_scenario
from armsim.sim.run import run_scenario
from armsim.sim.scenarios import RunOptions

STORE = Path(__file__).resolve().parent / "data" / "paper_trajectories.json"
SCENARIOS = ("circle-static", "circle-dynamic", "three-ring")
CONTROLLERS = ("paper", "reactive", "predictive", "refuge")
PAIRS = (("rnn", "physics"), ("qp", "kinematic"), ("qp", "physics"), ("rnn", "kinematic"))
EVERY = 250  # control steps between stored rows
TOLERANCE = 1e-9  # [rad]

CASES = [(name, controller, *PAIRS[(i + j) % len(PAIRS)]) for i, name in enumerate(SCENARIOS)
         for j, controller in enumerate(CONTROLLERS)]


def trajectory(name: str, controller: str, solver: str, mode: str) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_scenario(get_scenario(name), RunOptions(mode=mode, solver=solver, controller=controller)).log
    return log["q"][::EVERY]


def test_every_solver_and_mode_pair_comes_up_with_every_scenario_and_controller():
    assert {(name, controller) for name, controller, *_ in CASES} == {(s, c) for s in SCENARIOS for c in CONTROLLERS}
    assert sorted({tuple(case[2:]) for case in CASES}) == sorted(PAIRS)


@pytest.mark.parametrize("case", CASES, ids=["/".join(case) for case in CASES])
def test_the_paper_arm_keeps_its_stored_trajectory(case):
    stored = np.array(json.loads(STORE.read_text())["q"]["/".join(case)])
    now = trajectory(*case)
    assert now.shape == stored.shape
    worst = float(np.max(np.abs(now - stored)))
    assert worst <= TOLERANCE, f"{'/'.join(case)} moved by {worst:.3g} rad"


if __name__ == "__main__" and "--write" in sys.argv:
    STORE.parent.mkdir(parents=True, exist_ok=True)
    STORE.write_text(json.dumps({"every_steps": EVERY, "machine": platform.processor() or platform.machine(),
                                 "numpy": np.__version__,
                                 "q": {"/".join(case): trajectory(*case).tolist() for case in CASES}},
                                indent=0) + "\n")
    print(f"stored {len(CASES)} trajectories -> {STORE}")
