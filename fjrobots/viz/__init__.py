"""Figures and meshcat playback of saved results."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562).
_EXPORTS = {
    "play": "fjrobots.viz.playback",
    "playback_html": "fjrobots.viz.playback",
    "write_html": "fjrobots.viz.playback",
    "paper_figures": "fjrobots.viz.plotting",
    "task_space_figures": "fjrobots.viz.plotting",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = [
    "paper_figures",
    "play",
    "playback_html",
    "task_space_figures",
    "write_html",
]
