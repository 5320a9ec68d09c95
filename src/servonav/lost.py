"""The lost check and the place test (beyond the thesis): is a robot whose task converged at memory
element ``k`` really there, or in a false minimum somewhere else?

Below navigation and the sensors (both use it, neither is imported here): the neighbour-cost ratio
(uncalibrated), the place contrast calibrated at planning time on the model's own neighbouring
elements (:func:`neighbour_costs`), the place test against unrelated places of the model
(:func:`place_floors`), the element found where the robot stands (:func:`found_here`) and, at the
last element, the arrival check (:func:`arrival`). :func:`servonav.navigation.hybrid_servo_navigation`
decides with them; the verdicts and their thresholds are documented there.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from .camera import Camera
from .control import SingularTask
from .features import FeatureSpec, PyramidLevel, pixel_cost, pyramid_levels
from .geometry import pose_to_matrix
from .memory import SensoryMemory
from .registration import feature_search, reduced
from .servo import ServoSettings, ServoTarget, Target, make_target

LOST_RATIO = 0.8  # the lost check without calibration, cost(element) / cost(neighbour) [dimensionless]
LOST_CONTRAST = 0.5  # the calibrated lost check: least seen / predicted place contrast [dimensionless]
LOST_MIN_CORRELATION = 0.25  # ... and the least correlation with the element it needs [-1..1]


def place_neighbour(index: int, positions: np.ndarray, apart: float) -> int:
    """The element the lost check tells element ``index`` from: its neighbour
    (:func:`neighbour_index`) or, where the memory is denser than ``apart`` metres there (a detour, a
    split edge), the nearest element along the memory at least that far, after ``index`` first; the
    neighbour where none is."""
    n = len(positions)
    for j in [*range(index + 1, n), *range(index - 1, -1, -1)]:
        if np.linalg.norm(positions[j] - positions[index]) >= apart:
            return j
    return neighbour_index(index, n)


#: The place test compares elements at least this far apart [ground px at the element]: twice the
#: field profile's goal tolerance (servonav.profiles), so that a robot that converged within it is
#: never nearer the element it is compared with.
PLACE_APART_PX = 4.0


def lost_verdict(frame, target, lost_target, index: int, res: Any, positions: np.ndarray,
          apart: float, calibration: list[float | None] | None, lost_ratio: float | None,
          lost_contrast: float, floor: float | None = None) -> str | None:
    """The lost check on the last frame of element ``index`` (see :func:`hybrid_servo_navigation`),
    against the element :func:`place_neighbour` picks at least ``apart`` metres away (two views a
    pixel or two apart are one place to a servo across dates). Logs the neighbour-cost ratio, the
    place contrast and the place test's correlation and floor, returns why the robot is lost or
    None."""
    n = len(positions)
    other = place_neighbour(index, positions, apart) if n > 1 else index
    place = _PlaceMeasures()
    if (frame is not None and n > 1 and res.costs
            and np.linalg.norm(positions[other] - positions[index]) >= apart):
        place = _measure_place(frame, target, lost_target, index, other, n, res.costs[-1], calibration)
    if floor is not None and place.cost_element is not None and place.cost_other is not None:
        place = dataclasses.replace(place, correlation=correlation(place.cost_element))
    res.neighbour_ratios.append(place.ratio)
    res.place_contrasts.append(place.contrast)
    res.place_correlations.append(place.correlation)
    res.place_floors.append(floor if place.correlation is not None else None)
    if lost_ratio is None or place.ratio is None:
        return None
    if place.correlation is not None:
        return _lost_by_place_test(index, place, floor)
    if place.contrast is not None:
        return _lost_by_contrast(index, place.contrast, lost_contrast)
    return _lost_by_ratio(index, place.ratio, lost_ratio)


@dataclasses.dataclass(frozen=True)
class _PlaceMeasures:
    """What the lost check measured on a frame (None: not measured): the neighbour-cost ratio, the
    place contrast, the place test's correlation, and the lost target's costs to the element and to
    the element it is told from."""

    ratio: float | None = None
    contrast: float | None = None
    correlation: float | None = None
    cost_element: float | None = None
    cost_other: float | None = None


def _measure_place(frame, target: Callable[[int], ServoTarget],
                   lost_target: Callable[[int], ServoTarget] | None, index: int, other: int, n: int,
                   cost: float, calibration: list[float | None] | None) -> _PlaceMeasures:
    """The ratio of ``cost`` (the task's last, at element ``index``) to the frame's cost to element
    ``other``; with a lost target, also the frame's costs to both elements and, when ``other`` is the
    neighbour that ``calibration`` (the model's costs) was taken on, the place contrast."""
    c_other = frame_cost(target(other), frame)
    if c_other is None:
        return _PlaceMeasures()
    ratio = cost / max(c_other, 1e-12)
    if lost_target is None:
        return _PlaceMeasures(ratio=ratio)
    c_k, c_o = frame_cost(lost_target(index), frame), frame_cost(lost_target(other), frame)
    c_m = (calibration[index] if calibration is not None
           and other == neighbour_index(index, n) else None)  # calibrated on the neighbour
    contrast = place_contrast(c_k, c_o, c_m) if c_m is not None and c_k is not None and c_o is not None \
        else None
    return _PlaceMeasures(ratio, contrast, None, c_k, c_o)


def _lost_by_place_test(index: int, place: _PlaceMeasures, floor: float) -> str | None:
    """Lost when the image correlates no more with element ``index`` than an unrelated place does
    (``floor``), or is nearer the element it is told from."""
    if place.correlation <= floor:
        return (f"lost (the image correlates {place.correlation:.2f} with element {index}, no more than "
                f"the {floor:.2f} of an unrelated place of the model: a false minimum)")
    if place.cost_element >= place.cost_other:
        return (f"lost (the image is nearer the neighbouring element than element {index}: a "
                "false minimum)")
    return None


def _lost_by_contrast(index: int, contrast: float, lost_contrast: float) -> str | None:
    """Lost when the place contrast is under ``lost_contrast`` of the model's."""
    if contrast < lost_contrast:
        return (f"lost (the neighbouring element differs {contrast:.2f} x as much as the model "
                f"predicts at element {index}, under {lost_contrast}: a false minimum)")
    return None


def _lost_by_ratio(index: int, ratio: float, lost_ratio: float) -> str | None:
    """Lost (uncalibrated) when the cost is above ``lost_ratio`` of the cost to the neighbour."""
    if ratio > lost_ratio:
        return (f"lost (converged on a cost {ratio:.2f} x the cost to the neighbouring element, above "
                f"{lost_ratio}: a false minimum, not element {index})")
    return None


ARRIVAL_GAP = 1.0  # the arrival check: least gap that says "not here" [std of the correlation surface]
# ... and the descriptor it also registers with, besides the servo's feature: across dates the grey
# levels' correlation surface is too flat to say where the goal image is, under heavy sensor noise
# MIND's patches are; the more significant registration (higher psr) decides (NAIP missions, ZN
# servo: completions beyond 2 px 4 -> 1, the largest 42 -> 8 m, no arrival refused).
ARRIVAL_FEATURE = FeatureSpec("mind", 1.0)
ARRIVAL_WIDTH = 160  # ... on pyramid levels at most this wide [px] (640 x 512: 1.2 s -> 0.1 s)


HERE_PX = 2.0  # the element found here: its registration's peak within this of zero [px, searched level]
HERE_PSR = 4.0  # ... and at least this significant (bootstrap_psr's default: 95th pct. of unrelated views)


def best_registration(frame, goal: ServoTarget, spec: FeatureSpec):
    """The more significant (higher psr) of the registrations of ``goal``'s image in ``frame``, by
    ``spec`` and by :data:`ARRIVAL_FEATURE`, on pyramid levels at most :data:`ARRIVAL_WIDTH` wide;
    None without a frame, an image or a finite correlation surface."""
    if frame is None or goal.image is None:
        return None
    img, mask = frame
    current = reduced(np.where(mask, img, np.nan), ARRIVAL_WIDTH)
    desired = reduced(goal.image, ARRIVAL_WIDTH)
    found = [feature_search(desired, current, f) for f in dict.fromkeys((spec, ARRIVAL_FEATURE))]
    found = [pc for pc in found if np.isfinite(pc.gap)]
    return max(found, key=lambda pc: pc.psr) if found else None


def found_here(frame, element: ServoTarget, spec: FeatureSpec) -> str | None:
    """Whether the element's image is registered where the robot stands (:func:`best_registration`'s
    peak within :data:`HERE_PX` of zero, psr at least :data:`HERE_PSR`): says so, or None. Across
    dates a robot at its element can correlate with it less than an unrelated place of the model
    does; an unrelated view's peak, as likely on any of thousands of shifts, seldom falls within a
    few pixels of zero, and seldom is significant."""
    pc = best_registration(frame, element, spec)
    if pc is None:
        return None
    off = float(np.hypot(*pc.shift))
    return f"its image is found here (psr {pc.psr:.1f}, {off:.1f} px)" \
        if pc.psr >= HERE_PSR and off <= HERE_PX else None


def arrival(frame, goal: ServoTarget, spec: FeatureSpec, res: Any) -> str | None:
    """The arrival check on the last frame (see :func:`hybrid_servo_navigation`): logs the gap in
    ``res.arrival_gap``, returns why the robot is not at the goal or None."""
    pc = best_registration(frame, goal, spec)
    if pc is None:
        return None
    res.arrival_gap, res.arrival_psr = float(pc.gap), float(pc.psr)
    if pc.gap >= ARRIVAL_GAP:
        return (f"lost (the goal image aligns {pc.gap:.1f} standard deviations better "
                f"{float(np.hypot(*pc.shift)):.0f} px away than here: a false minimum, not the goal)")
    return None


def refused(decision: dict | None) -> str | None:
    """The arrival check's reading of the last task's final registration (see
    :func:`hybrid_servo_navigation`): why the robot is not at the goal, or None."""
    if not decision or decision.get("applied") or decision.get("max_displacement_m") is None:
        return None
    return (f"lost (the goal image registers {decision['displacement_m']:.3g} m away, beyond the final "
            f"registration's {decision['max_displacement_m']:.3g} m, and no restart took the robot "
            "there: not the goal)")


def neighbour_index(index: int, n: int) -> int:
    """The element the lost check compares element ``index`` with: the next one (the previous one for
    the last element)."""
    return index + 1 if index + 1 < n else index - 1


def frame_cost(target: ServoTarget, frame) -> float | None:
    """Per-pixel feature cost of ``frame`` ``(measurement, mask)`` to ``target``; None without overlap."""
    try:
        e, common = target.error(*frame)
    except SingularTask:
        return None
    n_common = int(common.sum())
    return pixel_cost(e, n_common) if n_common else None


def lost_level(shape: tuple[int, int]) -> PyramidLevel | None:
    """The Gaussian-pyramid level the calibrated lost check compares images on: the coarsest whose
    smaller side keeps 24 pixels (40 x 30 for 160 x 120 and 320 x 240 images). Pixel noise and fine
    detail that changed since the model average out there; the layout of the place does not."""
    levels = pyramid_levels(16, shape, min_side=24)
    return levels[0] if levels else None


def lost_targets(memory: SensoryMemory, camera: Camera, settings: ServoSettings
                 ) -> Callable[[int], Target] | None:
    """``k -> Target`` of memory element ``k`` on :func:`lost_level` (cached, bounded), or None when
    the images are too small for a coarser level."""
    if len(memory) == 0:
        return None
    level = lost_level(np.shape(memory.measurements[0]))
    if level is None:
        return None
    plain = dataclasses.replace(settings, levels=1)
    cache: dict[int, Target] = {}

    def get(k: int) -> Target:
        if k not in cache:
            img = np.asarray(memory.measurements[k], dtype=np.float32)
            cache[k] = make_target(plain, camera, img, np.isfinite(img), pose_to_matrix(memory.poses[k]),
                                   level)
            for old in [i for i in cache if abs(i - k) > 1]:
                del cache[old]
        return cache[k]

    return get


def neighbour_costs(memory: SensoryMemory, target: Callable[[int], Target]) -> list[float | None]:
    """Calibration of the lost check (model against itself): per element ``k``, the cost of its own
    image to the neighbouring element's target (:func:`neighbour_index`), with ``target`` from
    :func:`lost_targets`. Stored in the memory manifest at planning time (``lost_calibration``)."""
    n = len(memory)
    out: list[float | None] = []
    for k in range(n):
        other = target(neighbour_index(k, n)) if n > 1 else None
        if other is None or not other.spec.normalized:  # the 2 (1 - ρ) model holds for ZN costs
            out.append(None)
            continue
        img = np.asarray(memory.measurements[k], dtype=np.float32)
        out.append(frame_cost(other, (img, np.isfinite(img))))
    return out


PLACE_SAMPLES = 16  # unrelated places a place floor is taken over


def place_floors(memory: SensoryMemory, target: Callable[[int], Target],
                 measure: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], camera: Camera,
                 coverage: float = 0.9) -> list[float | None]:
    """The place test's floors (model only, at planning time): per element ``k``, the highest
    correlation ``1 - cost / 2`` of its lost-level target (``target(k)``, :func:`lost_targets`) with
    model views of unrelated places — :data:`PLACE_SAMPLES` poses at twice the view's larger ground
    side from the element, in evenly spaced directions, at its orientation — that ``measure(wMc)``
    ``-> (image, mask)`` sees on at least ``coverage`` of the image; None where none is.

    The view's ground side is the camera's ``width / fx`` (or ``height / fy``) times the element's
    height above the plane [m]; ``wMc`` is 4x4, camera in the world frame.
    """
    out: list[float | None] = []
    for k, pose in enumerate(memory.poses):
        wMc, element = pose_to_matrix(pose), target(k)
        r = 2.0 * max(camera.width / camera.fx, camera.height / camera.fy) * abs(float(pose[2]))
        costs = []
        for a in np.linspace(0.0, 2 * np.pi, PLACE_SAMPLES, endpoint=False):
            M = wMc.copy()
            M[:2, 3] += r * np.array([np.cos(a), np.sin(a)])
            frame = measure(M)
            if float(np.mean(frame[1])) >= coverage:
                costs.append(frame_cost(element, frame))
        costs = [c for c in costs if c is not None]
        out.append(correlation(min(costs)) if costs else None)
    return out


def correlation(cost: float) -> float:
    """The correlation ``ρ`` of two images whose ZN cost (per pixel, normalised features) is ``cost
    = 2 (1 - ρ)``."""
    return 1.0 - cost / 2.0


def place_contrast(cost: float, cost_neighbour: float, model_neighbour_cost: float) -> float | None:
    """How much more the current image differs from the neighbouring element than from the element it
    converged on, as a fraction of what the model predicts for a robot at that element (1: as
    predicted, 0: no difference at all, the images are unrelated to both).

    ZN costs are ``2 (1 - ρ)`` (ρ = correlation). With the appearance correlation ``α = 1 - cost / 2``
    measured on the element, a robot at it would see the neighbour at a cost
    ``cost + α c_m`` (``c_m`` = the model's own cost between the two elements), so the contrast is
    ``(cost_neighbour - cost) / (α c_m)``. Below ``α =`` :data:`LOST_MIN_CORRELATION` (or without a
    model contrast) the contrast would be a ratio of noises: None, and the lost check falls back on
    the uncalibrated neighbour-cost ratio. Near a place that changed wholesale since the model (a
    patch re-surfaced, a field re-sown) the coarse images correlate little, yet the full-resolution
    cost still tells the element from its neighbour."""
    alpha = float(np.clip(correlation(cost), 0.0, 1.0))
    if alpha < LOST_MIN_CORRELATION or model_neighbour_cost <= 1e-12:
        return None  # too little of the element is seen for a contrast to mean anything
    return (cost_neighbour - cost) / (alpha * model_neighbour_cost)
