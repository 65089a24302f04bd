"""Shared fixtures: the paper's arm, parameters, and cached kinematic runs (each scenario run once per session)."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

import armsim.sim  # noqa: F401 - first: sets the off-screen GL default before any test module imports MuJoCo
from armsim.controller import PAPER_LINK_LENGTHS, Params, PlanarChain


@pytest.fixture
def chain() -> PlanarChain:
    return PlanarChain(PAPER_LINK_LENGTHS)


@pytest.fixture
def params() -> Params:
    return Params()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@functools.cache
def cached_run(scenario: str, **options):
    """Run a scenario once per test session (runs are deterministic). The paper's method, the one-step QP
    (``reactive``), unless ``controller`` is given: these runs check its figures on the paper's scenarios."""
    from armsim.sim.builtin import get_scenario
    from armsim.sim.run import run_scenario
    from armsim.sim.scenarios import RunOptions

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_scenario(get_scenario(scenario), RunOptions(**{"controller": "reactive", **options}))
