"""Across seasons: memories that learn from every flight (servonav.experiences) against a memory that
never does, on the NAIP series (the same 4.7 x 3.6 km of North Dakota prairie in ten summers, 2009-2020).

(a) PNS. One mission that names only map (the 2009 tile), world (the year's tile, sensor noise 2,
    seed 1), camera (160 x 120, f = 75 px: 6.7 m per ground pixel at 500 m), ``dof = 2`` and two
    goals 1.4 km apart east-west across the tile's centre at 500 m (bench_defaults' user mission): no
    threshold, the field profile derives them. Planned once on 2009 (``pns.plan_mission``), then
    every later year flown in order twice: with the 2009 memory alone, and in the *learning chain*,
    where year Y flies the memory learned from the chain's flight of the year before
    (``navigate_mission(..., learn=True)`` then ``experiences.learned`` with the mission's
    ``[memory] experiences`` limit, what ``servonav navigate --learn`` writes; 2010 flies the 2009
    memory, and a flight that does not complete its memory hands on the memory it flew).
(b) PT&R. Taught (``ptr_root.teach_mission``) on the 2009 tile along a 400 m east-west line at 250 m
    (a mission naming only map, world, camera, dof and goals; the default kinematic robot), repeated
    as round trips (``repeat_mission(..., round_trip=True)``) in every later year, with the taught
    memory alone and in a learning chain as in (a) (``RepeatResult.views()``).
(c) What learning costs: each memory's size on disk, and navigation seconds per element with and
    without experiences (the learned memory's element servoes on the image, model or experience,
    whose MIND registration on the current view peaks highest: one registration per candidate).

Per flight: reached (the field profile's 2 ground pixels), final error in m and in ground pixels
(altitude / fx), iterations, lost alarms (recoveries + lost-check overrides; whether it ended lost),
the elements that servoed on an experience, the experiences kept. Every input memory is saved to a
folder, loaded from it, flown, and its files compared byte for byte before and after the flight (and
the flown memory saved again and compared): ``identical``.

    python benchmarks/bench_seasons.py [--years 2010,2015,2020] [--skip-ptr]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from _results import save

from servonav import experiences
from servonav.memory import SensoryMemory
from servonav.mission import load_mission
from servonav.pns import navigate_mission, plan_mission
from servonav.ptr_root import repeat_mission, teach_mission

NAIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "naip"
WIDTH, HEIGHT, FX, DOF, NOISE, SEED = 160, 120, 75.0, 2, 2.0, 1
PNS_ALTITUDE, PNS_APART = 500.0, 1400.0  # m: bench_defaults' user mission
# m: of 8 lines probed (150-250 m up, 200-400 m long, taught on 2009 or 2010), the one a repeat completes
PTR_ALTITUDE, PTR_APART = 250.0, 400.0


def tiles() -> dict[str, Path]:
    """Year -> the NAIP tile of that summer (empty without ../shared/data/naip)."""
    if not NAIP.is_dir():
        return {}
    return {t.stem.split("_")[-1][:4]: t for t in sorted(NAIP.glob("m_4709963_se_14_1_*.tif"))}


def centre(tif: Path) -> tuple[float, float]:
    import rasterio

    with rasterio.open(tif) as ds:
        b = ds.bounds
    return 0.5 * (b.left + b.right), 0.5 * (b.bottom + b.top)


def mission_file(tmp: Path, name: str, model: Path, world: Path, altitude: float, apart: float) -> Path:
    """A mission that names only map, world, camera, dof and two goals ``apart`` metres east-west
    across the map's centre at ``altitude``."""
    e, n = centre(model)
    text = (f'[scene]\ntexture = "{model}"\n[world]\ntexture = "{world}"\nnoise_std = {NOISE}\n'
            f"seed = {SEED}\n[camera]\nwidth = {WIDTH}\nheight = {HEIGHT}\nfx = {FX}\n[servo]\ndof = {DOF}\n")
    text += "".join(f"[[goals]]\neasting = {e + dx!r}\nnorthing = {n!r}\naltitude_m = {altitude}\n"
                    for dx in (-apart / 2, apart / 2))
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return p


def folder_bytes(path: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(path.iterdir())}


def disk_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.iterdir())


class Held:
    """A memory as a user holds it: saved to a folder, flown from a copy loaded from there; ``check``
    after the flight: the folder's files and the flown memory saved again are byte-identical to
    what was saved before."""

    def __init__(self, memory: SensoryMemory, tmp: Path, name: str):
        self.path = memory.save(tmp / name)
        self.before = folder_bytes(self.path)
        self.bytes = disk_bytes(self.path)
        self.memory = SensoryMemory.load(self.path)
        self.tmp, self.name = tmp, name

    def check(self) -> bool:
        again = self.memory.save(self.tmp / f"{self.name}.after")
        return folder_bytes(self.path) == self.before and folder_bytes(again) == self.before


