"""Regenerate the README's headline results from ``benchmarks/results/*.json``.

    python benchmarks/readme.py          # rewrite the table in README.md
    python benchmarks/readme.py --check  # exit 1 if README.md is not what the files say

The tables sit between the ``<!-- results:begin -->`` and ``<!-- results:end -->`` markers: a few headline
questions, methods as rows and figures as columns, each computed from its benchmark's rows and stating the
machine, date and revision they came from. Every benchmark has its own page on the documentation site
(``docs/gen_results.py``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from _results import round_ratios

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
README = ROOT / "README.md"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
ORDER = ["bench_servo", "bench_table61", "bench_planning", "bench_scale", "bench_missions",
         "bench_defaults", "bench_crossdate", "bench_appearance", "bench_outdated", "bench_switching",
         "bench_features", "bench_costs", "bench_registration", "bench_ptr", "bench_altimeter",
         "bench_mujoco", "bench_stress"]


def load_results(folder: Path = RESULTS) -> list[dict]:
    docs = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
    rank = {n: i for i, n in enumerate(ORDER)}
    return sorted(docs, key=lambda d: (rank.get(d["name"], len(ORDER)), d["name"]))


def _where(doc: dict) -> str:
    m = doc.get("machine", {})
    cpus = m.get("cpus")
    gpu = m.get("gpu")
    return (f"{cpus} CPUs{', ' + gpu if gpu else ', no GPU'}, {doc.get('date', '?')[:10]}, "
            f"rev {doc.get('git_revision', '?')}")


def _median(values) -> float | None:
    values = sorted(v for v in values if v is not None)
    return values[len(values) // 2] if values else None


FIELD_KEYS = "bootstrap + pyramid MIND + final registration, domain_ratio 0.5"
CROSSDATE = [("ZN (the thesis' feature)", "ZN", "ZN"), ("GZN", "GZN", "GZN"),
             ("pyramid MIND", "pyramid MIND", "pyramid MIND"),
             ("+ bootstrap", "bootstrap + pyramid MIND", "bootstrap + pyramid MIND"),
             ("+ final registration (CFOG)", "bootstrap + pyramid MIND + final registration",
              "bootstrap + pyramid MIND + final registration"),
             ("+ domain_ratio 0.5 = the field profile", "bootstrap + pyramid MIND + final registration",
              FIELD_KEYS),
             ("field profile, 4 DoF", None, FIELD_KEYS + ", 4 DoF"),
             ("field profile, 6 DoF", None, FIELD_KEYS + ", 6 DoF")]


def crossdate_table(doc: dict) -> list[str]:
    """Methods as rows: single tasks from a quarter view off, planned missions within 2 ground px."""
    rows = doc["rows"]
    meta = doc.get("meta", {})
    w, h = meta.get("image", ["?", "?"])
    out = [f"**A model from another date** (`bench_crossdate`: NAIP 2009 model, each later summer its "
           f"world; {w}×{h} px at {meta.get('altitude_m', '?')} m, 2 DoF unless stated, "
           f"{meta.get('workers', '?')} worker):", "",
           "| method | single tasks within 2 ground px (start 1/4 view off) | missions reached within 2 "
           "ground px | median final error | lost |", "|---|---|---|---|---|"]
    for label, single, mission in CROSSDATE:
        s = [r["success"] for r in rows if r.get("part") == "single" and r["method"] == single
             and r.get("offset_fraction") == 0.25]
        ms = [r for r in rows if r.get("part") == "mission" and r["method"] == mission]
        if not ms:
            continue
        err = _median(r["final_error_m"] for r in ms)
        out.append(f"| {label} | {f'{100 * sum(s) / len(s):.0f} %' if s else 'n/a'} | "
                   f"{sum(bool(r['reached_2px']) for r in ms)}/{len(ms)} | "
                   f"{'n/a' if err is None else f'{err:.1f} m'} | {sum(bool(r['lost']) for r in ms)} |")
    return out


def _short(text: str, n: int = 70) -> str:
    return text if len(text) <= n else text[:n].rsplit(" ", 1)[0] + " …"


def defaults_table(doc: dict) -> list[str]:
    """The two profiles on the thesis-scale missions and on a mission that names no threshold."""
    rows = doc["rows"]
    user = next((r["mission"] for r in rows if str(r.get("mission", "")).startswith("NAIP user")), None)
    out = ["**Which defaults** (`bench_defaults`: the seven thesis-scale missions at 160×120 and the "
           "320×240 demo, 2 DoF unless stated, 2 workers; the NAIP mission at 160×120 names only map, "
           "camera, DoF and goals; the 4 + 6 DoF planning is the median of the profiles' interleaved "
           "rounds):", "",
           "| profile | missions and demo reached | memory images | planning + navigation | "
           "4 + 6 DoF planning | NAIP user mission | demo final error |", "|---|---|---|---|---|---|---|"]
    base = high0 = None
    for variant in ("thesis", "field"):
        rs = [r for r in rows if r.get("variant") == variant and r.get("segment") is None
              and r.get("mission") not in ("domains", user)]
        dom = [r for r in rows if r.get("variant") == variant and r.get("mission") == "domains"]
        if not rs:
            continue
        secs = sum(r["planning_s"] + r.get("navigation_s", 0.0) for r in rs + dom)
        base = base or secs
        inter = [r for r in rows if r.get("variant") == "planning, interleaved" and r["profile"] == variant]
        # the two profiles planned in turn, the median of the rounds (bench_defaults.interleaved_rows)
        high = sum(r["planning_s"] for r in (inter or [r for r in rs if r.get("dof", 2) > 2]))
        high0 = high0 or high
        u = next((r for r in rows if r.get("variant") == variant and r.get("mission") == user), None)
        demo = next((r for r in rows if r.get("variant") == variant and r.get("mission") == "demo"), None)
        naip = ("n/a" if u is None else f"reached, {u['final_error_m']:.2f} m" if u["reached"]
                else "not reached: " + _short(u["reason"]))
        dem = "n/a" if demo is None else f"{demo['final_error_m'] * 1e3:.3g} mm"
        spread = ""
        if inter and variant != "thesis":  # each round's own ratio
            per = round_ratios([r for r in rows if r.get("variant") == "planning, interleaved"], variant)
            spread = f"; {min(per):.2f}x to {max(per):.2f}x round by round"
        out.append(f"| {variant} | {sum(bool(r['reached']) for r in rs)}/{len(rs)} | "
                   f"{sum(r['memory'] for r in rs)} | {secs:.0f} s ({secs / base:.2f}x) | "
                   f"{high:.1f} s ({high / high0:.2f}x{spread}) | {naip} | {dem} |")
    return out


def thesis_table(doc: dict) -> list[str]:
    """bench_planning's first mission beside the thesis' figures, each side's image, DoF and workers."""
    thesis = doc.get("meta", {}).get("thesis")
    ours = doc["rows"][0] if doc["rows"] else None
    if not thesis or not ours:
        return []
    return ["**Against the thesis** (`bench_planning`: a 500 m mission at 150 m over a 4 × 3 km aerial "
            "texture, kinggraph-2):", "",
            "| who | image | DoF | workers | lattice nodes | memory images | planning time |",
            "|---|---|---|---|---|---|---|",
            f"| thesis | {thesis['image'].replace('x', '×')} | {thesis['dof']} | {thesis['workers']} | "
            f"{thesis['nodes']} | {thesis['memory']} | {thesis['planning_s']:.1f} s |",
            f"| servonav | {ours['image'].replace('x', '×')} | {ours['dof']} | {ours['workers']} | "
            f"{ours['nodes']} | {ours['memory']} | {ours['planning_s']:.1f} s |"]


