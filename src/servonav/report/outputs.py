"""The figures of an output folder, drawn from its JSON (:func:`make_figures`), and the JSON itself
(:func:`load_outputs`)."""


from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..camera import Camera
    from ..memory import SensoryMemory
    from ..mission import Mission
    from ..scene import PlanarScene

#: File name -> caption, in report order.
FIGURES: dict[str, str] = {
    "trajectory.png": "Robot trajectory (green), memory poses (*), first (+) and last (x) goal over the "
                      "textured mesh; grey dots are the lattice nodes, red segments the edges found "
                      "non-navigable (thesis fig. 7.1).",
    "cost_velocity.png": "Cost C (top), input velocity norm ‖u‖ (middle) and current memory element "
                         "(bottom) against iteration; memory switches in green (thesis fig. 7.4).",
    "domain.png": "Extents of the convergence domain around the centre pose ξ_C, projected over the mesh; "
                  "dotted: the circle of radius d_min (thesis fig. 6.4).",
    "memory_strip.png": "Elements of the visual memory (virtual desired images), evenly spaced along the "
                        "path (thesis fig. 7.7).",
    "comparison.png": "Desired virtual images (top), onboard images of the world when each element was "
                      "reached (middle) and their ZN difference (bottom) (thesis fig. 3.12).",
    "servo_cost_velocity.png": "Positioning task: cost C and velocity norm ‖u‖ against iteration.",
}

_MISSION_KEYS = ("mission", "task")


def load_outputs(folder: str | Path) -> dict[str, dict]:
    """Every top-level ``*.json`` of ``folder`` that parses to an object, by file stem."""
    out = {}
    for p in sorted(Path(folder).glob("*.json")):
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            continue
        if isinstance(data, dict):
            out[p.stem] = data
    return out


def _load_context(outputs: dict[str, dict]):
    """(mission or None) from the first JSON naming a mission/task file that still validates."""
    from ..mission import MissionError, load_mission

    for data in outputs.values():
        for key in _MISSION_KEYS:
            path = data.get(key)
            if isinstance(path, str) and Path(path).is_file():
                try:
                    return load_mission(path, need="mission" if key == "mission" else "task")
                except MissionError:
                    try:
                        return load_mission(path, need="task" if key == "mission" else "mission")
                    except MissionError:
                        continue
    return None


def _norms(vels) -> list[float]:
    return [float(np.linalg.norm(v)) if v is not None else float("nan") for v in vels or []]


def _spread(n: int, k: int) -> list[int]:
    """``k`` indices spread evenly over ``range(n)``, first and last included."""
    if n <= k:
        return list(range(n))
    return sorted({int(round(i)) for i in np.linspace(0, n - 1, k)})


def make_figures(folder: str | Path, overwrite: bool = False) -> list[Path]:
    """Draw the figures of ``folder`` from its JSON; keep existing PNGs unless ``overwrite``.

    Returns the paths written. A figure whose data is absent is skipped, never faked.
    """
    folder = Path(folder)
    outputs = load_outputs(folder)
    mission = _load_context(outputs)
    scene = mission.scene if mission is not None else None
    camera = mission.camera if mission is not None else None
    nav = outputs.get("navigation")

    def want(name: str) -> Path | None:
        p = folder / name
        return p if overwrite or not p.exists() else None

    drawn = [
        _trajectory_png(want, outputs, scene, camera),
        _navigation_costs_png(want, nav, mission.settings.eps_v if mission is not None else None),
        _servo_costs_png(want, outputs.get("servo")),
        _domain_png(want, outputs, scene),
        _memory_strip_png(want, folder),
        _comparison_png(want, mission, nav),
    ]
    return [p for p in drawn if p is not None]


#: ``want(name)``: the path to draw figure ``name`` at, or None to keep the one on disk.
_Want = Callable[[str], Path | None]


def _trajectory_png(want: _Want, outputs: dict[str, dict], scene: PlanarScene | None,
                    camera: Camera | None) -> Path | None:
    """trajectory.png from plan.json (or teach.json) and navigation.json."""
    from . import figures as F

    plan = outputs.get("plan") or outputs.get("teach")
    nav = outputs.get("navigation")
    if not (plan or nav) or not (p := want("trajectory.png")):
        return None
    kind = "teach" if "teach" in outputs and "plan" not in outputs else "plan"
    title = f"Navigation ({'reached' if nav.get('reached_goal') else 'did not reach'} the goal)" \
        if nav else f"Planned path ({kind})"
    return F.trajectory_figure(p, scene, camera, plan, nav, title=title)


def _navigation_costs_png(want: _Want, nav: dict | None, eps_v: float | None) -> Path | None:
    """cost_velocity.png from navigation.json, with the line of ``eps_v`` when the mission is known."""
    from . import figures as F

    if not nav or not nav.get("costs") or not (p := want("cost_velocity.png")):
        return None
    return F.cost_velocity_figure(
        p, nav["costs"], nav.get("velocity_norms") or [], nav.get("switch_iterations") or [],
        nav.get("memory_index"), eps_v=eps_v)


