"""Shared fixtures: the paper's arm on both backends, and one preset run reused by many tests."""

from __future__ import annotations

import numpy as np
import pytest
from playback_support import short_run, short_run_file

import fjrobots as fj


@pytest.fixture(scope="session")
def pin_robot() -> fj.FlexibleJointRobot:
    return fj.paper_robot(backend="pinocchio")


@pytest.fixture(scope="session")
def analytic_robot() -> fj.FlexibleJointRobot:
    return fj.paper_robot(backend="analytic")


@pytest.fixture(scope="session")
def paper_run() -> fj.SimulationResult:
    """The full 10 s preset with the default integrator (the issue's acceptance run)."""
    return fj.simulate(fj.paper_scenario())


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def short_result_path():
    """result.npz of a 0.5 s paper run, simulated once per test process (playback_support)."""
    return short_run_file()


@pytest.fixture(scope="module")
def short_result():
    """That run, loaded afresh for each module."""
    return short_run()
