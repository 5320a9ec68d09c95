"""Path search (fig. 4.2): A* with the Euclidean heuristic over the kinggraph-m.

A plain binary-heap A* over the implicit neighbours of :class:`~.kinggraph.KingGraph`; with an
admissible, consistent heuristic it returns a shortest path (same cost as Dijkstra's algorithm).
"""

from __future__ import annotations

import heapq

from .kinggraph import KingGraph


def astar(graph: KingGraph, start: int | None = None, goal: int | None = None
          ) -> tuple[list[int] | None, float, int]:
    """Shortest path ``start -> goal`` as ``(nodes, cost, expanded)``; ``(None, inf, expanded)`` when
    the goal is not reachable. Defaults: the lattice's start and goal nodes."""
    s = graph.start if start is None else start
    g = graph.goal if goal is None else goal
    h = graph.heuristic
    dist = {s: 0.0}
    parent: dict[int, int] = {}
    closed: set[int] = set()
    heap = [(h(s, g), 0.0, s)]
    expanded = 0
    while heap:
        _, d, u = heapq.heappop(heap)
        if u in closed:
            continue
        if u == g:
            path = [u]
            while u != s:
                u = parent[u]
                path.append(u)
            return path[::-1], d, expanded
        closed.add(u)
        expanded += 1
        for v, w in graph.neighbours(u):
            if v in closed:
                continue
            nd = d + w
            if nd < dist.get(v, float("inf")):
                dist[v] = nd
                parent[v] = u
                heapq.heappush(heap, (nd + h(v, g), nd, v))
    return None, float("inf"), expanded
