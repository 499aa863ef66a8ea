"""Figures and meshcat playback of saved results."""

from fjrobots.viz.playback import play, playback_html, write_html
from fjrobots.viz.plotting import paper_figures, task_space_figures

__all__ = [
    "paper_figures",
    "play",
    "playback_html",
    "task_space_figures",
    "write_html",
]
