"""The documentation: a short README, a site that builds strictly, pages that say what the files say,
and pages a person can read (rendered in headless Chromium: images that decode, no Markdown left
unrendered, navigation links that lead to pages)."""

from __future__ import annotations

import copy
import html
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _module(path: Path):
    spec = importlib.util.spec_from_file_location(f"docs_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_readme_is_short_and_keeps_the_two_set_up_commands():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines (at most 250)"
    long = [i + 1 for i, line in enumerate(lines) if len(line) > 400]
    assert not long, f"README.md lines over 400 characters: {long}"
    commands = [line.strip() for line in lines if line.startswith("    pip install")]
    assert commands == ['pip install -e . && servonav demo --out out/demo',
                        'pip install -e ".[test,mujoco,robot]" && python -m pytest -q tests']
    assert "    mkdocs build --strict" in lines  # the site's one command


def test_nothing_a_user_reads_names_files_outside_the_repository():
    texts = [ROOT / "README.md", *DOCS.rglob("*.md"), *DOCS.rglob("*.py"), *(ROOT / "src").rglob("*.py")]
    bad = [str(p.relative_to(ROOT)) for p in texts if "../shared" in p.read_text(errors="replace")]
    assert not bad, bad


def test_docstrings_quote_no_benchmark_percentages():
    """Figures live in the generated results pages; a docstring that quotes one goes stale unchecked."""
    import ast

    found = []
    for path in (ROOT / "src" / "servonav").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node) or ""
                for sentence in re.split(r"(?<=[.;:])\s", " ".join(doc.split())):
                    if re.search(r"\d ?%", sentence) and re.search(r"bench_|NAIP|single tasks", sentence):
                        found.append(f"{path.relative_to(ROOT)}: {sentence[:100]!r}")
    assert not found, found


def test_results_pages_regenerate_from_the_files(tmp_path):
    """Every results file has its page, holding its summary and its rows' figures; a figure edited
    in a file is what its page then says."""
    gen = _module(DOCS / "gen_results.py")
    docs = gen.load()
    pages = gen.pages(docs)
    assert set(pages) >= {"index.md"} | {f"{d['name']}.md" for d in docs}
    for d in docs:
        page = pages[f"{d['name']}.md"]
        for figure in d["summary"].split("; "):
            assert figure in page, (d["name"], figure)
    results = tmp_path / "results"
    shutil.copytree(gen.RESULTS, results)
    doc = json.loads((results / "bench_planning.json").read_text())
    edited = copy.deepcopy(doc)
    edited["rows"][0]["nodes"] = 987654
    (results / "bench_planning.json").write_text(json.dumps(edited))
    page = gen.pages(gen.load(results))["bench_planning.md"]
    assert "987654" in page and "987654" not in pages["bench_planning.md"]


def test_many_rows_are_shown_per_method():
    gen = _module(DOCS / "gen_results.py")
    rows = [{"part": "single", "method": m, "success": s, "reached": r, "year": "2010"}
            for m in ("A", "B") for s, r in ((0.5, True), (1.0, False), (0.75, True))] * 5
    shown = gen.per_method(rows)
    assert [r["method"] for r in shown] == ["A", "B"]
    assert shown[0]["rows"] == 15 and shown[0]["reached"] == "10/15"
    assert shown[0]["median success"] == 0.75


def _have_mkdocs() -> bool:
    return all(importlib.util.find_spec(m) for m in ("mkdocs", "material", "mkdocstrings_handlers"))


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    if not _have_mkdocs():
        pytest.skip('the docs extra is not installed (pip install -e ".[docs]")')
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                        "-d", str(out)], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]
    assert "WARNING" not in r.stderr, r.stderr[-4000:]
    return out


def test_the_site_names_every_mission_key_and_holds_the_tutorials(site):
    from pydantic import BaseModel

    from servonav.mission import MissionFile

    page = html.unescape((site / "reference" / "mission" / "index.html").read_text())

    def keys(model: type[BaseModel]):
        for name, field in model.model_fields.items():
            yield name
            for arg in [field.annotation, *getattr(field.annotation, "__args__", ())]:
                for inner in [arg, *getattr(arg, "__args__", ())]:
                    if isinstance(inner, type) and issubclass(inner, BaseModel):
                        yield from keys(inner)

    missing = sorted({k for k in keys(MissionFile) if k not in page})
    assert not missing, missing
    for tutorial in ("demo", "own-map", "another-date", "teach-repeat", "mavlink", "python-api"):
        assert (site / "tutorials" / tutorial / "index.html").exists(), tutorial
    for d in _module(DOCS / "gen_results.py").load():
        text = html.unescape((site / "results" / d["name"] / "index.html").read_text())
        assert d["summary"].split("; ")[0] in text, d["name"]


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
UNRENDERED = [r"```", r"\]\(", r"^\s*\|[-: |]+\|\s*$", r"\*\*\w", r"^#{1,6} ", r":::",
              r":(func|class|meth|attr|data|mod):"]


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian package 'chromium')")
@pytest.mark.parametrize("page", ["index.html", "results/bench_crossdate/index.html",
                                  "reference/mission/index.html", "reference/api/index.html"])
def test_pages_read_as_a_person_sees_them(site, page, tmp_path):
    path = site / page
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
           path.as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    dom = r.stdout
    main = re.search(r'<article[^>]*>(.*)</article>', dom, re.S)
    assert main, dom[:500]
    # no broken images: every picture of the page is a file of the site that decodes
    import cv2
    import numpy as np

    for src in re.findall(r'<img[^>]+src="([^"]+)"', main.group(1)):
        assert not src.startswith(("http:", "https:")), src
        target = (path.parent / html.unescape(src)).resolve()
        assert target.is_file(), f"{page}: broken image {src}"
        if target.suffix == ".png":
            assert cv2.imdecode(np.fromfile(target, np.uint8), cv2.IMREAD_UNCHANGED) is not None, src
    # no Markdown left unrendered in what the page shows
    text = re.sub(r"<(pre|code)[^>]*>.*?</\1>", " ", main.group(1), flags=re.S)
    text = html.unescape(re.sub(r"<[^>]+>", "\n", text))
    for pattern in UNRENDERED:
        hit = re.search(pattern, text, re.M)
        assert not hit, f"{page}: unrendered Markdown {hit.group(0)!r}"
    # the navigation leads to pages of the site
    links = re.findall(r'<a[^>]+class="md-nav__link[^"]*"[^>]+href="([^"#]*)', dom)
    links += re.findall(r'<a[^>]+href="([^"#]*)"[^>]+class="md-nav__link', dom)
    assert len(set(links)) >= 10, links
    for href in set(links):
        if href.startswith(("http:", "https:")) or not href:
            continue
        target = (path.parent / html.unescape(href)).resolve()
        assert (target / "index.html").is_file() or target.is_file(), f"{page}: nav link {href} leads nowhere"
