"""Shape of the photometric costs around a desired pose (thesis fig. 3.2, section 3.3.2).

SSD, GSSD (Gaussian then SSD), ZNSSD and GZNSSD between the desired image (rendered from the model at
the desired pose) and images taken at translations along x and along y, without and with an
illumination change of the world (gain 1.3, offset -20, gamma 0.8: the issue-4 values). Prints, per
cost, the basin width (the monotone region around the minimum: cost strictly rising on both sides),
the offset of the minimum and its value relative to the curve's maximum, and writes a PNG plot.

Indoor scale of the thesis (3.6): a 4 m print of an aerial image, camera 320x240 (fx 200 px) at 0.9 m.

    python benchmarks/bench_costs.py [--out DIR] [--range 0.3] [--step 0.005] [--sigma 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _results import save

from servonav.camera import Camera
from servonav.features import normalize, smooth
from servonav.geometry import nadir
from servonav.scene import PlanarScene
from servonav.synth import aerial_texture
from servonav.worlds.world import World

COSTS = ("SSD", "GSSD", "ZNSSD", "GZNSSD")
ILLUMINATION = {"gain": 1.3, "offset": -20.0, "gamma": 0.8}


def prepared(name: str, img: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    """The image a cost compares: Gaussian-filtered for the G* costs (NaN off-mask kept)."""
    if name.startswith("G"):
        img, _ = smooth(img, mask, sigma)
    return img


def cost(name: str, a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Per-pixel cost between prepared images ``a``, ``b`` over ``mask`` (ZN over that mask)."""
    m = mask.reshape(-1)
    x, y = a.reshape(-1), b.reshape(-1)
    if "ZN" in name:
        x, _, _ = normalize(x, m)
        y, _, _ = normalize(y, m)
    d = (x - y)[m].astype(np.float64)
    return float(np.dot(d, d) / max(m.sum(), 1))


def basin_width(offsets: np.ndarray, values: np.ndarray) -> tuple[float, float]:
    """Width (m) of the monotone basin around the minimum, and the offset (m) of the minimum."""
    i0 = int(np.argmin(values))
    lo = i0
    while lo > 0 and values[lo - 1] > values[lo]:
        lo -= 1
    hi = i0
    while hi < len(values) - 1 and values[hi + 1] > values[hi]:
        hi += 1
    return float(offsets[hi] - offsets[lo]), float(offsets[i0])


def convex_width(offsets: np.ndarray, values: np.ndarray) -> float:
    """Width (m) of the contiguous region around the minimum where the curve is convex (second
    difference >= 0): the part a Gauss-Newton step sees as a bowl."""
    i0 = int(np.argmin(values))
    d2 = np.full(len(values), -np.inf)
    d2[1:-1] = values[:-2] - 2 * values[1:-1] + values[2:]
    lo = hi = i0
    while lo - 1 > 0 and d2[lo - 1] >= 0:
        lo -= 1
    while hi + 1 < len(values) - 1 and d2[hi + 1] >= 0:
        hi += 1
    return float(offsets[hi] - offsets[lo])


def half_height_width(offsets: np.ndarray, values: np.ndarray) -> float:
    """Width (m) of the region around the minimum where the cost stays below half-way between its
    minimum and its maximum."""
    i0 = int(np.argmin(values))
    level = values[i0] + 0.5 * (values.max() - values[i0])
    lo = hi = i0
    while lo > 0 and values[lo - 1] < level:
        lo -= 1
    while hi < len(values) - 1 and values[hi + 1] < level:
        hi += 1
    return float(offsets[hi] - offsets[lo])


def profiles(scene, camera, altitude, offsets, sigma, illumination):
    """``{(axis, lit): {cost: values}}`` for axis in x, y and lit in (False, True)."""
    desired = nadir(0.0, 0.0, altitude)
    model = World(scene, camera)
    lit_world = World(scene, camera, **illumination)
    d_img, d_mask = model.view(desired)
    out = {}
    for axis in ("x", "y"):
        for lit in (False, True):
            world = lit_world if lit else model
            curves = {c: [] for c in COSTS}
            for off in offsets:
                wMc = nadir(off if axis == "x" else 0.0, off if axis == "y" else 0.0, altitude)
                img, mask = world.view(wMc)
                both = mask & d_mask
                for c in COSTS:
                    curves[c].append(cost(c, prepared(c, img, mask, sigma), prepared(c, d_img, d_mask, sigma),
                                          both))
            out[(axis, lit)] = {c: np.asarray(v) for c, v in curves.items()}
    return out


