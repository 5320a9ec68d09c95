"""SNA path-planning stage (thesis ch. 4, fig. 4.2), one module per block.

The planner is sensor-agnostic (OMPL-like): it talks to a :class:`~.interfaces.SensorModel` (a
measurement at a pose) and a :class:`~.interfaces.NavigabilityChecker` (is the edge a -> b navigable
by a positioning task?). PNS is one set of plug-ins (:mod:`servonav.sensors.plane_camera`), the range
profile over a height map another (:mod:`servonav.sensors.altimeter`).

Blocks: :mod:`.convergence_domain`, :mod:`.tessellate`, :mod:`.kinggraph`, :mod:`.astar`,
:mod:`.virtual_memory`, :mod:`.navigability`, :mod:`.graph_update`; :mod:`.stage` chains them.
The PNS instantiation from a mission file is the composition root's, :mod:`servonav.pns`.
"""

from .astar import astar
from .convergence_domain import DomainResult, convergence_domain, lattice_directions
from .interfaces import NavigabilityChecker, SensorModel, Verdict
from .kinggraph import KingGraph
from .navigability import ServoNavigability
from .stage import Planner, PlanParams, PlanResult
from .tessellate import Lattice, nodes_per_side, tessellate

__all__ = [
    "astar", "DomainResult", "convergence_domain", "lattice_directions", "NavigabilityChecker",
    "SensorModel", "Verdict", "KingGraph", "ServoNavigability", "PlanParams", "PlanResult", "Planner",
    "Lattice", "nodes_per_side", "tessellate",
]


def __getattr__(name: str):
    """``plan_mission`` and ``mission_domain``, the PNS runs of a mission, live in the composition
    root :mod:`servonav.pns` (the planner knows no sensor); the old import path still finds them."""
    if name in ("plan_mission", "mission_domain"):
        from .. import pns

        return getattr(pns, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
