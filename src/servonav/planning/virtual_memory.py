"""Virtual sensory memory (fig. 4.2) and sensory memory generation: the memory of a planned path
(named "virtual" beside :mod:`servonav.memory`, the memory on disk it builds).

* :class:`MeasurementCache`: the measurements of the model along a proposed path (rendered once per
  pose, whatever the number of proposals that visit it).
* :func:`concatenate`: the memory of a multi-goal mission — the first pair stores its whole path,
  every next pair its path without its first element (its start is the previous goal), so a goal is
  never stored twice; returns the element index of every goal.
* :func:`build_memory`: the :class:`~servonav.memory.SensoryMemory` of a planned path.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from ..geometry import matrix_to_pose
from ..memory import SensoryMemory
from .interfaces import SensorModel


def pose_key(wMc: np.ndarray) -> tuple[float, ...]:
    """Hashable key of a pose ``wMc`` (4, 4; its 3x4 part rounded to 1e-9, metres and rotation
    entries): equal for the same lattice pose."""
    return tuple(np.round(np.asarray(wMc, float)[:3, :4].ravel(), 9).tolist())


class MeasurementCache:
    """``get(wMc) -> (measurement, mask)`` from the sensor model, each pose measured once.

    ``max_bytes`` bounds the memory it holds (least recently used out first; an evicted pose is
    measured again if asked for: the sensor model is deterministic). None: unbounded.
    """

    def __init__(self, sensor: SensorModel, max_bytes: int | None = None) -> None:
        self.sensor, self.max_bytes = sensor, max_bytes
        self._cache: OrderedDict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._bytes = 0

    def get(self, wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's ``(measurement, mask)`` at ``wMc`` (4, 4, sensor in the world)."""
        k = pose_key(wMc)
        hit = self._cache.get(k)
        if hit is not None:
            self._cache.move_to_end(k)
            return hit
        meas = self._cache[k] = self.sensor.measure(wMc)
        self._bytes += sum(np.asarray(a).nbytes for a in meas)
        while self.max_bytes is not None and self._bytes > self.max_bytes and len(self._cache) > 1:
            _, old = self._cache.popitem(last=False)
            self._bytes -= sum(np.asarray(a).nbytes for a in old)
        return meas

    def path(self, poses: list[np.ndarray]) -> list[np.ndarray]:
        """The virtual sensory path: the measurement at every pose (4, 4 each) of a proposed path."""
        return [self.get(p)[0] for p in poses]

    def __len__(self) -> int:
        return len(self._cache)


def concatenate(paths: list[list[np.ndarray]]) -> tuple[list[np.ndarray], list[int]]:
    """Join the paths (lists of 4x4) of consecutive goal pairs; returns ``(poses, goal_indices)``."""
    poses: list[np.ndarray] = []
    goals: list[int] = []
    for i, path in enumerate(paths):
        if i == 0:
            poses.extend(path)
            goals.append(0)
        else:
            poses.extend(path[1:])
        goals.append(len(poses) - 1)
    return poses, goals


def build_memory(
    sensor: SensorModel,
    settings: Any,
    poses: list[np.ndarray],
    goal_indices: list[int],
    cache: MeasurementCache | None = None,
    mission_digest: str = "",
    info: dict[str, Any] | None = None,
) -> SensoryMemory:
    """Sensory memory of the planned poses (4x4 each): measurements rendered from the model."""
    cache = cache or MeasurementCache(sensor)
    meas = [np.asarray(cache.get(p)[0], np.float32) for p in poses]
    return SensoryMemory([matrix_to_pose(p) for p in poses], meas, sensor.description(),
                         sensor.feature_description(settings), mission_digest, goal_indices,
                         info or {})
