"""``servonav report DIR``: gather the figures and JSON of an output folder into ``DIR/report.html``.

Figures missing from ``DIR`` are drawn from its JSON first (the scene, camera and world are reloaded
from the mission file named by the JSON's ``"mission"`` key, when it still loads).
"""

from __future__ import annotations

from pathlib import Path

from ..mission import MissionError
from ..report import load_outputs, make_figures, write_report


def run(args) -> int:
    folder = Path(args.dir)
    if not folder.is_dir():
        raise MissionError(folder, "", "output folder not found")
    if not load_outputs(folder) and not any(folder.glob("*.png")):
        raise MissionError(folder, "", "no JSON or PNG outputs to report on")
    drawn = make_figures(folder)
    path = write_report(folder, make=False)
    for p in drawn:
        print(f"drew {p}")
    print(f"wrote {path}")
    return 0
