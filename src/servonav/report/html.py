"""One self-contained ``report.html``: every PNG of a folder embedded as base64, JSON figures as tables.

The page carries a small script that sets ``data-images-decoded`` on ``<body>`` to the number of images
that decoded (``naturalWidth > 0``) and ``data-images-total`` to their count, so that a headless browser
can check the page shows every figure.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from pathlib import Path

from ..io import write_bytes_atomic
from .outputs import FIGURES, load_outputs, make_figures

_ORDER = ("plan", "navigation", "domain", "teach", "servo")
_SKIP_LISTS = True  # long per-iteration lists are summarised by their length

_CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2rem auto;max-width:980px;
color:#222;padding:0 1rem}
h1{font-size:1.5rem;margin-bottom:.2rem}
h2{font-size:1.15rem;border-bottom:1px solid #ddd;padding-bottom:.2rem;margin-top:2rem}
.meta{color:#666;font-size:.85rem}
table{border-collapse:collapse;margin:.5rem 0 1rem;font-size:.9rem}td,th{border:1px solid #ddd;
padding:.25rem .6rem;text-align:left;vertical-align:top}th{background:#f5f5f5}
td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{margin:1.2rem 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{color:#444;font-size:.88rem;margin-top:.3rem}.ok{color:#1a7f37;font-weight:600}
.bad{color:#b42318;font-weight:600}
"""

_SCRIPT = """
(function(){
  function check(){
    var imgs=Array.prototype.slice.call(document.images);
    var ok=imgs.filter(function(i){return i.complete&&i.naturalWidth>0;}).length;
    document.body.setAttribute('data-images-total',String(imgs.length));
    document.body.setAttribute('data-images-decoded',String(ok));
  }
  if(document.readyState==='complete'){check();}else{window.addEventListener('load',check);}
})();
"""


def _fmt(v) -> str:
    if isinstance(v, bool):
        return '<span class="ok">yes</span>' if v else '<span class="bad">no</span>'
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        return f"{v:.4g}"
    return html.escape(str(v))


def _value_cell(key: str, v) -> str:
    if isinstance(v, dict):
        inner = ", ".join(f"{html.escape(str(k))}: {_fmt(x)}" for k, x in v.items()
                          if not isinstance(x, (list, dict)))
        return f"<td>{inner}</td>"
    if isinstance(v, list):
        if v and all(isinstance(x, dict) for x in v):  # e.g. repeat legs, plan pairs: their figures
            parts = ["; ".join(f"{html.escape(str(k))}: {_fmt(x)}" for k, x in d.items()
                               if not isinstance(x, (list, dict))) for d in v]
            return "<td>" + "<br>".join(f"{i}: {p}" for i, p in enumerate(parts)) + "</td>"
        if len(v) <= 8 and all(isinstance(x, (int, float)) or x is None for x in v):
            return '<td class="num">[' + ", ".join(_fmt(x) for x in v) + "]</td>"
        return f"<td>list of {len(v)}</td>"
    extra = ""
    if isinstance(v, (int, float)) and not isinstance(v, bool) and key.endswith("_m") and v is not None \
            and math.isfinite(v) and abs(v) < 1:
        extra = f" ({v * 1e3:.3g} mm)"
    cls = ' class="num"' if isinstance(v, (int, float)) and not isinstance(v, bool) else ""
    return f"<td{cls}>{_fmt(v)}{extra}</td>"


def json_table(name: str, data: dict) -> str:
    """An HTML table of the key figures of one output JSON (long lists summarised by length)."""
    rows = []
    for k, v in data.items():
        if k in ("mission", "task", "settings"):  # settings: their own table (settings_table)
            continue
        rows.append(f"<tr><th>{html.escape(k)}</th>{_value_cell(k, v)}</tr>")
    src = data.get("mission") or data.get("task")
    where = f'<p class="meta">mission: <code>{html.escape(str(src))}</code></p>' if src else ""
    return f'<h2 id="{html.escape(name)}">{html.escape(name)}.json</h2>{where}<table>{"".join(rows)}</table>'


def _length(metres, data: dict) -> str:
    """A length in the unit of the output's scale (its view's depth): metres at altitude."""
    if metres is None:
        return "–"
    depth = (data.get("view") or {}).get("depth_m") or abs(metres)
    return f"{metres:.3g} m" if depth >= 1.0 else f"{metres * 1e3:.3g} mm"


