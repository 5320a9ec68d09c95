"""Paper figures of a mission, drawn from its output JSON (and the scene, when it can be reloaded).

Each function takes plain data (the dictionaries of ``plan.json``, ``navigation.json``, ...), an
optional :class:`~servonav.scene.PlanarScene` to draw under the poses and writes one PNG. Numbering
follows the thesis: fig. 7.1 (trajectory over the mesh), 7.4 (cost and velocity with memory switches),
6.4 (convergence-domain polygon), 7.7 (strip of memory images), 3.12 (onboard, virtual, difference).
World coordinates are metres, X east, Y north; the scene texture is drawn with its top to the north.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import matplotlib.patches

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..camera import Camera  # noqa: E402
from ..geometry import pose_to_matrix  # noqa: E402
from ..io import write_bytes_atomic  # noqa: E402
from ..render import ground_point  # noqa: E402
from ..scene import PlanarScene  # noqa: E402

DPI = 160
COLORS = {
    "trajectory": "#1a9e3a",  # green, as the thesis
    "path": "#1f5fbf",
    "memory": "#1f5fbf",
    "goal": "#d62728",
    "start": "#ff7f0e",
    "lattice": "#9a9a9a",
    "rejected": "#d62728",
    "switch": "#2ca02c",
    "domain": "#1f5fbf",
}
STYLE = {
    "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.grid": False, "savefig.bbox": "tight",
    "savefig.pad_inches": 0.04, "figure.dpi": DPI,
}


def _save(fig, path: str | Path) -> Path:
    """Render ``fig`` to PNG in memory, then write it atomically (no half-written figure on disk)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png")
    plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())


def _xy(poses) -> np.ndarray:
    """``(N, 2)`` positions from a list of 6-vector poses (``None`` entries dropped)."""
    rows = [p[:2] for p in (poses or []) if p is not None and len(p) >= 2 and p[0] is not None]
    return np.asarray(rows, dtype=float).reshape(-1, 2)


def footprint(camera: Camera, pose: Sequence[float]) -> np.ndarray | None:
    """Ground polygon ``(4, 2)`` seen by the camera at ``pose`` (None if a corner is above the horizon)."""
    wMc = pose_to_matrix(np.asarray(pose, dtype=float))
    pts = []
    for u, v in ((0, 0), (camera.width - 1, 0), (camera.width - 1, camera.height - 1),
                 (0, camera.height - 1)):
        p = ground_point(camera, wMc, u, v)
        if p is None:
            return None
        pts.append(p)
    return np.asarray(pts)


def _draw_scene(ax, scene: PlanarScene | None, box: tuple[float, float, float, float] | None) -> None:
    """Texture in world coordinates, cropped to ``box = (x0, x1, y0, y1)``."""
    if scene is not None:
        w, h = scene.size_m
        ax.imshow(scene.texture, cmap="gray", vmin=0, vmax=255, extent=(-w / 2, w / 2, -h / 2, h / 2),
                  origin="upper", interpolation="bilinear", alpha=0.9)
    if box is not None:
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")


def _box(points: np.ndarray, scene: PlanarScene | None, pad: float) -> tuple[float, float, float, float]:
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    if scene is not None:  # never crop past the texture
        w, h = scene.size_m
        lo = np.maximum(lo, [-w / 2, -h / 2])
        hi = np.minimum(hi, [w / 2, h / 2])
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def trajectory_figure(
    path: str | Path,
    scene: PlanarScene | None = None,
    camera: Camera | None = None,
    plan: dict | None = None,
    navigation: dict | None = None,
    title: str | None = None,
) -> Path:
    """Thesis fig. 7.1: trajectory (green), memory poses (*), goals (+ first, x last) over the mesh.

    ``plan`` (plan.json / teach.json) adds the lattice nodes, the rejected edges and the planned path;
    ``navigation`` (navigation.json) adds the true trajectory and its final pose.
    """
    plan, navigation = plan or {}, navigation or {}
    goal_poses = plan.get("goal_poses") or navigation.get("goal_poses") or []
    goals = _xy(goal_poses)
    memory = _xy(navigation.get("memory_poses") or plan.get("path_poses"))
    traj = _xy(navigation.get("trajectory"))
    lattice = _xy(plan.get("lattice_positions"))
    box = _trajectory_box(scene, camera, goal_poses, goals, memory, traj, lattice)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        _draw_scene(ax, scene, box)
        _draw_textureless(ax, scene.textureless if scene is not None else [])
        _draw_lattice(ax, lattice, plan.get("rejected_edges") or [])
        if camera is not None:
            _draw_goal_views(ax, camera, goal_poses)
        _draw_memory(ax, memory)
        _draw_trajectory(ax, traj)
        _draw_goals(ax, goals)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        if title:
            ax.set_title(title)
        return _save(fig, path)


