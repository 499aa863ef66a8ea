"""The paper figures' shortcuts change their cost, not their pixels.

``paper_figures`` pins Axes titles where no y offset text sits under them and redraws Fig 1's
grid for Fig 2; with both shortcuts switched off (matplotlib placing every title at draw time,
Fig 2 built afresh) every PNG must be the same, pixel for pixel. The short paper run's torque
panel carries a "1e6" offset text, the case where a pinned title would be wrong.
"""

from __future__ import annotations

import numpy as np

from fjrobots.viz import plotting


def _pixels(folder):
    from PIL import Image

    return {p.name: np.asarray(Image.open(p)) for p in sorted(folder.glob("*.png"))}


def test_shortcuts_leave_every_pixel_unchanged(short_result, tmp_path, monkeypatch):
    fast = _pixels_of(short_result, tmp_path / "fast")
    draw = plotting._true_vs_estimate
    monkeypatch.setattr(plotting, "_pin_titles", lambda fig, **kw: None)
    monkeypatch.setattr(plotting, "_true_vs_estimate",
                        lambda *a, into=None, **kw: draw(*a, **kw))  # fmt: skip
    plain = _pixels_of(short_result, tmp_path / "plain")
    assert set(fast) == set(plain) == set(plotting.FIGURES)
    for name in fast:
        assert fast[name].shape == plain[name].shape, name
        assert np.array_equal(fast[name], plain[name]), f"{name}: pixels differ"


def _pixels_of(result, folder):
    plotting.paper_figures(result, folder)
    return _pixels(folder)


def test_only_writes_the_figures_named(short_result, tmp_path):
    import pytest

    from fjrobots.exceptions import InvalidParameterError

    names = ("fig2_motor_velocity.png", "fig5_tracking_errors.png")
    paths = plotting.paper_figures(short_result, tmp_path, only=names)
    assert [p.name for p in paths] == list(names)
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(names)
    with pytest.raises(InvalidParameterError, match="no such figure: fig9.png"):
        plotting.paper_figures(short_result, tmp_path, only=["fig9.png"])
