"""Profiles: what a mission gets for the keys it does not name.

A mission file's root key ``profile`` chooses one (default :data:`DEFAULT`); a key the file names
always wins over it.

* ``"thesis"``: the thesis' law, constants and criteria exactly (the schema's own defaults: ZN,
  ε_d = 0.5 mm, ε_v = 1e-4 m/s, δ = 2 mm, ... chosen for an arm 25 cm over a print). The thesis
  benchmarks name it.
* ``"field"``: what works on a real map from another date at the mission's own scale: the method
  :data:`FIELD_METHOD` (pyramid MIND, the bootstrap, the CFOG final registration, half the evaluated
  d_min), :data:`FIELD_RATE` (an image wider than 320 px servoed on a pyramid level) and every
  threshold the thesis states in metres, m/s or radians derived from the view
  (:data:`FIELD_THRESHOLDS`), so that one mission behaves alike from 25 cm to 1 km.

The view's unit is the **ground pixel** ``g = Z / f``: the metres one image pixel covers on the scene
plane at the mission's depth ``Z`` (the lowest goal's height above the plane; a task's desired pose),
``f`` the focal length in pixels. Thresholds are also accepted with a unit as strings
(``eps_d = "0.2 px"``, ``"5 cm"``, ``eps_o = "0.1 deg"``): :func:`parse_quantity`.

Units of the derived thresholds (``g`` ground pixel, ``f`` focal length, ``λ`` the servo gain):

* ε_d [m] = factor × g: the evaluation criterion's position error;
* ε_o [rad] = factor / f: the angle under which a point one focal length from the principal point
  moves that many pixels;
* ε_v [m/s] = factor × λ × g: near convergence ‖u‖ = λ ‖residual‖ (Gauss-Newton), so the task stops
  where the step left is ``factor`` ground pixels, whatever the scale; sensor noise alone keeps the
  residual near a tenth of a pixel, so a threshold far below that is never met;
* δ [m] = factor × g: the convergence domain's probe step;
* the goal tolerance [m] = factor × g: the distance under which a navigation reached its goal.

The lost, arrival and altitude checks, the sensor holds and PT&R's criteria are already in pixels,
ratios or per-pixel costs: the same at every scale. PT&R's feature follows the profile
(:func:`servonav.ptr_root.ptr_feature`): GZN for the thesis, the field method's MIND otherwise.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

PROFILES = ("field", "thesis")
DEFAULT = "field"

#: The field profile's method: the configuration the cross-date benchmarks find best for a model from
#: another date (bench_crossdate), as ``(table, key): value``.
FIELD_METHOD: dict[tuple[str, str], object] = {
    ("servo", "feature"): "mind",
    ("servo", "levels"): 4,
    ("servo", "bootstrap"): True,
    ("servo", "final_registration"): "cfog",
    ("planning", "domain_ratio"): 0.5,
}

#: The field profile's frame-rate key: an image wider than 320 px (the thesis' camera) is servoed on
#: the first pyramid level at most that wide, its bootstrap on one at most 160 px (bench_servo: a
#: 640 x 480 camera then runs at about the cost of plain ZN); narrower images are servoed whole.
FIELD_RATE: dict[tuple[str, str], object] = {("servo", "max_width"): 320}


@dataclass(frozen=True)
class Threshold:
    """A threshold key: its kind (``length``, ``angle``, ``speed``), SI unit, and the field profile's
    factor in the view's unit (ground pixels; pixels at the focal length for an angle)."""

    kind: str
    si: str
    field: float
    meaning: str


#: Every threshold the thesis states in metres, m/s or radians, with the field profile's factor.
#: The factors are those the NAIP benchmarks set at 250 m, f = 75 px (3.33 m per ground pixel):
#: ε_d 0.5 m, ε_o 1 mrad, ε_v 0.2 m/s, δ 2 m; the goal tolerance is their success criterion.
FIELD_THRESHOLDS: dict[tuple[str, str], Threshold] = {
    ("servo", "eps_d"): Threshold("length", "m", 0.15, "evaluation criterion: final position error"),
    ("servo", "eps_o"): Threshold("angle", "rad", 0.075, "evaluation criterion: each final rotation error"),
    ("servo", "eps_v"): Threshold("speed", "m/s", 0.06, "navigability criterion on |u| (Eq. 4.5)"),
    ("servo", "goal_tolerance"): Threshold("length", "m", 2.0, "a navigation reached its goal within it"),
    ("planning", "delta"): Threshold("length", "m", 0.6, "step of the convergence-domain probes"),
}

#: Named thresholds below these many ground pixels (pixels for an angle) get a warning: the camera
#: does not resolve them, or sensor noise keeps the criterion from ever being met.
RESOLVED = {"eps_d": 0.1, "delta": 0.1, "goal_tolerance": 0.5, "eps_v": 0.002}

UNITS = {
    "length": {"m": 1.0, "km": 1e3, "cm": 1e-2, "mm": 1e-3, "px": None},
    "angle": {"rad": 1.0, "mrad": 1e-3, "deg": math.pi / 180, "px": None},
    "speed": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3, "km/h": 1 / 3.6, "px": None},
}
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z/]+)\s*$")
#: Extent of the domain probes at least this fraction of the view's smaller side (field profile).
EXTENT_VIEW = 0.5


def _a(word: str) -> str:
    return f"{'an' if word[0] in 'aeiou' else 'a'} {word}"


def parse_quantity(value: object, kind: str) -> tuple[float, str]:
    """``value`` (a number in the SI unit of ``kind``, or a string ``"<number> <unit>"``) as
    ``(number, unit)``; a ValueError naming what was expected otherwise."""
    units = UNITS[kind]
    si = next(iter(units))
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got a boolean ({str(value).lower()})")
    if isinstance(value, (int, float)):
        number, unit = float(value), si
    elif isinstance(value, str) and (m := _QUANTITY.match(value)):
        number, unit = float(m.group(1)), m.group(2)
        if unit not in units:
            raise ValueError(f"unit {unit!r} is not {_a(kind)} (expected {', '.join(units)})")
    else:
        raise ValueError(f"expected {_a(kind)}: a number in {si} or a string such as \"0.2 px\" "
                         f"(units {', '.join(units)})")
    if not math.isfinite(number) or number <= 0:
        raise ValueError(f"expected a positive {kind}")
    return number, unit


@dataclass(frozen=True)
class View:
    """The view a mission's thresholds are derived from: depth ``Z`` [m] above the scene plane, focal
    length ``f`` [px], image size [px] and the servo gain λ [1/s]."""

    depth_m: float
    focal_px: float
    width: int
    height: int
    gain: float = 1.0

    @property
    def ground_px(self) -> float:
        """Metres one image pixel covers on the plane at the depth (g = Z / f)."""
        return self.depth_m / self.focal_px

    def to_si(self, number: float, unit: str, kind: str) -> float:
        """A quantity in its kind's SI unit; ``px`` by the view (module doc)."""
        scale = UNITS[kind][unit]
        if scale is not None:
            return number * scale
        if kind == "angle":
            return number / self.focal_px
        return number * self.ground_px * (self.gain if kind == "speed" else 1.0)

    def in_px(self, value_si: float, kind: str) -> float:
        """An SI value in the view's unit (ground pixels; pixels at the focal length for an angle)."""
        return value_si / self.to_si(1.0, "px", kind)


def px_text(view: View, value_si: float, kind: str) -> str:
    """``value_si`` in the view's unit, for a message: ``"0.15 ground px"``."""
    return f"{view.in_px(value_si, kind):.3g} {'px at f' if kind == 'angle' else 'ground px'}"

