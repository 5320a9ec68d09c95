"""mkdocs hooks: the generated pages of the site.

- ``reference/mission.md``: the mission-file reference, from the pydantic models (``gen_mission.py``);
- ``results/*.md`` and their plots: one page per ``benchmarks/results/*.json`` (``gen_results.py``),
  added to the navigation under Results.

Nothing generated is committed: the pages are what the schema and the results files say at build time.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

from mkdocs.structure.files import File

HERE = Path(__file__).resolve().parent


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"servonav_docs_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


_RESULTS: dict[str, str | bytes] = {}


def on_config(config):
    results = _module("gen_results")
    _RESULTS.clear()
    _RESULTS.update(results.pages(results.load()))
    names = [p[:-3] for p in _RESULTS if p.endswith(".md") and p != "index.md"]
    for entry in config["nav"]:
        if isinstance(entry, dict) and "Results" in entry:
            entry["Results"] = ["results/index.md"] + [{n: f"results/{n}.md"} for n in names]
    return config


def on_files(files, config):
    mission = _module("gen_mission")
    files.append(File.generated(config, "reference/mission.md", content=mission.mission_reference()))
    for path, content in _RESULTS.items():
        files.append(File.generated(config, f"results/{path}", content=content))
    return files


_ROLE = re.compile(r":(?:py:)?(?:data|func|class|meth|attr|mod|obj|exc):(?=<code|<a )")


def on_page_content(html, page, config, files):
    """The docstrings' Sphinx roles (``:func:`x```) read as plain code on the API pages."""
    return _ROLE.sub("", html)