def _trajectory_box(scene: PlanarScene | None, camera: Camera | None, goal_poses: Sequence,
                    goals: np.ndarray, memory: np.ndarray, traj: np.ndarray,
                    lattice: np.ndarray) -> tuple[float, float, float, float]:
    """The view of the trajectory figure: goals, memory and trajectory with a margin, the goal views
    (with a smaller margin) and the lattice, never past the texture."""
    everything = [a for a in (goals, memory, traj) if len(a)]
    if not everything:
        raise ValueError("nothing to draw: no goals, path or trajectory")
    pts = np.vstack(everything)
    span = float(np.ptp(pts, axis=0).max()) if len(pts) > 1 else 0.1
    pad = 0.12 * span + 0.01
    if camera is not None and len(goals):
        fps = [f for f in (footprint(camera, p) for p in goal_poses) if f is not None]
        if fps:
            pts = np.vstack([pts, *fps])
            pad = 0.03 * span + 0.005
    if len(lattice):
        pts = np.vstack([pts, lattice])
    return _box(pts, scene, pad)


def _draw_textureless(ax, zones: Sequence[Sequence[float]]) -> None:
    """The textureless zones ``(x0, y0, x1, y1)``, hatched."""
    for i, r in enumerate(zones):
        x0, x1 = sorted(r[0::2])
        y0, y1 = sorted(r[1::2])
        ax.add_patch(matplotlib.patches.Rectangle(
            (x0, y0), x1 - x0, y1 - y0, fill=False, hatch="///", ec="#e0a000", lw=1.0, zorder=2,
            label="textureless zone" if i == 0 else None))


def _draw_lattice(ax, lattice: np.ndarray, rejected: Sequence) -> None:
    """The lattice nodes (grey dots) and the edges found non-navigable (red segments)."""
    if len(lattice):
        ax.plot(lattice[:, 0], lattice[:, 1], ".", ms=2.2, color=COLORS["lattice"], alpha=0.85,
                label=f"lattice nodes ({len(lattice)})", zorder=2)
    for i, (a, b) in enumerate(rejected):
        ax.plot([a[0], b[0]], [a[1], b[1]], "-", lw=0.9, color=COLORS["rejected"], alpha=0.55, zorder=3,
                label=f"rejected edges ({len(rejected)})" if i == 0 else None)


def _draw_goal_views(ax, camera: Camera, goal_poses: Sequence) -> None:
    """The ground seen from each goal pose, dashed."""
    for i, p in enumerate(goal_poses):
        fp = footprint(camera, p)
        if fp is not None:
            ax.fill(fp[:, 0], fp[:, 1], fill=False, ls="--", lw=0.9, ec=COLORS["goal"],
                    zorder=3, label="goal views" if i == 0 else None)


def _draw_memory(ax, memory: np.ndarray) -> None:
    """The memory poses (*) joined by the planned path."""
    if len(memory):
        ax.plot(memory[:, 0], memory[:, 1], "-", lw=0.8, color=COLORS["path"], alpha=0.7, zorder=4)
        ax.plot(memory[:, 0], memory[:, 1], "*", ms=6, mfc="white", mec=COLORS["memory"], mew=0.9,
                zorder=5, label=f"memory poses ({len(memory)})")


def _draw_trajectory(ax, traj: np.ndarray) -> None:
    """The robot's trajectory (green), its start and its final pose."""
    if len(traj):
        ax.plot(traj[:, 0], traj[:, 1], "-", lw=1.8, color=COLORS["trajectory"], zorder=6,
                label="robot trajectory")
        ax.plot(traj[-1, 0], traj[-1, 1], "o", ms=5, mfc=COLORS["trajectory"], mec="white",
                zorder=7, label="final pose")
        ax.plot(traj[0, 0], traj[0, 1], "s", ms=5, mfc=COLORS["start"], mec="white", zorder=7,
                label="start")


def _draw_goals(ax, goals: np.ndarray) -> None:
    """The first goal (+), the last (x) and those between (diamonds)."""
    if len(goals):
        ax.plot(goals[0, 0], goals[0, 1], "+", ms=12, mew=2.2, color=COLORS["goal"], zorder=8,
                label="first goal")
        ax.plot(goals[-1, 0], goals[-1, 1], "x", ms=10, mew=2.2, color=COLORS["goal"], zorder=8,
                label="last goal")
        for g in goals[1:-1]:
            ax.plot(g[0], g[1], "D", ms=5, mfc="none", mec=COLORS["goal"], mew=1.5, zorder=8)


