"""notebooks/paper_reproduction.ipynb runs top to bottom (short horizon), so it never rots."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("meshcat", reason='the notebook plays the run: pip install "fjrobots[viz]"')

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "paper_reproduction.ipynb"


def test_notebook_runs_top_to_bottom(tmp_path, monkeypatch):
    # 0.2 s: the analytic backend's run (pure Python) costs ~10 s per simulated second
    monkeypatch.setenv("FJROBOTS_NOTEBOOK_T_FINAL", "0.2")
    monkeypatch.setenv("FJROBOTS_NOTEBOOK_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), \
        "store the notebook without outputs"
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    out = tmp_path / "out"
    assert (out / "pinocchio" / "fig4_tracking.png").exists()
    assert (out / "compare" / "compare_q.png").exists()
    assert (out / "playback.html").stat().st_size > 100_000
    text = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "largest |Pinocchio - analytic|" in text and "max|Δq|" in text
