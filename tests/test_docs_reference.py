"""The mission-file reference (``docs/gen_mission.py``): every key the schema accepts is on the page
with its meaning, and the page states both profiles' defaults as servonav computes them."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import subprocess
import sys
import typing
from importlib import resources
from pathlib import Path

import pytest
from pydantic import BaseModel

import servonav
from servonav import profiles
from servonav.mission import MissionFile
from servonav.planning.stage import PlanParams
from servonav.servo import ServoSettings

GEN = Path(__file__).resolve().parents[1] / "docs" / "gen_mission.py"


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("docs_gen_mission", GEN)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def page(gen) -> str:
    return gen.mission_reference()


def _models(tp: object):
    """The pydantic models an annotation holds (``X``, ``X | None``, ``list[X]``)."""
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        yield tp
        return
    for arg in typing.get_args(tp):
        yield from _models(arg)


def schema_keys(model: type[BaseModel], table: str = ""):
    """Every key a mission file may name, nested tables too, as ``(table, key, field)``."""
    for key, f in model.model_fields.items():
        yield table, key, f
        for inner in _models(f.annotation):
            yield from schema_keys(inner, f"{table}.{key}" if table else key)


def page_tables(page: str) -> dict[str, dict[str, dict[str, str]]]:
    """The page's tables: ``{table: {key: {column: cell}}}``, the table as the file names it ("servo",
    "world.lighting", "goals"; "" at the top level)."""
    tables: dict[str, dict] = {}
    names: list[str] = []
    columns: list[str] = []
    for line in page.splitlines():
        if line.startswith("## "):
            names = re.findall(r"`\[\[?([\w.]+)\]\]?`", line) or ([""] if "Top level" in line else [])
            rows: dict[str, dict[str, str]] = {}
            tables.update({name: rows for name in names})
        elif line.startswith("| key |"):
            columns = [c.strip() for c in line.strip().strip("|").split("|")]
        elif line.startswith("| `") and names:
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]
            rows[cells[0].strip("`")] = dict(zip(columns, cells, strict=True))
    return tables


def test_every_schema_key_is_on_the_page_with_its_meaning(page):
    tables = page_tables(page)
    keys = list(schema_keys(MissionFile))
    assert len(keys) > 100 and {"servo", "world.lighting", "world.occluders", "goals", "start",
                                "initial", "desired"} <= {t for t, _, _ in keys}
    undescribed = [f"{t}.{k}".lstrip(".") for t, k, f in keys if not (f.description or "").strip()]
    assert not undescribed, f"schema keys without Field(description=...): {undescribed}"
    missing = [f"{t}.{k}".lstrip(".") for t, k, _ in keys
               if not tables.get(t, {}).get(k, {}).get("meaning", "").strip()]
    assert not missing, f"keys the page does not name with a meaning: {missing}"
    for t, k, f in keys:
        assert tables[t][k]["meaning"].startswith(f.description), f"{t}.{k}"


def test_the_page_states_the_thesis_and_field_defaults(page):
    servo, planning = page_tables(page)["servo"], page_tables(page)["planning"]
    thesis, method = ServoSettings(), profiles.FIELD_METHOD
    eps_d, factor = servo["eps_d"], profiles.FIELD_THRESHOLDS[("servo", "eps_d")].field
    assert (eps_d["thesis"], eps_d["unit"]) == (f"{thesis.eps_d:g}", "m")
    assert eps_d["field"].startswith(f"{factor:g} ground px (Z/f at the lowest goal")
    assert servo["feature"]["thesis"] == f'"{thesis.feature.kind}"'
    assert servo["feature"]["field"] == f'"{method[("servo", "feature")]}"'
    assert float(planning["domain_ratio"]["thesis"]) == PlanParams().domain_ratio
    assert float(planning["domain_ratio"]["field"]) == method[("planning", "domain_ratio")]
    assert f"{profiles.EXTENT_VIEW:g} × min(width, height)" in planning["max_extent_steps"]["field"]


def test_the_page_holds_the_shipped_example_verbatim(page):
    demo = resources.files("servonav.data").joinpath("demo.toml").read_text(encoding="utf-8")
    assert f"```toml\n{demo.rstrip()}\n```" in page


def test_the_generator_imports_only_servonav_and_the_standard_library():
    tree = ast.parse(GEN.read_text(encoding="utf-8"))
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
    other = {m for m in names if m.split(".")[0] not in sys.stdlib_module_names | {"servonav", "__future__"}}
    assert not other, other


def test_run_as_a_script_it_prints_the_page(page):
    src = str(Path(servonav.__file__).resolve().parents[1])  # the servonav this test imported
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, str(GEN)], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout == page