def n_experiences(memory: SensoryMemory) -> int:
    return sum(len(xs) for xs in (memory.experiences or []))


def on_experience(choices: list[dict]) -> int:
    """How many elements servoed on an experience (their last choice)."""
    last = {c["element"]: c["source"] for c in choices}
    return sum(s == "experience" for s in last.values())


def learn_from(row: dict, held: Held, mission, chain: SensoryMemory, views: dict, completed: bool,
               outcome: str, year: str, world: Path, out: Path) -> SensoryMemory:
    """What ``--learn`` writes after the chain's flight of ``year`` (``apps.learn_into``): the learned
    memory, or ``chain`` where the flight did not complete its memory; ``row`` gets the figures."""
    t0 = time.perf_counter()
    new, report = experiences.learned(held.memory, views, completed, outcome,
                                      experiences.provenance(year, world.name, year),
                                      mission.raw.memory.experiences)
    chain = chain if new is None else new
    row |= {"learn_s": time.perf_counter() - t0, "kept": report["kept"], "learn_reason": report["reason"],
            "experiences_out": n_experiences(chain), "learned_bytes": disk_bytes(chain.save(out))}
    return chain


def pns_part(tmp: Path, years: dict[str, Path], model: Path) -> list[dict]:
    """(a): one row per year and variant, plus the plan's row."""
    first = next(iter(years.values()))
    t0 = time.perf_counter()
    plan_file = mission_file(tmp, "pns_plan", model, first, PNS_ALTITUDE, PNS_APART)
    plan, planned = plan_mission(load_mission(plan_file))
    plan_s = time.perf_counter() - t0
    rows = [{"part": "pns", "year": "2009", "variant": "plan", "memory": len(planned or []),
             "planning_s": plan_s, "workers": plan.workers, "d_min_m": plan.d_min,
             "reason": plan.reason if planned is None else ""}]
    if planned is None:
        print(f"PNS: planning failed: {plan.reason}")
        return rows
    size0 = disk_bytes(planned.save(tmp / "pns_planned"))
    rows[0]["memory_bytes"] = size0
    print(f"\nPNS: memory of {len(planned)} images planned on 2009 in {plan_s:.1f} s ({plan.workers} "
          f"workers), {size0} bytes\n")
    print("| year | memory | reached | final error | iterations | lost alarms (ended lost) | "
          "on an experience | experiences kept / held | s per element | input identical |\n"
          "|---|---|---|---|---|---|---|---|---|---|")
    chain = planned
    for year, world in years.items():
        m = load_mission(mission_file(tmp, f"pns_{year}", model, world, PNS_ALTITUDE, PNS_APART))
        g = PNS_ALTITUDE / FX
        for variant, memory in (("2009 memory", planned), ("learned", chain)):
            held = Held(memory, tmp, f"pns_{year}_{variant.replace(' ', '_')}")
            learn = variant == "learned"
            res, out = navigate_mission(m, held.memory, learn=learn)
            identical = held.check()
            row = {"part": "pns", "year": year, "variant": variant, "memory": len(memory),
                   "experiences_in": n_experiences(memory), "memory_bytes": held.bytes,
                   "reached": bool(out["reached_goal"]), "completed": bool(res.completed),
                   "outcome": res.outcome.value, "final_error_m": res.final_position_error,
                   "final_error_px": res.final_position_error / g, "ground_px_m": g,
                   "goal_tolerance_m": out["goal_tolerance_m"], "iterations": res.iterations,
                   "lost_alarms": len(res.recoveries) + len(res.lost_overrides),
                   "ended_lost": res.outcome.value == "lost",
                   "on_experience": on_experience(res.experience_choices),
                   "navigation_s": res.seconds, "s_per_element": res.seconds / len(memory),
                   "identical": identical, "reason": res.reason}
            if learn:
                chain = learn_from(row, held, m, chain, res.views, res.completed, res.outcome.value,
                                   year, world, tmp / f"pns_{year}_out")
            rows.append(row)
            kept = f"{row['kept']} / {row['experiences_out']}" if learn else "—"
            print(f"| {year} | {variant} | {'yes' if row['reached'] else 'no'} | "
                  f"{row['final_error_m']:.2f} m ({row['final_error_px']:.2f} px) | {row['iterations']} | "
                  f"{row['lost_alarms']} ({'yes' if row['ended_lost'] else 'no'}) | "
                  f"{row['on_experience']}/{len(memory)} | {kept} | {row['s_per_element']:.3f} | "
                  f"{'yes' if identical else 'NO'} |", flush=True)
    return rows


