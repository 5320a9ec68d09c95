"""Memories that learn (beyond the thesis): the views a navigation saw where its elements' tasks were
accepted, kept as *experiences* of those elements, and the choice of the image an element's task
servoes on.

A memory planned on a model from one date is as far from the world of a later flight on its tenth
flight as on its first. With ``--learn`` (``servonav navigate``, ``servonav repeat``), a run that
completed its memory writes a new memory: the input one plus, per element, the view the robot saw
where that element's task was accepted (the lost, place and arrival checks passed), with its
provenance (run, date, world). A view is kept only where it registers on the element's *model*
image within :data:`KEEP_PX` pixels at a peak-to-sidelobe ratio of at least :data:`KEEP_PSR`
(MIND, :func:`~servonav.registration.feature_search`): the robot stood at the element, so an
experience never moves the place an element stands for, and runs that learn from learned memories
do not drift. A run that ended lost, diverged or out of iterations adds nothing. At most
``[memory] experiences`` per element are kept, the oldest dropped first.

Navigation (:func:`choose`): where an element has experiences, its task servoes on the image, model
or experience, whose registration on the robot's current view has the highest correlation peak (the
view that looks most like what the camera sees now: the season, the light, the crops); the model
image otherwise. The lost and arrival checks still compare with the model (their calibration is the
model's). The choice of every element is logged in ``navigation.json`` (``experience_choices``).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np

from .features import FeatureSpec
from .memory import Experience, SensoryMemory
from .registration import feature_search

#: The registration that decides: MIND (a structure descriptor, robust to seasons and sensors).
SPEC = FeatureSpec("mind", 1.0)
KEEP_PX = 1.0  # a view is kept where it registers on the model image within this [px] ...
KEEP_PSR = 4.0  # ... at least this significantly (the bootstrap's gate: 95th pct. of unrelated views)
EXPERIENCES = 3  # [memory] experiences: at most this many per element (the oldest dropped first)


@dataclass(frozen=True)
class Choice:
    """The image element ``element``'s task servoes on: ``index`` 0 the model's, ``j + 1`` its
    experience ``j``; ``peaks`` the registration peaks of every candidate on the robot's view."""

    element: int
    index: int
    peaks: tuple[float, ...]
    provenance: dict

    def to_json(self) -> dict:
        return {"element": self.element, "source": "model" if self.index == 0 else "experience",
                "experience": None if self.index == 0 else self.index - 1,
                "peaks": [round(p, 4) for p in self.peaks], **self.provenance}


def choose(memory: SensoryMemory, element: int, frame) -> Choice | None:
    """The candidate of ``element`` (model image, then its experiences) whose registration on
    ``frame`` ``(image, mask)`` peaks highest; None where the element has no experience or there is
    no frame (the model image, as without learning)."""
    xs = memory.experiences_of(element)
    if not xs or frame is None:
        return None
    img, mask = frame
    view = np.where(mask, img, np.nan).astype(np.float32)
    peaks = []
    for candidate in memory.images(element):
        pc = feature_search(np.asarray(candidate, dtype=np.float32), view, SPEC)
        peaks.append(float(pc.peak) if np.isfinite(pc.peak) else -np.inf)
    best = int(np.argmax(peaks))
    return Choice(element, best, tuple(peaks), {} if best == 0 else xs[best - 1].provenance())


def learned(memory: SensoryMemory, views: dict[int, np.ndarray], completed: bool, outcome: str,
            provenance: dict[str, str], limit: int = EXPERIENCES) -> tuple[SensoryMemory | None, dict]:
    """The memory a run writes with ``--learn``: ``memory`` plus the ``views`` (element -> the image
    where its task was accepted) that register on the element's model image (module doc); None and
    the reason where the run did not complete its memory. Returns ``(memory, report)``; the report
    says what was kept, what was not and why, with the tolerances."""
    report = {"kept": 0, "limit_per_element": limit, "keep_px": KEEP_PX, "keep_psr": KEEP_PSR,
              "elements": [], **provenance}
    if not completed:
        return None, report | {"reason": f"the run ended {outcome}, not at the end of its memory: "
                                          "nothing learned (a memory learns only from completed runs)"}
    keep: dict[int, Experience] = {}
    for k, view in sorted(views.items()):
        pc = feature_search(np.asarray(memory.measurements[k], dtype=np.float32), view, SPEC)
        off = float(np.hypot(*pc.shift))
        ok = bool(pc.psr >= KEEP_PSR and off <= KEEP_PX)
        report["elements"].append({"element": k, "kept": ok, "shift_px": round(off, 3),
                                   "psr": round(float(pc.psr), 2)})
        if ok:
            keep[k] = Experience(np.asarray(view, dtype=np.float32), **provenance)
    report["kept"] = len(keep)
    report["reason"] = (f"{len(keep)} of {len(views)} views kept (registered on the model image within "
                        f"{KEEP_PX:g} px at psr >= {KEEP_PSR:g})")
    return memory.with_experiences(keep, limit), report


def provenance(run: str, world: str, date: str | None = None) -> dict[str, str]:
    """The provenance of a run's experiences: its name, the world it flew in, and ``date`` (default:
    now, UTC, to the second)."""
    when = date or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {"run": run, "date": when, "world": world}