def cost_velocity_figure(
    path: str | Path,
    costs: Sequence[float],
    velocity_norms: Sequence[float],
    switch_iterations: Sequence[int] = (),
    memory_index: Sequence[int] | None = None,
    eps_v: float | None = None,
    title: str | None = None,
) -> Path:
    """Thesis fig. 7.4: cost C (top) and ‖u‖ (middle) against iteration, memory switches in green;
    the current memory element (bottom) when ``memory_index`` is given."""
    c = np.asarray([np.nan if v is None else v for v in costs], dtype=float)
    u = np.asarray([np.nan if v is None else v for v in velocity_norms], dtype=float)
    rows = 3 if memory_index else 2
    if memory_index:  # the switches where the logged element changes (switch_iterations also
        # counts the registrations' one-shot moves, which have no logged cost)
        switch_iterations = [k for k in range(1, len(memory_index))
                             if memory_index[k] != memory_index[k - 1]]
    ratios = [3, 3, 1.4][:rows]
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(rows, 1, figsize=(6.4, 0.62 * sum(ratios) + 0.3), sharex=True,
                                 gridspec_kw={"height_ratios": ratios, "hspace": 0.08})
        for ax, y, label in ((axes[0], c, "cost C"), (axes[1], u, "‖u‖ (m/s)")):
            pos = y[np.isfinite(y) & (y > 0)]
            ax.plot(np.arange(len(y)), y, lw=1.0, color="black")
            if len(pos) and pos.max() / max(pos.min(), 1e-300) > 50:
                ax.set_yscale("log")
            ax.set_ylabel(label)
            for k, s in enumerate(switch_iterations or []):
                ax.axvline(s, color=COLORS["switch"], lw=0.7, alpha=0.8,
                           label="memory switch" if k == 0 and ax is axes[0] else None)
        if eps_v:
            axes[1].axhline(eps_v, color="#555555", ls=":", lw=1.0, label=rf"$\varepsilon_v$ = {eps_v:g}")
            axes[1].legend(loc="lower left", bbox_to_anchor=(1.0, 0.0), frameon=False)
        if switch_iterations:
            axes[0].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
        if rows == 3:
            m = np.asarray(memory_index, dtype=float)
            axes[2].step(np.arange(len(m)), m, where="post", color=COLORS["memory"], lw=1.2)
            axes[2].set_ylabel("element")
            axes[2].yaxis.get_major_locator().set_params(integer=True)
        axes[-1].set_xlabel("iteration")
        axes[-1].set_xlim(0, max(len(c), len(u), 1) - 1)
        if title:
            axes[0].set_title(title)
        return _save(fig, path)


def domain_directions(n: int) -> np.ndarray:
    """The ``n`` planar lattice directions, 0 = +X then counter-clockwise (unit vectors ``(n, 2)``)."""
    ang = 2 * np.pi * np.arange(n) / n
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


def domain_figure(
    path: str | Path,
    domains: dict[str, dict],
    scene: PlanarScene | None = None,
    title: str | None = None,
) -> Path:
    """Thesis fig. 6.4: convergence-domain polygons around the centre pose, over the mesh.

    ``domains`` maps a label (e.g. ``"virtual 2 DoF"``) to a domain.json dictionary (``extents_m``,
    optional ``directions``, ``center_pose``, ``d_min_m``). Only the planar part is drawn.
    """
    markers = ["o", "x", "+", "s", "D", "^"]
    palette = ["#1f5fbf", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    polys = []
    for d in domains.values():
        ext = np.asarray([0.0 if e is None else e for e in d["extents_m"]], dtype=float)
        dirs = np.asarray(d.get("directions") or domain_directions(len(ext)), dtype=float)[:, :2]
        norm = np.linalg.norm(dirs, axis=1, keepdims=True)
        dirs = np.where(norm > 0, dirs / np.where(norm > 0, norm, 1), 0)
        center = np.asarray((d.get("center_pose") or [0, 0])[:2], dtype=float)
        keep = np.linalg.norm(dirs, axis=1) > 0.5  # drop pure-z directions of a 3-D lattice
        polys.append((center, center + ext[keep, None] * dirs[keep], float(d.get("d_min_m") or 0)))
    allpts = np.vstack([np.vstack([c, p]) for c, p, _ in polys])
    span = max(float(np.ptp(allpts, axis=0).max()), 1e-3)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(4.6, 4.2))
        _draw_scene(ax, scene, _box(allpts, scene, 0.25 * span))
        for k, (label, (center, pts, dmin)) in enumerate(zip(domains, polys, strict=True)):
            col, mk = palette[k % len(palette)], markers[k % len(markers)]
            closed = np.vstack([pts, pts[:1]])
            ax.fill(closed[:, 0], closed[:, 1], color=col, alpha=0.12, zorder=3)
            ax.plot(closed[:, 0], closed[:, 1], "-", color=col, lw=1.3, zorder=4)
            ax.plot(pts[:, 0], pts[:, 1], mk, ms=6, mew=1.5, color=col, mfc="none" if mk in "osD^" else col,
                    zorder=5, label=f"{label} (d_min = {dmin * 1e3:.1f} mm)")
            if dmin > 0:
                t = np.linspace(0, 2 * np.pi, 128)
                ax.plot(center[0] + dmin * np.cos(t), center[1] + dmin * np.sin(t), ":", color=col, lw=1.0,
                        zorder=4)
        c0 = polys[0][0]
        ax.plot(c0[0], c0[1], "o", ms=6, color="black", mec="white", zorder=6, label=r"centre pose $\xi_C$")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False, ncol=1)
        if title:
            ax.set_title(title)
        return _save(fig, path)