def plot(path: Path, offsets, prof, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5), sharex=True)
    for col, c in enumerate(COSTS):
        for row, lit in enumerate((False, True)):
            ax = axes[row, col]
            for axis, style in (("x", "-"), ("y", "--")):
                v = prof[(axis, lit)][c]
                ax.plot(offsets * 1e3, v, style, label=f"along {axis}")
            ax.set_title(f"{c}{' (illumination change)' if lit else ''}", fontsize=9)
            ax.grid(alpha=0.3)
            if row == 1:
                ax.set_xlabel("offset from the desired pose (mm)")
            if col == 0:
                ax.set_ylabel("per-pixel cost")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_out/costs")
    ap.add_argument("--range", type=float, default=0.3, help="half range of the translations (m)")
    ap.add_argument("--step", type=float, default=0.0025, help="sampling step (m)")
    ap.add_argument("--sigma", type=float, default=2.0, help="Gaussian sigma of GSSD/GZNSSD (px)")
    ap.add_argument("--altitude", type=float, default=0.9)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scene = PlanarScene(aerial_texture(2048, 2048, seed=7), (4.0, 4.0))
    camera = Camera(320, 240, 200.0, 200.0)
    offsets = np.round(np.arange(-args.range, args.range + 1e-9, args.step), 6)
    t0 = time.perf_counter()
    prof = profiles(scene, camera, args.altitude, offsets, args.sigma, ILLUMINATION)
    secs = time.perf_counter() - t0
    fw, fh = camera.ground_footprint(args.altitude)
    print(f"cost study (fig. 3.2): 4 m print, {camera.width}x{camera.height} camera at {args.altitude} m "
          f"(footprint {fw:.2f} x {fh:.2f} m), offsets ±{args.range * 1e3:.0f} mm every "
          f"{args.step * 1e3:.1f} mm, Gaussian σ = {args.sigma} px, illumination {ILLUMINATION}")
    print(f"{len(offsets) * 4} images, {secs:.2f} s")
    print()
    hdr = f"{'cost':8s} {'illum.':6s} {'axis':4s} {'monotone mm':>12s} {'convex mm':>10s} " \
          f"{'half-height mm':>15s} {'argmin mm':>10s} {'min C / max C':>14s}"
    print(hdr)
    print("-" * len(hdr))
    rows = []
    for c in COSTS:
        for lit in (False, True):
            for axis in ("x", "y"):
                v = prof[(axis, lit)][c]
                width, at = basin_width(offsets, v)
                cw, hw = convex_width(offsets, v), half_height_width(offsets, v)
                rows.append({"cost": c, "illumination_change": lit, "axis": axis, "monotone_m": width,
                             "convex_m": cw, "half_height_m": hw, "argmin_m": at,
                             "min_over_max": float(v.min() / v.max())})
                print(f"{c:8s} {'yes' if lit else 'no':6s} {axis:4s} {width * 1e3:12.0f} {cw * 1e3:10.0f} "
                      f"{hw * 1e3:15.0f} {at * 1e3:10.0f} {v.min() / v.max():14.3f}")
    plot(out / "costs_fig3_2.png", offsets, prof,
         f"Cost shapes around the desired pose (σ = {args.sigma} px; bottom row: gain 1.3, offset −20, "
         "gamma 0.8)")
    print()
    print(f"wrote {out / 'costs_fig3_2.png'}")

    def pick(c, lit, key):
        return next(r[key] for r in rows if r["cost"] == c and r["illumination_change"] == lit
                    and r["axis"] == "x")

    summary = ("convex basin along x (mm): " + ", ".join(f"{c} {pick(c, False, 'convex_m') * 1e3:.0f}"
                                                        for c in COSTS)
               + "; min C / max C under the light change: "
               + ", ".join(f"{c} {pick(c, True, 'min_over_max'):.3f}" for c in COSTS)
               + f" ({camera.width}×{camera.height}, translations only)")
    save("bench_costs", rows, summary=summary,
         what="thesis fig. 3.2: SSD, GSSD, ZNSSD, GZNSSD around a pose, with and without a light change",
         meta={"image": f"{camera.width}x{camera.height}", "altitude_m": args.altitude,
               "sigma_px": args.sigma, "illumination": ILLUMINATION})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