def ptr_part(tmp: Path, years: dict[str, Path], model: Path) -> list[dict]:
    """(b): one row per year and variant, plus the teach's row."""
    first = next(iter(years.values()))
    t0 = time.perf_counter()
    taught, tj = teach_mission(load_mission(mission_file(tmp, "ptr_teach", model, first, PTR_ALTITUDE,
                                                         PTR_APART)))
    teach_s = time.perf_counter() - t0
    memory0 = taught.memory
    size0 = disk_bytes(memory0.save(tmp / "ptr_taught"))
    rows = [{"part": "ptr", "year": "2009", "variant": "teach", "memory": len(memory0),
             "teach_s": teach_s, "memory_bytes": size0}]
    print(f"\nPT&R: {len(memory0)} images taught on 2009 along {PTR_APART:.0f} m at {PTR_ALTITUDE:.0f} m in "
          f"{teach_s:.1f} s, {size0} bytes; round trips, the default kinematic robot\n")
    print("| year | memory | both legs reached | leg 1 error | leg 2 error | iterations | "
          "lost alarms (ended lost) | on an experience | experiences kept / held | s per element | "
          "input identical |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")
    chain = memory0
    g = PTR_ALTITUDE / FX
    for year, world in years.items():
        m = load_mission(mission_file(tmp, f"ptr_{year}", model, world, PTR_ALTITUDE, PTR_APART))
        for variant, memory in (("taught memory", memory0), ("learned", chain)):
            held = Held(memory, tmp, f"ptr_{year}_{variant.replace(' ', '_')}")
            learn = variant == "learned"
            res, out = repeat_mission(m, held.memory, round_trip=True, learn=learn)
            identical = held.check()
            legs = out["legs"]
            errs = [leg["final_position_error_m"] for leg in legs] + [None] * (2 - len(legs))
            row = {"part": "ptr", "year": year, "variant": variant, "memory": len(memory),
                   "experiences_in": n_experiences(memory), "memory_bytes": held.bytes,
                   "reached": bool(res.reached_goal), "completed": bool(res.completed),
                   "legs_reached": [bool(leg["reached_goal"]) for leg in legs],
                   "leg_errors_m": errs, "ground_px_m": g,
                   "iterations": int(out["iterations"]),
                   "lost_alarms": sum(len(leg.recoveries) + len(leg.lost_overrides) for leg in res.legs),
                   "ended_lost": any(leg.outcome.value == "lost" for leg in res.legs),
                   "on_experience": sum(on_experience(leg.experience_choices) for leg in res.legs),
                   "navigation_s": float(out["seconds"]),
                   "s_per_element": float(out["seconds"]) / (len(memory) * max(1, len(legs))),
                   "identical": identical, "reason": out["reason"]}
            if learn:
                outcome = res.legs[-1].outcome.value if res.legs else "not started"
                chain = learn_from(row, held, m, chain, res.views(), res.completed, outcome, year, world,
                                   tmp / f"ptr_{year}_out")
            rows.append(row)
            e = ["—" if x is None else f"{x:.2f} m" for x in errs]
            kept = f"{row['kept']} / {row['experiences_out']}" if learn else "—"
            print(f"| {year} | {variant} | {'yes' if row['reached'] else 'no'} | {e[0]} | {e[1]} | "
                  f"{row['iterations']} | {row['lost_alarms']} ({'yes' if row['ended_lost'] else 'no'}) | "
                  f"{row['on_experience']} | {kept} | {row['s_per_element']:.3f} | "
                  f"{'yes' if identical else 'NO'} |", flush=True)
    return rows


def cost_rows(rows: list[dict]) -> list[dict]:
    """(c): per part and year, the memory flown in the learning chain against the planned/taught one:
    bytes on disk, experiences, seconds per element."""
    out = []
    print("\n| part | year | planned / taught memory bytes | learned memory flown: bytes (experiences) | "
          "s per element: without / with experiences | learning s |\n|---|---|---|---|---|---|")
    for part in ("pns", "ptr"):
        for r in rows:
            if r["part"] != part or r["variant"] != "learned":
                continue
            base = next(b for b in rows if b["part"] == part and b["year"] == r["year"] and b is not r
                        and b["variant"] in ("2009 memory", "taught memory"))
            c = {"part": "cost", "of": part, "year": r["year"], "planned_bytes": base["memory_bytes"],
                 "learned_bytes": r["memory_bytes"], "experiences": r["experiences_in"],
                 "s_per_element_without": base["s_per_element"], "s_per_element_with": r["s_per_element"],
                 "learn_s": r["learn_s"]}
            out.append(c)
            print(f"| {part} | {r['year']} | {c['planned_bytes']} | {c['learned_bytes']} "
                  f"({c['experiences']}) | {c['s_per_element_without']:.3f} / "
                  f"{c['s_per_element_with']:.3f} | {c['learn_s']:.2f} |")
    return out


