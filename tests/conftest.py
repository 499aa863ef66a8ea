"""Shared fixtures: the paper's arm on both backends, and one preset run reused by many tests."""

from __future__ import annotations

import numpy as np
import pytest
from playback_support import short_run, short_run_file

import fjrobots as fj


@pytest.fixture(scope="session", autouse=True)
def radau_canary():
    """Stop the whole suite at once if fjrobots' Radau is broken (a wrong node makes every
    simulation creep at ~1e-6 s steps: hours, not a failure): the Prothero-Robinson
    problem with a step limit, ~0.1 s (tests/prothero_robinson.py)."""
    import prothero_robinson

    problems = prothero_robinson.problems()
    if problems:
        pytest.exit("fjrobots.simulation.radau is broken on the Prothero-Robinson problem "
                    "(tests/test_radau.py): " + "; ".join(problems), returncode=1)  # fmt: skip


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