def _navigation_line(nav: dict) -> str:
    state = '<span class="ok">reached the goal</span>' if nav.get("reached_goal") else \
        '<span class="bad">did not reach the goal</span>'
    tol = nav.get("goal_tolerance_m")
    within = "" if tol is None else f" within {_length(tol, nav)}"
    return (f"Navigation {state}{within} ({html.escape(str(nav.get('reason', '')))}): "
            f"{_fmt(nav.get('iterations'))} iterations, {_fmt(nav.get('memory_updates'))} memory "
            f"updates, final position error {_length(nav.get('final_position_error_m'), nav)}, "
            f"{_fmt(nav.get('seconds'))} s of computing.")


def settings_table(data: dict) -> str:
    """What ran: the profile and each effective setting with its value, unit, value in ground pixels
    and source (mission, profile or derived from the view)."""
    settings = data.get("settings") or {}
    if not settings:
        return ""
    view = data.get("view") or {}
    head = (f'<p class="meta">profile <b>{html.escape(str(data.get("profile")))}</b>'
            + (f"; view depth {_fmt(view.get('depth_m'))} m, focal {_fmt(view.get('focal_px'))} px, ground "
               f"pixel {_fmt(view.get('ground_px_m'))} m" if view else "") + "</p>")
    rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td class=\"num\">{_fmt(v.get('value'))}</td>"
        f"<td>{html.escape(v.get('unit') or '')}</td><td class=\"num\">{_fmt(v.get('view_units'))}</td>"
        f"<td>{html.escape(v.get('source', ''))}</td></tr>" for k, v in settings.items())
    return (f'<h2 id="settings">Settings</h2>{head}<table><tr><th>key</th><th>value</th><th>unit</th>'
            f"<th>in ground px (an angle: px at f)</th><th>source</th></tr>{rows}</table>")


def _plan_line(plan: dict) -> str:
    return (f"Plan: d_min = {_fmt((plan.get('d_min_m') or 0) * 1e3)} mm, "
            f"{_fmt(plan.get('nodes_initial'))} lattice nodes, {_fmt(plan.get('edges_evaluated'))} "
            f"edges evaluated ({_fmt(plan.get('edges_rejected'))} rejected), memory of "
            f"{_fmt(plan.get('memory_size'))} images, {_fmt(plan.get('seconds'))} s.")


def _domain_line(dom: dict) -> str:
    return (f"Convergence domain: d_min = {_fmt((dom.get('d_min_m') or 0) * 1e3)} mm "
            f"({_fmt(dom.get('seconds'))} s).")


def _servo_line(servo: dict) -> str:
    state = "converged" if servo.get("converged") else "did not converge"
    return f"Positioning task: {state} after {_fmt(servo.get('iterations'))} iterations."


_SUMMARY_LINES = (("navigation", _navigation_line), ("plan", _plan_line), ("domain", _domain_line),
                  ("servo", _servo_line))


def _summary(outputs: dict[str, dict]) -> str:
    """One line per output of the folder that has one (navigation, plan, domain, positioning task)."""
    items = [line(outputs[name]) for name, line in _SUMMARY_LINES if outputs.get(name)]
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>" if items else ""


def write_report(folder: str | Path, title: str = "servonav report", make: bool = True) -> Path:
    """Write ``folder/report.html``: figures (drawn first when missing, if ``make``) and JSON tables."""
    folder = Path(folder)
    if make:
        make_figures(folder)
    outputs = load_outputs(folder)
    pngs = sorted(folder.glob("*.png"))
    known = [folder / n for n in FIGURES if (folder / n) in pngs]
    pngs = known + [p for p in pngs if p not in known]
    parts = [f"<h1>{html.escape(title)}</h1>",
             f'<p class="meta">{html.escape(str(folder.resolve()))} · '
             f'{_dt.datetime.now().strftime("%Y-%m-%d %H:%M")}</p>', _summary(outputs)]
    if pngs:
        parts.append("<h2>Figures</h2>")
    for p in pngs:
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        cap = FIGURES.get(p.name, p.stem.replace("_", " "))
        parts.append(f'<figure><img alt="{html.escape(p.stem)}" src="data:image/png;base64,{data}">'
                     f"<figcaption><b>{html.escape(p.name)}</b> — {html.escape(cap)}</figcaption></figure>")
    names = [n for n in _ORDER if n in outputs] + [n for n in outputs if n not in _ORDER]
    parts.append(next((t for n in names if (t := settings_table(outputs[n]))), ""))
    for n in names:
        parts.append(json_table(n, outputs[n]))
    doc = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
           f'<meta name="viewport" content="width=device-width,initial-scale=1"><style>{_CSS}</style></head>'
           f'<body>{"".join(parts)}<script>{_SCRIPT}</script></body></html>\n')
    return write_bytes_atomic(folder / "report.html", doc.encode("utf-8"))
