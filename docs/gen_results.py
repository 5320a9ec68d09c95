"""The Results pages of the documentation site, generated from ``benchmarks/results/*.json``.

One page per benchmark: what it shows, its one-line summary, the set-up it ran with (``meta``: image
size, DoF, workers, the thesis' own figures where the benchmark states them), the machine, date and
revision, then one table per question (the rows' ``part``, ``table``, ``experiment`` or ``case``), methods
as rows. A question with many rows (one per year, offset or seed) is shown per method: the share of
true flags and the median of every figure, with the row count. Where a person would rather look than
read, a plot (success against offset, error per year).

    python docs/gen_results.py DIR   # write the pages and plots into DIR (the site's hook does it itself)
"""

from __future__ import annotations

import io
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
GROUP_KEYS = ("part", "table", "experiment", "case")
LABEL_KEYS = ("method", "who", "variant", "robust", "feature", "mission", "configuration", "label",
              "switching", "system", "mode", "model")
MANY = 24  # a question with more rows than this is shown per method


def load(folder: Path = RESULTS) -> list[dict]:
    """Every results file, in the README's order (then by name)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from readme import load_results
    finally:
        sys.path.pop(0)
    return load_results(folder)


def cell(v) -> str:
    """A value as a table cell: numbers to 4 significant figures, lists by their length."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        scalars = all(isinstance(x, (int, float, str)) and not isinstance(x, bool) for x in v)
        if v and len(v) <= 12 and scalars:
            return "[" + ", ".join(cell(x) for x in v) + "]"
        return f"({len(v)} values)"
    if isinstance(v, dict):
        return ", ".join(f"{k} {cell(x)}" for k, x in v.items())
    return str(v).replace("|", "/").replace("\n", " ")


def flatten(row: dict) -> dict:
    """A row with nested dicts as ``outer inner`` columns (the thesis' figures beside ours)."""
    out = {}
    for k, v in row.items():
        if isinstance(v, dict) and all(not isinstance(x, (dict, list)) for x in v.values()):
            out.update({f"{k} {kk}": x for kk, x in v.items()})
        else:
            out[k] = v
    return out


def groups(rows: list[dict]) -> dict[str, list[dict]]:
    """The rows per question, in order of first appearance."""
    out: dict[str, list[dict]] = {}
    for r in rows:
        key = next((str(r[k]) for k in GROUP_KEYS if k in r), "")
        out.setdefault(key, []).append(flatten(r))
    return out


def columns(rows: list[dict], drop: tuple[str, ...] = GROUP_KEYS) -> list[str]:
    cols = list(dict.fromkeys(k for r in rows for k in r if k not in drop))
    # long free text and per-task lists last
    return sorted(cols, key=lambda c: c in ("reason", "failure_reasons") or
                  any(isinstance(r.get(c), list) and len(r[c]) > 8 for r in rows))


def table(rows: list[dict], cols: list[str]) -> list[str]:
    lines = ["| " + " | ".join(c.replace("_", " ") for c in cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(cell(r.get(c, "")) for c in cols) + " |" for r in rows]
    return lines


def per_method(rows: list[dict]) -> list[dict] | None:
    """Many rows as one row per method: n, the share of each true flag, the median of each figure."""
    label = next((k for k in LABEL_KEYS if all(k in r for r in rows)), None)
    if label is None:
        return None
    out = []
    for name in dict.fromkeys(r[label] for r in rows):
        rs = [r for r in rows if r[label] == name]
        agg = {label: name, "rows": len(rs)}
        for c in columns(rs, GROUP_KEYS + (label,)):
            vals = [r[c] for r in rs if c in r and r[c] is not None]
            if vals and all(isinstance(v, bool) for v in vals):
                agg[c] = f"{sum(vals)}/{len(vals)}"
            elif vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                agg[f"median {c}"] = statistics.median(vals)
        out.append(agg)
    return out


def page(doc: dict, plots: dict[str, str]) -> str:
    """The Markdown page of one results file (``plots``: figure file name -> caption)."""
    name = doc["name"]
    m = doc.get("machine", {})
    figures = doc["summary"].split("; ")
    measured = (["!!! summary \"Measured\"", "    " + doc["summary"]] if len(figures) < 4 else
                [f"??? summary \"Measured: {len(figures)} figures (open)\"", ""]
                + [f"    - {f}" for f in figures])
    lines = [f"# {name}", "", doc["what"], "", *measured, "",
             f"Run on {m.get('cpus', '?')} CPUs ({m.get('processor', '?')}, "
             f"{m.get('gpu') or 'no GPU'}), {doc.get('date', '?')[:10]}, "
             f"revision `{doc.get('git_revision')}`, with `{doc.get('command', '?')}`. "
             f"Generated from `benchmarks/results/{name}.json`.", ""]
    meta = doc.get("meta") or {}
    if meta:
        lines += ["## Set-up", "", "| key | value |", "|---|---|"]
        lines += [f"| {k.replace('_', ' ')} | {cell(v)} |" for k, v in meta.items()]
        lines.append("")
    for fname, caption in plots.items():
        lines += [f"![{caption}]({fname})", "", f"*{caption}*", ""]
    for question, rows in groups(doc["rows"]).items():
        if question:
            lines += [f"## {question}", ""]
        shown = per_method(rows) if len(rows) > MANY else None
        if shown is not None:
            lines += [f"{len(rows)} rows, shown per method (flags: how many of the rows; figures: the "
                      "median over the rows).", ""]
            lines += table(shown, columns(shown, ()))
        else:
            lines += table(rows, columns(rows))
        lines.append("")
    return "\n".join(lines)


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=110)
    return plt, fig, ax


