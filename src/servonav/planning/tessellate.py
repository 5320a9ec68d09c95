"""Space tessellation (fig. 4.2, Eq. 4.3): a line, square or cube lattice of search poses.

For a goal pair (ξ_a, ξ_b) at distance L = ‖X_a − X_b‖ and a minimum distance d_min, the lattice has
``n = ⌈L / d_min⌉ + 1`` nodes along axis 1 (the start -> goal segment), so the spacing is
``s = L / (n − 1) ≤ d_min`` and start and goal are nodes ``(0, k, k)`` and ``(n − 1, k, k)``. Across the
segment (m ≥ 2) the lattice extends ``k = ⌊margin (n − 1) + ½⌋`` nodes on each side (``margin`` is a
fraction of L; default 0.5: a square of side L, as the thesis' 37² = 1369 nodes for d_min = 14 mm at
495 mm). Axes: 1 = segment direction; 2 = horizontal, perpendicular to it (Z × axis 1, i.e. to the
left); 3 = axis 1 × axis 2 (up for a horizontal segment). All nodes keep the orientation of ξ_a
(constant orientation), except the goal node, which is ξ_b itself.
Re-initialization (``extra`` > 0) adds ``extra`` nodes per side along axis 1: ``n + extra`` nodes.

Kinggraph-3 (aerial robots): axis 3 is vertical for a level goal pair (tilted with the segment when
the goals are at different altitudes), and a cube of side L would reach below the ground or far above
the goals. The lattice therefore has an *altitude band* ``z_band = (z_lo, z_hi)`` (world Z, metres;
default :func:`default_band`: from half the lower goal's altitude to twice the higher goal's — a view
at most twice as close, or twice as far, as a goal's): layers of axis 3 with no node in the band are
not built, and the remaining nodes outside it are excluded from the graph (:meth:`Lattice.in_band`).
Nodes whose view leaves the model are excluded by the sensor (``SensorModel.valid``), which at high
altitude (a larger footprint) excludes more of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def nodes_per_side(length: float, d_min: float) -> int:
    """Nodes along the start -> goal axis, ``⌈length / d_min⌉ + 1`` (Eq. 4.3 is its m-th power)."""
    if not d_min > 0:
        raise ValueError(f"d_min must be positive, got {d_min}")
    return int(math.ceil(length / d_min - 1e-9)) + 1


def lattice_axes(Xa: np.ndarray, Xb: np.ndarray, m: int) -> np.ndarray:
    """Orthonormal lattice axes ``(m, 3)``: segment direction, then its horizontal normal, then up."""
    d = np.asarray(Xb, float) - np.asarray(Xa, float)
    L = np.linalg.norm(d)
    if L <= 0:
        raise ValueError("the two goal poses are at the same position")
    a1 = d / L
    a2 = np.cross([0.0, 0.0, 1.0], a1)
    if np.linalg.norm(a2) < 1e-9:  # vertical segment: pick +X as axis 2's seed
        a2 = np.cross(a1, [0.0, 1.0, 0.0])
    a2 /= np.linalg.norm(a2)
    a3 = np.cross(a1, a2)
    return np.stack([a1, a2, a3])[:m]


@dataclass
class Lattice:
    """A lattice of search poses. Node index ``idx`` (m ints) sits at ``origin + spacing·idx @ axes``."""

    origin: np.ndarray  # (3,) position of index (0, 0, 0)
    axes: np.ndarray  # (m, 3) orthonormal
    spacing: float
    shape: tuple[int, ...]
    start: tuple[int, ...]
    goal: tuple[int, ...]
    start_wMc: np.ndarray
    goal_wMc: np.ndarray
    z_band: tuple[float, float] | None = None  # altitude band (m = 3); None: every node

    def in_band(self, idx) -> bool:
        """Whether node ``idx`` is inside the altitude band (always True without a band)."""
        if self.z_band is None:
            return True
        z = float(self.position(idx)[2])
        return self.z_band[0] - 1e-9 <= z <= self.z_band[1] + 1e-9

    @property
    def m(self) -> int:
        """Lattice dimension (1, 2 or 3)."""
        return len(self.shape)

    @property
    def n_nodes(self) -> int:
        """Number of lattice nodes."""
        return int(np.prod(self.shape))

    def position(self, idx) -> np.ndarray:
        """World position (3,) [m] of lattice index ``idx`` (m integers): origin + spacing · idx · axes."""
        return self.origin + self.spacing * (np.asarray(idx, float) @ self.axes)

    def positions(self) -> np.ndarray:
        """All node positions ``(n_nodes, 3)``, in flat (C) order."""
        grids = np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij")
        idx = np.stack([g.ravel() for g in grids], axis=1).astype(float)
        return self.origin + self.spacing * (idx @ self.axes)

    def pose(self, idx) -> np.ndarray:
        """``wMc`` of a node: the goal node is ξ_b, every other node has ξ_a's orientation."""
        idx = tuple(int(i) for i in idx)
        if idx == self.goal:
            return self.goal_wMc.copy()
        M = self.start_wMc.copy()
        M[:3, 3] = self.position(idx)
        if idx == self.start:
            M[:3, 3] = self.start_wMc[:3, 3]
        return M


