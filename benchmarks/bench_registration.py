"""The registrations' cost: the masked correlation search (bootstrap, final registration, lost and
arrival checks) and the 4-DoF bootstrap's yaw-and-scale hypotheses, in single precision (the default,
``registration.SPECTRA_DTYPE``) beside double precision, in the same process, with what the change
does to the results.

Images: the shipped demo texture (demo.png) as the reference, a view of its newer survey
(demo_newer.png) moved by (17, -11) px and, for the 4-DoF search, turned by 4° and scaled by 1.05, at
160 x 120 and 320 x 240; features MIND (8 channels), ZN and CFOG (9 channels). Per row: median
milliseconds over ``--repeat`` calls, the ratio single / double, and the largest differences of
the peak-to-sidelobe ratio and of the shift between the two precisions.

    python benchmarks/bench_registration.py [--repeat 15]
"""

from __future__ import annotations

import argparse
import statistics
import time
from functools import partial
from importlib.resources import files

import cv2
import numpy as np
from _results import save

from servonav import registration
from servonav.features import FeatureSpec

FEATURES = (FeatureSpec("mind", 1.0), FeatureSpec("zn"), FeatureSpec("cfog", 1.0))
SHIFT = (17, -11)  # px (du, dv) of the moving view
YAW_DEG, SCALE = 4.0, 1.05


def views(width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference (the model), the world view shifted by SHIFT, and the same turned and scaled."""
    data = files("servonav") / "data"
    model = cv2.imread(str(data / "demo.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    world = cv2.imread(str(data / "demo_newer.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    model = cv2.resize(model, (2 * width, 2 * height), interpolation=cv2.INTER_AREA)
    world = cv2.resize(world, (2 * width, 2 * height), interpolation=cv2.INTER_AREA)
    x0, y0 = width // 2, height // 2
    ref = model[y0:y0 + height, x0:x0 + width].copy()
    du, dv = SHIFT
    moved = world[y0 - dv:y0 - dv + height, x0 - du:x0 - du + width].copy()
    M = cv2.getRotationMatrix2D((width / 2, height / 2), YAW_DEG, SCALE)
    turned = cv2.warpAffine(moved, M, (width, height), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    return ref, moved, turned


def timed(fn, repeat: int) -> tuple[float, object]:
    out, ts = None, []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    rows = []
    print("| search | image | double (ms) | single (ms) | single / double | max Δpsr | max Δshift (px) |")
    print("|---|---|---|---|---|---|---|")
    for w, h in ((160, 120), (320, 240)):
        ref, moved, turned = views(w, h)
        jobs = [(f"translation, {s.kind}", partial(registration.feature_search, ref, moved, s))
                for s in FEATURES]
        jobs.append(("4-DoF bootstrap (yaw, scale), mind", partial(
            registration.similarity_registration, ref, turned, (w / 2, h / 2), True, FEATURES[0])))
        for name, fn in jobs:
            out = {dtype: timed(partial(fn, dtype=dtype), args.repeat) for dtype in (np.float64, np.float32)}
            (t64, r64), (t32, r32) = out[np.float64], out[np.float32]
            dpsr = abs(r32.psr - r64.psr)
            dshift = float(np.max(np.abs(np.subtract(r32.shift, r64.shift))))
            rows.append({"search": name, "image": f"{w}x{h}", "double_ms": t64, "single_ms": t32,
                         "ratio": t32 / t64, "psr_diff": dpsr, "shift_diff_px": dshift,
                         "shift_px": list(r32.shift), "psr": r32.psr})
            print(f"| {name} | {w}x{h} | {t64:.1f} | {t32:.1f} | {t32 / t64:.2f} | {dpsr:.1e} | "
                  f"{dshift:.1e} |", flush=True)
    parts = [f"{r['search']} {r['image']}: {r['single_ms']:.1f} ms ({r['ratio']:.2f}x double)" for r in rows]
    worst = max(r["psr_diff"] for r in rows), max(r["shift_diff_px"] for r in rows)
    save("bench_registration", rows,
         summary="; ".join(parts) + f"; single against double: psr within {worst[0]:.0e}, shift within "
         f"{worst[1]:.0e} px (median of {args.repeat}, 1 thread)",
         what="the registrations' masked correlation search and 4-DoF yaw-and-scale search, single "
         "beside double precision in one process, and what single precision changes",
         meta={"repeat": args.repeat, "shift_px": SHIFT, "yaw_deg": YAW_DEG, "scale": SCALE})


if __name__ == "__main__":
    main()
