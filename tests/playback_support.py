"""Shared by the playback, compare and notebook tests: one short paper run, made once."""

from __future__ import annotations

import pytest

#: Horizon of the shared run [s]: short, but long enough for the arm to move visibly.
T_SHORT = 0.5


@pytest.fixture(scope="session")
def short_result_path(tmp_path_factory):
    """result.npz of the paper scenario over T_SHORT seconds (Pinocchio backend)."""
    import fjrobots

    result = fjrobots.simulate(fjrobots.paper_scenario(t_final=T_SHORT))
    assert result.success
    return result.save(tmp_path_factory.mktemp("short_run") / "result.npz")


@pytest.fixture(scope="session")
def short_result(short_result_path):
    from fjrobots import SimulationResult

    return SimulationResult.load(short_result_path)