def _png(plt, fig) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def success_against_offset(rows: list[dict], part: str = "single") -> bytes | None:
    """The share of single tasks within 2 ground px against the start's offset, per method."""
    rs = [r for r in rows if r.get("part") == part and "offset_m" in r and "success" in r]
    if not rs:
        return None
    plt, fig, ax = _figure()
    for method in dict.fromkeys(r["method"] for r in rs):
        by = {}
        for r in rs:
            if r["method"] == method:
                by.setdefault(r["offset_m"], []).append(r["success"])
        xs = sorted(by)
        ax.plot(xs, [100 * statistics.mean(by[x]) for x in xs], marker="o", label=method)
    ax.set_xlabel("start offset from the goal (m)")
    ax.set_ylabel("tasks within 2 ground px (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=6)
    return _png(plt, fig)


def error_per_year(rows: list[dict], part: str, year: str, method: str, error: str) -> bytes | None:
    """The median final error per world year, per method (log scale)."""
    rs = [r for r in rows if r.get("part") == part and r.get(error) is not None and year in r]
    if not rs:
        return None
    plt, fig, ax = _figure()
    for name in dict.fromkeys(r[method] for r in rs):
        by = {}
        for r in rs:
            if r[method] == name:
                by.setdefault(int(r[year]), []).append(r[error])
        xs = sorted(by)
        ax.semilogy(xs, [max(statistics.median(by[x]), 1e-3) for x in xs], marker="o", label=name)
    ax.set_xlabel("year of the world (the model: 2009)")
    ax.set_ylabel("median final error (m)")
    ax.legend(fontsize=6)
    return _png(plt, fig)


# benchmark -> (file name, caption, the figure's bytes from the rows)
PLOTS: dict[str, list[tuple[str, str, Callable[[list[dict]], bytes | None]]]] = {
    "bench_crossdate": [
        ("success_offset.png", "Single tasks: share within 2 ground pixels against the start's offset, per "
         "method (mean over the years)", success_against_offset),
        ("mission_error_year.png", "Planned missions: median final error per year, per method",
         lambda rows: error_per_year(rows, "mission", "year", "method", "final_error_m")),
    ],
    "bench_outdated": [
        ("error_year.png", "NAIP 2009 model: final error per year, per M-estimator",
         lambda rows: error_per_year(rows, "naip", "world_year", "robust", "error")),
    ],
    "bench_appearance": [
        ("success_offset.png", "Held-out appearance, single tasks: share within 2 ground pixels against "
         "the start's offset, per method", success_against_offset),
    ],
}


def index(docs: list[dict]) -> str:
    lines = ["# Results", "",
             "Each benchmark is a script in `benchmarks/` that prints its tables "
             "(`python benchmarks/NAME.py`) and saves them as `benchmarks/results/NAME.json` with the "
             "machine, date and revision; these pages are generated from those files when the site is "
             "built, and a test fails when a page and its file disagree. `python benchmarks/stale.py` says "
             "which results are older than the code they measure (`--rerun` measures them again). The "
             "thesis' figures stand beside ours with the image size, DoF and workers of both sides.", "",
             "| benchmark | what it shows | run on |", "|---|---|---|"]
    for d in docs:
        lines.append(f"| [{d['name']}]({d['name']}.md) | {d['what']} | {d.get('date', '?')[:10]}, "
                     f"rev `{d.get('git_revision')}` |")
    return "\n".join(lines) + "\n"


def pages(docs: list[dict]) -> dict[str, str | bytes]:
    """Site path (under ``results/``) -> content, for every page and plot."""
    out: dict[str, str | bytes] = {"index.md": index(docs)}
    for d in docs:
        plots = {}
        for fname, caption, draw in PLOTS.get(d["name"], []):
            png = draw(d["rows"])
            if png is not None:
                path = f"{d['name']}_{fname}"
                out[path] = png
                plots[path] = caption
        out[f"{d['name']}.md"] = page(d, plots)
    return out


def main() -> int:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "site-results")
    folder.mkdir(parents=True, exist_ok=True)
    for path, content in pages(load()).items():
        target = folder / path
        (target.write_bytes if isinstance(content, bytes) else target.write_text)(content)
    print(f"wrote the results pages into {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