def default_band(za: float, zb: float) -> tuple[float, float]:
    """Default altitude band [m] of a kinggraph-3 (module doc) for goals at heights ``za``, ``zb`` [m]:
    ``(min(za, zb) / 2, 2 max(za, zb))``."""
    return 0.5 * min(za, zb), 2.0 * max(za, zb)


def _layout(wMa: np.ndarray, wMb: np.ndarray, d_min: float, m: int, margin: float, extra: int,
            z_band: tuple[float, float] | None):
    """Shape, start index, spacing, axes and band of the lattice (:func:`tessellate`), nothing built."""
    if m not in (1, 2, 3):
        raise ValueError(f"graph dimension m must be 1, 2 or 3, got {m}")
    Xa, Xb = wMa[:3, 3], wMb[:3, 3]
    L = float(np.linalg.norm(Xb - Xa))
    axes = lattice_axes(Xa, Xb, m)
    n = nodes_per_side(L, d_min) + int(extra)
    n = max(n, 2)
    s = L / (n - 1)
    k = int(np.floor(margin * (n - 1) + 0.5)) if m > 1 else 0
    lo, hi = (k, k)  # layers of axis 3 below / above the goals' layer
    band = None
    if m == 3:
        band = default_band(float(Xa[2]), float(Xb[2])) if z_band is None else \
            (float(z_band[0]), float(z_band[1]))
        if not band[0] - 1e-9 <= min(Xa[2], Xb[2]) <= max(Xa[2], Xb[2]) <= band[1] + 1e-9:
            raise ValueError(f"altitude band {band} does not contain both goal altitudes "
                             f"({Xa[2]:.6g}, {Xb[2]:.6g})")
        if axes[2, 2] > 1e-9:  # keep the layers l (-k..k) that have a node inside the band
            top = float(axes[2, 2]) * s
            z0, z1 = sorted((float(Xa[2]), float(Xa[2] + L * axes[0, 2])))
            # layer l spans [z0 + l·top, z1 + l·top]: kept where that meets the band (no list of layers)
            lo = min(k, max(0, int(np.floor((z1 - band[0] + 1e-9) / top))))
            hi = min(k, max(0, int(np.floor((band[1] + 1e-9 - z0) / top))))
    shape = (n,) + (2 * k + 1,) * (m - 1)
    start = (0,) + (k,) * (m - 1)
    if m == 3:
        shape, start = (n, 2 * k + 1, lo + hi + 1), (0, k, lo)
    return shape, start, s, axes, band


def lattice_nodes(wMa: np.ndarray, wMb: np.ndarray, d_min: float, m: int = 2, margin: float = 0.5,
                  extra: int = 0, z_band: tuple[float, float] | None = None) -> int:
    """Number of nodes :func:`tessellate` would build for the goal pair ``wMa``, ``wMb`` (4, 4, camera
    in the world) at spacing ``d_min`` [m] (computed, not allocated: a work estimate)."""
    return math.prod(_layout(wMa, wMb, d_min, m, margin, extra, z_band)[0])


def tessellate(
    wMa: np.ndarray, wMb: np.ndarray, d_min: float, m: int = 2, margin: float = 0.5, extra: int = 0,
    z_band: tuple[float, float] | None = None,
) -> Lattice:
    """Lattice of search poses for the goal pair ``wMa -> wMb`` (module doc); ``extra`` = re-inits.

    ``z_band`` (m = 3 only; default :func:`default_band`) must contain both goal altitudes."""
    shape, start, s, axes, band = _layout(wMa, wMb, d_min, m, margin, extra, z_band)
    goal = (shape[0] - 1,) + start[1:]
    Xa = wMa[:3, 3]
    origin = np.asarray(Xa, float) - s * (np.asarray(start, float) @ axes)
    return Lattice(origin, axes, s, shape, start, goal, np.array(wMa, float), np.array(wMb, float), band)