def _servo_costs_png(want: _Want, servo: dict | None) -> Path | None:
    """servo_cost_velocity.png from servo.json."""
    from . import figures as F

    if not servo or not servo.get("costs") or not (p := want("servo_cost_velocity.png")):
        return None
    return F.cost_velocity_figure(p, servo["costs"], _norms(servo.get("velocities")),
                                  title=f"Positioning task ({servo.get('config', '')})")


def _domains(outputs: dict[str, dict]) -> dict[str, dict]:
    """The convergence domains of domain.json and of plan.json's pairs, by figure label."""
    candidates = [("", outputs.get("domain"))]
    pairs = (outputs.get("plan") or {}).get("pairs") or []
    candidates += [(f"pair {i}: " if len(pairs) > 1 else "", p.get("domain")) for i, p in enumerate(pairs)]
    domains = {}
    for prefix, dom in candidates:
        if isinstance(dom, dict) and dom.get("extents_m"):
            dof = dom.get("dof")
            ndof = len(dof) if isinstance(dof, list) else dof or 2
            domains[f"{prefix}{dom.get('config', 'virtual')} {ndof} DoF"] = dom
    return domains


def _domain_png(want: _Want, outputs: dict[str, dict], scene: PlanarScene | None) -> Path | None:
    """domain.png from domain.json and plan.json's pairs."""
    from . import figures as F

    domains = _domains(outputs)
    if not domains or not (p := want("domain.png")):
        return None
    return F.domain_figure(p, domains, scene)


def _load_memory(folder: Path) -> SensoryMemory | None:
    """The memory of ``folder`` (``folder/memory``), or None if absent or damaged."""
    if not (folder / "memory" / "manifest.json").is_file():
        return None
    from ..memory import SensoryMemory

    try:
        return SensoryMemory.load(folder / "memory")
    except Exception:  # a damaged memory is reported by the commands, not by the report
        return None


def _memory_strip_png(want: _Want, folder: Path) -> Path | None:
    """memory_strip.png: up to 12 memory elements spread along the path."""
    from . import figures as F

    memory = _load_memory(folder)
    if memory is None or not len(memory) or not (p := want("memory_strip.png")):
        return None
    idx = _spread(len(memory), 12)
    imgs = [_display(memory.measurements[i]) for i in idx]
    return F.memory_strip_figure(p, imgs, [rf"$I^*_{{{i}}}$" for i in idx])


def _comparison_png(want: _Want, mission: Mission | None, nav: dict | None) -> Path | None:
    """comparison.png: virtual and onboard images of the elements served (needs the mission)."""
    from . import figures as F

    if not nav or mission is None or not nav.get("memory_poses") or not nav.get("trajectory") or \
            not (p := want("comparison.png")):
        return None
    triples = _comparison_images(mission, nav)
    return F.comparison_figure(p, triples) if triples else None


def _display(m: np.ndarray) -> np.ndarray:
    """A stored measurement as grey levels 0-255 (a ZN feature is stretched to that range)."""
    a = np.asarray(m, dtype=float)
    if a.ndim != 2:
        a = a.reshape(a.shape[0], -1)
    f = np.isfinite(a)
    if f.any() and (a[f].min() < -1 or a[f].max() > 256):
        lo, hi = np.percentile(a[f], [0.5, 99.5])
        a = 255 * (a - lo) / max(hi - lo, 1e-9)
    return a


def _comparison_images(mission, nav: dict, k: int = 4):
    """(virtual, onboard, label) for up to ``k`` memory elements the robot served: the model rendered
    at the memory pose, and the world seen from the logged true pose closest to it (the pose where the
    robot reached that element; the report is a logger and may read the ground truth)."""
    from ..geometry import pose_to_matrix
    from ..pns import mission_world
    from ..render import render

    world = mission_world(mission)
    traj = np.asarray([p for p in nav["trajectory"] if p is not None], dtype=float)
    mem = np.asarray(nav["memory_poses"], dtype=float)
    if not len(traj) or not len(mem):
        return []
    index = nav.get("memory_index") or []
    served = sorted({int(i) for i in index if 0 <= int(i) < len(mem)}) or list(range(len(mem)))
    out = []
    for el in (served[i] for i in _spread(len(served), k)):
        j = int(np.argmin(np.linalg.norm(traj[:, :3] - mem[el, :3], axis=1)))
        virt, _ = render(mission.scene, mission.camera, pose_to_matrix(mem[el]))
        onboard, _ = world.view(pose_to_matrix(traj[j]))
        err = float(np.linalg.norm(traj[j, :3] - mem[el, :3]))
        near = f"{err:.2f} m" if abs(float(mem[el, 2])) >= 1.0 else f"{err * 1e3:.1f} mm"
        out.append((virt, onboard, f"element {el}\nrobot {near} from it"))
    return out