def summary(rows: list[dict], workers: int) -> str:
    parts = []
    pns = [r for r in rows if r["part"] == "pns" and r["variant"] in ("2009 memory", "learned")]
    if pns:
        for v in ("learned", "2009 memory"):
            rs = [r for r in pns if r["variant"] == v]
            worst = max(rs, key=lambda r: r["final_error_px"])
            parts.append(f"PNS NAIP chain, {v}: {sum(r['final_error_px'] <= 2.0 for r in rs)}/{len(rs)} "
                         f"years' last goal within 2 ground px (worst {worst['final_error_px']:.2f} px, "
                         f"{worst['final_error_m']:.2f} m, in {worst['year']}), "
                         f"{sum(r['iterations'] for r in rs)} iterations, "
                         f"{sum(r['lost_alarms'] for r in rs)} lost alarms")
        last = max(r["year"] for r in pns)
        a = next(r for r in pns if r["year"] == last and r["variant"] == "learned")
        b = next(r for r in pns if r["year"] == last and r["variant"] == "2009 memory")
        parts.append(f"{last} on the learned memory {a['iterations']} iterations against {b['iterations']} "
                     f"on the 2009 memory ({a['on_experience']}/{a['memory']} elements on an experience)")
    ptr = [r for r in rows if r["part"] == "ptr" and r["variant"] in ("taught memory", "learned")]
    if ptr:
        taught = next(r for r in rows if r["part"] == "ptr" and r["variant"] == "teach")
        for v in ("learned", "taught memory"):
            rs = [r for r in ptr if r["variant"] == v]
            parts.append(f"PT&R {taught['memory']} images taught on 2009 ({PTR_APART:.0f} m at "
                         f"{PTR_ALTITUDE:.0f} m), round trips, {v}: "
                         f"{sum(r['reached'] for r in rs)}/{len(rs)} years both legs reached, "
                         f"{sum(r['ended_lost'] for r in rs)} ended lost"
                         + (f", {sum(r['kept'] for r in rs)} experiences learned" if v == "learned" else ""))
    fl = [r for r in rows if r["part"] in ("pns", "ptr") and "identical" in r]
    parts.append(f"input memories byte-identical after {sum(r['identical'] for r in fl)}/{len(fl)} flights")
    cost = [r for r in rows if r["part"] == "cost" and r["of"] == "pns"]
    if cost:
        big = max(cost, key=lambda r: r["learned_bytes"])
        wo = sum(r["s_per_element_without"] for r in cost) / len(cost)
        wi = sum(r["s_per_element_with"] for r in cost) / len(cost)
        parts.append(f"PNS memory {big['planned_bytes'] / 1024:.0f} KiB planned, up to "
                     f"{big['learned_bytes'] / 1024:.0f} KiB learned ({big['experiences']} experiences), "
                     f"{wo:.2f} s per element without experiences, {wi:.2f} s with")
    return "; ".join(parts) + f" ({WIDTH}×{HEIGHT}, {DOF} DoF, {workers} workers, {os.cpu_count()} CPUs)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--years", default="", help="comma-separated later years (default: all)")
    ap.add_argument("--skip-ptr", action="store_true", help="part (a) and (c) only")
    args = ap.parse_args()
    found = tiles()
    model = found.pop("2009", None)
    if model is None or not found:
        print(f"skipped: no NAIP series at {NAIP}")
        return
    years = {y: p for y, p in found.items() if not args.years or y in args.years.split(",")}
    tmp = Path(tempfile.mkdtemp(prefix="servonav-seasons-"))
    t_all = time.perf_counter()
    rows = pns_part(tmp, years, model)
    if not args.skip_ptr:
        rows += ptr_part(tmp, years, model)
    rows += cost_rows(rows)
    workers = rows[0].get("workers", 1)
    line = summary(rows, workers)
    print(f"\n{line}\ntotal {time.perf_counter() - t_all:.0f} s")
    save("bench_seasons", rows, summary=line,
         what="memories that learn across seasons: NAIP 2009 plan (PNS) and teach (PT&R) flown in every "
              "later summer with the first memory alone and with the memory learned from the year before",
         meta={"image": [WIDTH, HEIGHT], "fx": FX, "dof": DOF, "workers": workers, "noise_std": NOISE,
               "pns_altitude_m": PNS_ALTITUDE, "pns_apart_m": PNS_APART, "ptr_altitude_m": PTR_ALTITUDE,
               "ptr_apart_m": PTR_APART, "years": list(years), "seconds": time.perf_counter() - t_all,
               "partial": bool(args.years) or args.skip_ptr})


if __name__ == "__main__":
    main()