def _grey(img: np.ndarray) -> np.ndarray:
    return np.ma.masked_invalid(np.asarray(img, dtype=float))


def memory_strip_figure(
    path: str | Path,
    images: Sequence[np.ndarray],
    labels: Sequence[str],
    columns: int = 6,
    title: str | None = None,
) -> Path:
    """Thesis fig. 7.7: consecutive memory images side by side (at most ``columns`` per row)."""
    n = len(images)
    if n == 0:
        raise ValueError("no memory images")
    cols = min(columns, n)
    rows = int(np.ceil(n / cols))
    h, w = np.shape(images[0])[:2]
    cell = 1.55
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(rows, cols, figsize=(cell * cols, cell * rows * h / w + 0.25 * rows),
                                 squeeze=False)
        for ax in axes.flat:
            ax.axis("off")
        for ax, img, lab in zip(axes.flat, images, labels, strict=False):
            ax.imshow(_grey(img), cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_title(lab, fontsize=8, pad=2)
        if title:
            fig.suptitle(title, y=1.0)
        fig.subplots_adjust(wspace=0.04, hspace=0.18)
        return _save(fig, path)


def zn(img: np.ndarray) -> np.ndarray:
    """Zero-mean, unit-std image over its finite pixels (NaN kept)."""
    a = np.asarray(img, dtype=float)
    f = np.isfinite(a)
    if not f.any():
        return a
    return (a - a[f].mean()) / (a[f].std() + 1e-9)


def comparison_figure(
    path: str | Path,
    triples: Sequence[tuple[np.ndarray, np.ndarray, str]],
    title: str | None = None,
) -> Path:
    """Thesis fig. 3.12: desired virtual images (top), onboard images (middle), their ZN difference
    (bottom). ``triples`` = ``[(virtual, onboard, label), ...]``, grey levels 0-255 with NaN = no data."""
    n = len(triples)
    if n == 0:
        raise ValueError("no image pairs")
    h, w = np.shape(triples[0][0])[:2]
    cell = 2.0
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(3, n, figsize=(cell * n + 0.6, 3 * cell * h / w + 0.5), squeeze=False)
        im = None
        diffs = [zn(onboard) - zn(virt) for virt, onboard, _ in triples]
        finite = np.concatenate([np.abs(d[np.isfinite(d)]) for d in diffs])
        lim = float(np.percentile(finite, 99)) if finite.size else 1.0  # one symmetric scale for all
        lim = max(lim, 1e-3)
        for j, ((virt, onboard, lab), diff) in enumerate(zip(triples, diffs, strict=True)):
            for i, (img, kw) in enumerate((
                (virt, {"cmap": "gray", "vmin": 0, "vmax": 255}),
                (onboard, {"cmap": "gray", "vmin": 0, "vmax": 255}),
                (diff, {"cmap": "RdBu_r", "vmin": -lim, "vmax": lim}),
            )):
                ax = axes[i, j]
                shown = ax.imshow(_grey(img), interpolation="nearest", **kw)
                if i == 2:
                    im = shown
                ax.set_xticks([])
                ax.set_yticks([])
            axes[0, j].set_title(lab, fontsize=8, pad=2)
        for i, name in enumerate(("virtual $I^*$", "onboard $I$", "ZN difference")):
            axes[i, 0].set_ylabel(name)
        fig.subplots_adjust(wspace=0.04, hspace=0.06, right=0.9)
        cax = fig.add_axes([0.915, 0.12, 0.015, 0.22])
        bar = fig.colorbar(im, cax=cax)
        bar.ax.tick_params(labelsize=7)
        bar.set_label("ZN difference [std]", fontsize=7)
        if title:
            fig.suptitle(title)
        return _save(fig, path)