def rate_table(doc: dict) -> list[str]:
    """bench_servo --profiles: the field servo against plain ZN per iteration and to converge."""
    rows = doc["rows"]
    zn = {r["image"]: r for r in rows if r.get("profile") == "zn"}
    field = [r for r in rows if r.get("profile") == "field" and r["image"] in zn]
    if not field:
        return []
    out = ["**At camera rate** (`bench_servo --profiles`: ViSP's Klimt scene, 6 DoF, one worker, one "
           "start 5 cm and 2.9° off; the field servo's whole task counts its final registration, whose "
           "desired image's half is made with the target, as the navigation does; in brackets, that half "
           "made at the end):", "",
           "| image | servo | finest level | iterations | ms per iteration (vs ZN) | finest-level "
           "iteration vs ZN | whole task vs ZN | frames/s |", "|---|---|---|---|---|---|---|---|"]
    for r in [r for k in zn for r in (zn[k], *(f for f in field if f["image"] == k))]:
        z = zn[r["image"]]
        ratio = "" if r is z else f" ({r['per_iteration_vs_zn']:.2f}x)"
        fin = "1x" if r is z else f"{r['finest_iteration_vs_zn']:.2f}x"
        task = "1x" if r is z else f"{r['task_vs_zn']:.2f}x" + (
            f" ({r['task_unprepared_vs_zn']:.2f}x)" if "task_unprepared_vs_zn" in r else "")
        out.append(f"| {r['image'].replace('x', '×')} | {r['who']} | {r['finest_px']} px | "
                   f"{r['iterations']} | "
                   f"{r['ms_per_iteration']:.2f}{ratio} | {fin} | {task} | {r['frames_per_s']:.0f} |")
    return out


# the README's headline tables: results file -> its table
HEADLINES = {"bench_defaults": defaults_table, "bench_crossdate": crossdate_table,
             "bench_planning": thesis_table, "bench_servo_profiles": rate_table}


def table(docs: list[dict]) -> str:
    by = {d["name"]: d for d in docs}
    lines = [BEGIN,
             "<!-- generated by `python benchmarks/readme.py` from benchmarks/results/*.json; "
             "do not edit by hand -->", ""]
    for name, make in HEADLINES.items():
        if name in by:
            part = make(by[name])
            if part:
                lines += part + ["", f"<sub>{_where(by[name])}</sub>", ""]
    lines.append(f"{len(docs)} benchmark{'' if len(docs) == 1 else 's'} in all, each with its page of tables "
                 "and plots on the documentation site (Results).")
    lines += ["", END]
    return "\n".join(lines)


def render(readme: str, docs: list[dict]) -> str:
    """``readme`` with the text between the markers replaced by the table of ``docs``."""
    i, j = readme.find(BEGIN), readme.find(END)
    if i < 0 or j < i:
        raise ValueError(f"{README.name}: the markers {BEGIN} ... {END} are missing")
    return readme[:i] + table(docs) + readme[j + len(END):]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if README.md disagrees with the files")
    args = ap.parse_args()
    old = README.read_text()
    new = render(old, load_results())
    if args.check:
        if new != old:
            print("README.md Results table differs from benchmarks/results/; run python benchmarks/readme.py",
                  file=sys.stderr)
            return 1
        return 0
    if new != old:
        README.write_text(new)
        print(f"rewrote the Results table of {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
