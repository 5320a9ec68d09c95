"""Navigation graph (fig. 4.2): the weighted kinggraph-m of poses (thesis §2.3.1, Eq. 4.4).

Every node of the lattice is linked to its 3^m − 1 neighbours (the moves of a king). The graph is
implicit (neighbours computed from the lattice index), directed (a positioning task a -> b is not
b -> a) and supports removing edges (graph update) and excluding nodes whose pose does not see the
model (or, for m = 3, whose altitude is outside the lattice's altitude band).

Path costs (``[planning] cost``; thesis ch. 8 "other heuristics"), each with an admissible and
consistent A* heuristic, so A* returns a path of the same cost as Dijkstra's algorithm:

* ``"distance"`` (thesis Eq. 4.4): edge = Euclidean distance ``spacing · ‖Δidx‖``; heuristic =
  Euclidean distance to the goal.
* ``"memory"``: the number of memory images — edge = ``1 + TIE · ‖Δidx‖`` (one image per edge, plus a
  tie-break towards shorter moves that is too small to trade an image for distance on any lattice
  below 10^5 nodes per path); heuristic = ``(1 + TIE)`` × the Chebyshev lattice distance (a king
  needs at least that many moves, each costing at least ``1 + TIE``).
* ``"energy"`` (aerial robots): edge = horizontal distance ``‖Δp_xy‖`` + ``k · max(0, Δz)`` (climbing
  costs ``k`` metres of level flight per metre; descending is free), ``k = climb_weight`` (default
  :data:`CLIMB_WEIGHT`); heuristic = horizontal distance to the goal + ``k · max(0, z_goal − z)``
  (by the triangle inequality no path is shorter horizontally, and any path climbs at least the
  net height difference).

Local refinement (``[planning] refine = "local"``, beyond the thesis): an edge judged non-navigable
may be *split* at its midpoint (:meth:`KingGraph.split_edge`): the edge u -> v is replaced by
u -> m -> v, m a new node off the lattice (shared by every edge split at the same point, e.g. v -> u).
Split edges cost what their length costs ("distance" and "energy": half of the edge each, so the
path keeps its cost; "memory": one image each). The heuristics above stay admissible and consistent
with split nodes: they are computed from positions (fractional lattice indices for "memory":
``⌈Chebyshev⌉ + TIE · Chebyshev``, since every edge moves at most one lattice step and costs at least
one image).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator

import numpy as np

from ..plan_params import CLIMB_WEIGHT
from .tessellate import Lattice

COSTS = ("distance", "memory", "energy")
TIE = 1e-6  # "memory": distance tie-break per lattice step (in images)


class KingGraph:
    """Kinggraph-m over a :class:`Lattice`. Nodes are flat (C-order) integers."""

    def __init__(self, lattice: Lattice, node_ok: Callable[[np.ndarray], bool] | None = None,
                 cost: str = "distance", climb_weight: float = CLIMB_WEIGHT) -> None:
        if cost not in COSTS:
            raise ValueError(f"unknown path cost {cost!r}; expected one of {', '.join(COSTS)}")
        if not climb_weight >= 0:
            raise ValueError(f"climb_weight must be >= 0, got {climb_weight}")
        self.lattice = lattice
        self.shape = lattice.shape
        self.m = lattice.m
        self.cost, self.climb_weight = cost, float(climb_weight)
        self.strides = tuple(int(np.prod(self.shape[i + 1:])) for i in range(self.m))
        offs = [o for o in itertools.product((-1, 0, 1), repeat=self.m) if any(o)]
        self.offsets = offs
        self.weights = [self._edge_cost(np.asarray(o, float)) for o in offs]
        self.flat_offsets = [sum(o[i] * self.strides[i] for i in range(self.m)) for o in offs]
        self.removed: set[tuple[int, int]] = set()
        self.blocked: set[int] = set()  # nodes no edge may enter
        self._node_ok = node_ok
        self._ok: dict[int, bool] = {}
        self.extra: list[np.ndarray] = []  # positions of split nodes (ids n_nodes, n_nodes + 1, ...)
        self._extra_ids: dict[tuple[float, ...], int] = {}
        self.added: dict[int, list[tuple[int, float]]] = {}  # out-edges created by splits

    # -- nodes -------------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        """Number of lattice nodes (split nodes are numbered from here on)."""
        return self.lattice.n_nodes

    @property
    def n_total(self) -> int:
        """Lattice nodes plus split nodes."""
        return self.lattice.n_nodes + len(self.extra)

    def position(self, node: int) -> np.ndarray:
        """World position (3,) [m] of any node (lattice or split), in the world frame."""
        if node >= self.n_nodes:
            return self.extra[node - self.n_nodes]
        return self.lattice.position(self.index(node))

    def index(self, node: int) -> tuple[int, ...]:
        """Lattice index (one integer per dimension m) of the lattice node ``node``."""
        out = []
        for st in self.strides:
            q, node = divmod(node, st)
            out.append(q)
        return tuple(out)

    def node(self, idx) -> int:
        """Node id of the lattice index ``idx`` (m integers), flat C order."""
        return int(sum(int(i) * st for i, st in zip(idx, self.strides, strict=False)))

    @property
    def start(self) -> int:
        """Node id of the start pose."""
        return self.node(self.lattice.start)

    @property
    def goal(self) -> int:
        """Node id of the goal pose."""
        return self.node(self.lattice.goal)

    def pose(self, node: int) -> np.ndarray:
        """``wMc`` (4, 4, camera in the world; position [m]) of a node (a split node keeps the start's
        orientation, as the lattice nodes)."""
        if node >= self.n_nodes:
            M = self.lattice.start_wMc.copy()
            M[:3, 3] = self.extra[node - self.n_nodes]
            return M
        return self.lattice.pose(self.index(node))

    def usable(self, node: int) -> bool:
        """Whether a node may be on a path (its pose sees the model, and it was not blocked)."""
        if node in self.blocked:
            return False
        if node < self.n_nodes and not self.lattice.in_band(self.index(node)):
            return False
        if self._node_ok is None:
            return True
        ok = self._ok.get(node)
        if ok is None:
            ok = self._ok[node] = bool(self._node_ok(self.pose(node)))
        return ok

    # -- edges -------------------------------------------------------------------------------------
    def neighbours(self, node: int) -> Iterator[tuple[int, float]]:
        """``(neighbour, weight)`` of every edge leaving ``node`` that is still in the graph; the weight
        is the edge's cost (module doc: [m] for "distance" and "energy", images for "memory")."""
        if node < self.n_nodes:
            yield from self._lattice_neighbours(node)
        for v, w in self.added.get(node, ()):
            if (node, v) not in self.removed and self.usable(v):
                yield v, w

    def _lattice_neighbours(self, node: int) -> Iterator[tuple[int, float]]:
        idx = self.index(node)
        for off, foff, w in zip(self.offsets, self.flat_offsets, self.weights, strict=False):
            ok = True
            for i in range(self.m):
                j = idx[i] + off[i]
                if j < 0 or j >= self.shape[i]:
                    ok = False
                    break
            if not ok:
                continue
            v = node + foff
            if (node, v) in self.removed or not self.usable(v):
                continue
            yield v, w

    def remove_edge(self, u: int, v: int) -> None:
        """Remove the directed edge ``u -> v`` (node ids) from the graph."""
        self.removed.add((u, v))

    def split_edge(self, u: int, v: int) -> int:
        """Replace the edge ``u -> v`` by ``u -> m -> v`` (module doc); returns the midpoint node m."""
        pm = 0.5 * (self.position(u) + self.position(v))
        key = tuple(np.round(pm, 9).tolist())
        m = self._extra_ids.get(key)
        if m is None:
            m = self._extra_ids[key] = self.n_total
            self.extra.append(pm)
        self.removed.add((u, v))
        for a, b in ((u, m), (m, v)):
            out = self.added.setdefault(a, [])
            if all(x != b for x, _ in out):
                out.append((b, self._cost_between(self.position(a), self.position(b))))
        return m

    def _cost_between(self, pa: np.ndarray, pb: np.ndarray) -> float:
        """Weight of a straight move between two positions (split edges)."""
        d = np.asarray(pb, float) - np.asarray(pa, float)
        if self.cost == "distance":
            return float(np.linalg.norm(d))
        if self.cost == "memory":
            return 1.0 + TIE * float(np.linalg.norm(d)) / self.lattice.spacing
        return float(np.hypot(d[0], d[1])) + self.climb_weight * max(0.0, float(d[2]))

    def block_node(self, v: int) -> None:
        """Remove every edge entering ``v`` (its measurement cannot be servoed to)."""
        self.blocked.add(v)

    def _edge_cost(self, off: np.ndarray) -> float:
        """Weight of the move ``off`` (m lattice steps; the same from every node: the lattice is affine)."""
        if self.cost == "distance":
            return self.lattice.spacing * float(np.linalg.norm(off))
        if self.cost == "memory":
            return 1.0 + TIE * float(np.linalg.norm(off))
        d = self.lattice.spacing * (off @ self.lattice.axes)
        return float(np.hypot(d[0], d[1])) + self.climb_weight * max(0.0, float(d[2]))

    def heuristic(self, u: int, v: int) -> float:
        """Lower bound of the cost ``u -> v`` (node ids) in the graph's cost unit ([m] or images; module
        doc; admissible, consistent)."""
        if u >= self.n_nodes or v >= self.n_nodes:
            return self._position_heuristic(self.position(u), self.position(v))
        a, b = self.index(u), self.index(v)
        if self.cost == "distance":
            return self.lattice.spacing * float(np.sqrt(sum((x - y) ** 2 for x, y in zip(a, b, strict=True))))
        if self.cost == "memory":
            return (1.0 + TIE) * max(abs(x - y) for x, y in zip(a, b, strict=True))
        d = self.lattice.spacing * (np.asarray(b, float) - np.asarray(a, float)) @ self.lattice.axes
        return float(np.hypot(d[0], d[1])) + self.climb_weight * max(0.0, float(d[2]))

    def _position_heuristic(self, pa: np.ndarray, pb: np.ndarray) -> float:
        d = np.asarray(pb, float) - np.asarray(pa, float)
        if self.cost == "distance":
            return float(np.linalg.norm(d))
        if self.cost == "memory":
            cheb = float(np.max(np.abs(self.lattice.axes @ d))) / self.lattice.spacing
            return math.ceil(cheb - 1e-9) + TIE * cheb
        return float(np.hypot(d[0], d[1])) + self.climb_weight * max(0.0, float(d[2]))

    def to_csgraph(self):
        """The explicit graph as a SciPy CSR matrix (for tests and oracles; O(3^m N) memory)."""
        from scipy.sparse import csr_matrix

        rows, cols, data = [], [], []
        n = self.n_total
        for u in range(n):
            if not self.usable(u) and u != self.start:
                continue
            for v, w in self.neighbours(u):
                rows.append(u)
                cols.append(v)
                data.append(w)
        return csr_matrix((data, (rows, cols)), shape=(n, n))
