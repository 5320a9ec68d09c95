"""Figures and the self-contained HTML report of an output folder.

``make_figures(dir)`` draws every figure the folder's JSON allows (reloading the scene, camera and
world from the mission file named by their ``"mission"`` key when it still loads); ``write_report(dir)``
then embeds every PNG of the folder (base64) and the key figures of every JSON into ``dir/report.html``.
"""

from .html import write_report
from .outputs import FIGURES, load_outputs, make_figures

__all__ = ["FIGURES", "make_figures", "write_report", "load_outputs"]
