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
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator

import numpy as np

from .tessellate import Lattice

COSTS = ("distance", "memory", "energy")
TIE = 1e-6  # "memory": distance tie-break per lattice step (in images)
CLIMB_WEIGHT = 4.0  # "energy": cost of one metre of climb, in metres of level flight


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

    # -- nodes -------------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return self.lattice.n_nodes

    def index(self, node: int) -> tuple[int, ...]:
        out = []
        for st in self.strides:
            q, node = divmod(node, st)
            out.append(q)
        return tuple(out)

    def node(self, idx) -> int:
        return int(sum(int(i) * st for i, st in zip(idx, self.strides, strict=False)))

    @property
    def start(self) -> int:
        return self.node(self.lattice.start)

    @property
    def goal(self) -> int:
        return self.node(self.lattice.goal)

    def pose(self, node: int) -> np.ndarray:
        return self.lattice.pose(self.index(node))

    def usable(self, node: int) -> bool:
        """Whether a node may be on a path (its pose sees the model, and it was not blocked)."""
        if node in self.blocked:
            return False
        if not self.lattice.in_band(self.index(node)):
            return False
        if self._node_ok is None:
            return True
        ok = self._ok.get(node)
        if ok is None:
            ok = self._ok[node] = bool(self._node_ok(self.pose(node)))
        return ok

    # -- edges -------------------------------------------------------------------------------------
    def neighbours(self, node: int) -> Iterator[tuple[int, float]]:
        """``(neighbour, weight)`` of every edge leaving ``node`` that is still in the graph."""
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
        self.removed.add((u, v))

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
        """Lower bound of the cost ``u -> v`` for the graph's cost (module doc; admissible, consistent)."""
        a, b = self.index(u), self.index(v)
        if self.cost == "distance":
            return self.lattice.spacing * float(np.sqrt(sum((x - y) ** 2 for x, y in zip(a, b, strict=True))))
        if self.cost == "memory":
            return (1.0 + TIE) * max(abs(x - y) for x, y in zip(a, b, strict=True))
        d = self.lattice.spacing * (np.asarray(b, float) - np.asarray(a, float)) @ self.lattice.axes
        return float(np.hypot(d[0], d[1])) + self.climb_weight * max(0.0, float(d[2]))

    def to_csgraph(self):
        """The explicit graph as a SciPy CSR matrix (for tests and oracles; O(3^m N) memory)."""
        from scipy.sparse import csr_matrix

        rows, cols, data = [], [], []
        for u in range(self.n_nodes):
            if not self.usable(u) and u != self.start:
                continue
            for v, w in self.neighbours(u):
                rows.append(u)
                cols.append(v)
                data.append(w)
        return csr_matrix((data, (rows, cols)), shape=(self.n_nodes, self.n_nodes))
