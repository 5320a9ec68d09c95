"""Graph update (fig. 4.2, decision 1): remove the edges judged non-navigable; when start and goal
no longer connect, re-initialize the lattice with one more node per side.

An edge whose *target* measurement cannot be servoed to at all (singular interaction matrix: a
textureless view) rejects every edge entering that node; the node is blocked at once instead of
simulating its other 3^m − 2 in-edges one by one (they would all be judged non-navigable).
"""

from __future__ import annotations

import numpy as np

from .interfaces import Verdict
from .kinggraph import KingGraph
from .tessellate import Lattice, tessellate


def remove_rejected(graph: KingGraph, edges: list[tuple[int, int]], verdicts: list[Verdict]
                    ) -> list[tuple[int, int]]:
    """Remove the non-navigable ``edges`` (pairs of nodes) of ``graph``; returns those removed."""
    rejected = []
    for (u, v), ver in zip(edges, verdicts, strict=False):
        if ver.navigable:
            continue
        graph.remove_edge(u, v)
        if ver.target_unusable:
            graph.block_node(v)
        rejected.append((u, v))
    return rejected


def reinitialize(lattice: Lattice, d_min: float, margin: float, extra: int) -> Lattice:
    """The lattice of the same goal pair with ``extra`` more nodes per side than Eq. 4.3 gives."""
    return tessellate(lattice.start_wMc, lattice.goal_wMc, d_min, lattice.m, margin, extra,
                      lattice.z_band)


def edge_positions(graph: KingGraph, edges: list[tuple[int, int]]) -> list[list[list[float]]]:
    """Edges as ``[[x, y, z], [x, y, z]]`` position pairs (for plan.json and figures)."""
    out = []
    for u, v in edges:
        out.append([np.round(graph.pose(u)[:3, 3], 9).tolist(), np.round(graph.pose(v)[:3, 3], 9).tolist()])
    return out
