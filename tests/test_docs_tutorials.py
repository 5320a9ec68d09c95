"""The tutorials' code runs and does what the pages say: the Python API page's script, run block by
block in an empty folder, plans, navigates the quick demo mission to its goal and writes its report;
the map scripts of "Your own map" and "A model from another date" write the GeoTIFFs they describe,
and the mission files the pages show load with them. Also: the tutorials' links between pages lead to
pages and headings that exist, and no sentence quotes a benchmark percentage (figures live in the
generated results pages)."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = ROOT / "docs" / "tutorials"
PAGES = ("demo", "own-map", "another-date", "teach-repeat", "mavlink", "python-api")


def blocks(page: str, lang: str) -> list[str]:
    """The fenced code blocks of ``docs/tutorials/PAGE.md`` tagged ``lang``, in page order."""
    text = (TUTORIALS / f"{page}.md").read_text()
    return re.findall(rf"^```{lang}\n(.*?)^```", text, re.S | re.M)


def run_script(source: str, name: str) -> dict:
    """Run ``source`` as the script ``name`` in the current folder; its globals."""
    scope = {"__name__": "__main__", "__file__": name}
    exec(compile(source, name, "exec"), scope)
    return scope


def mission_block(page: str, must: str) -> str:
    """The one ```toml block of ``page`` holding ``must`` (a complete mission holds ``[scene]``)."""
    found = [b for b in blocks(page, "toml") if must in b]
    assert len(found) == 1, (page, must, len(found))
    return found[0]


def test_every_tutorial_page_exists_with_its_title():
    for page in PAGES:
        text = (TUTORIALS / f"{page}.md").read_text()
        assert text.startswith("# "), page
        assert "../shared" not in text, page


def test_the_python_api_script_reaches_its_goal(tmp_path, monkeypatch, capsys):
    pytest.importorskip("matplotlib")
    code = blocks("python-api", "python")
    assert len(code) >= 6, "the page's script is its python blocks, run in order"
    monkeypatch.chdir(tmp_path)
    scope = run_script("\n".join(code), "api_tour.py")
    out = capsys.readouterr().out
    work = tmp_path / "api_tour"
    assert scope["result"].reached_goal and scope["result"].completed
    nav = json.loads((work / "navigation.json").read_text())
    plan = json.loads((work / "plan.json").read_text())
    assert nav["reached_goal"] is True and nav["outcome"] == "completed"
    assert nav["final_position_error_m"] < nav["goal_tolerance_m"]
    assert plan["success"] is True and plan["memory_size"] == len(scope["memory"])
    assert (work / "memory" / "manifest.json").is_file()
    assert (work / "report.html").is_file()
    assert {"trajectory.png", "cost_velocity.png"} <= {p.name for p in work.glob("*.png")}
    assert "reached the goal: True" in out and "profile field" in out
    # what the page prints is what the script prints (times aside)
    shown = "\n".join(blocks("python-api", "text"))
    for line in ("memory: 4 elements of (120, 160) pixels, goals at [0, 3]",
                 "servo.eps_v            0.0001 m/s = 0.06 ground px (derived)"):
        assert line in shown and line in out, line


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")  # rasterio's from_origin, not ours
def test_make_map_writes_the_naip_like_geotiff_and_the_missions_load(tmp_path, monkeypatch):
    rasterio = pytest.importorskip("rasterio")
    from servonav.mission import load_mission

    (script,) = [b for b in blocks("own-map", "python") if "make_map.py" in b]
    monkeypatch.chdir(tmp_path)
    run_script(script, "make_map.py")
    with rasterio.open(tmp_path / "naip_like.tif") as ds:
        assert ds.crs.to_epsg() == 26914
        assert (ds.count, ds.width, ds.height, ds.dtypes[0], ds.nodata) == (4, 1200, 900, "uint8", 0)
        assert ds.transform.a == 0.6 and (ds.transform.c, ds.transform.f) == (620000.0, 3350540.0)
    (tmp_path / "mission.toml").write_text(mission_block("own-map", "[scene]"))
    m = load_mission(tmp_path / "mission.toml")
    assert m.frame.to_json() == {"crs": "EPSG:26914", "origin": [620360.0, 3350270.0]}  # as the page says
    assert len(m.goals) == 3 and m.view.ground_px == pytest.approx(0.5)
    # "Flying over MAVLink" appends a [world] table to this mission: it loads, and the memory would serve
    (heredoc,) = re.findall(r"<<'EOF'\n(.*?)^EOF", "\n".join(blocks("mavlink", "bash")), re.S | re.M)
    (tmp_path / "fly.toml").write_text((tmp_path / "mission.toml").read_text() + heredoc)
    fly = load_mission(tmp_path / "fly.toml")
    assert fly.world.altimeter_std_m == 0.5 and fly.world.imu_std_deg == 0.2
    assert fly.digest() == m.digest()


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_the_two_dates_and_their_missions_load(tmp_path, monkeypatch):
    rasterio = pytest.importorskip("rasterio")
    pytest.importorskip("cv2")
    from servonav.mission import load_mission

    (script,) = [b for b in blocks("another-date", "python") if "make_dates.py" in b]
    monkeypatch.chdir(tmp_path)
    run_script(script, "make_dates.py")
    for name, pixel, size in (("naip_2009.tif", 0.6, (1200, 900)), ("naip_2015.tif", 1.0, (720, 540))):
        with rasterio.open(tmp_path / name) as ds:
            assert ds.crs.to_epsg() == 26914 and ds.count == 4 and ds.nodata == 0, name
            assert ds.transform.a == pixel and (ds.width, ds.height) == size, name
            assert ds.width * pixel == pytest.approx(720.0) and ds.height * pixel == pytest.approx(540.0)
    base = mission_block("another-date", "[scene]")
    (tmp_path / "crossdate.toml").write_text(base)
    m = load_mission(tmp_path / "crossdate.toml")
    assert m.profile == "field" and m.world_scene is not None
    # the thresholds table of the page: at 80 m, f = 160 px
    value = {k: s["value"] for k, s in m.effective.items()}
    assert value["servo.eps_d"] == pytest.approx(0.075) and value["servo.eps_v"] == pytest.approx(0.03)
    assert value["planning.delta"] == pytest.approx(0.3)
    assert value["servo.goal_tolerance"] == pytest.approx(1.0)
    assert value["servo.eps_o"] == pytest.approx(0.075 / 160)
    assert (value["servo.feature"], value["servo.levels"], value["servo.bootstrap"]) == ("mind", 4, True)
    assert (value["servo.final_registration"], value["planning.domain_ratio"]) == ("cfog", 0.5)
    # the 4-DoF variant: "change three tables" of crossdate.toml
    variant = tomllib.loads(mission_block("another-date", "altimeter_std_m"))
    assert set(variant) == {"world", "servo", "start"}
    data = tomllib.loads(base) | variant
    lines = []
    for table, keys in data.items():
        if table == "goals":
            continue
        lines += [f"[{table}]"] + [f"{k} = {json.dumps(v)}" for k, v in keys.items()]
    for goal in data["goals"]:
        lines += ["[[goals]]"] + [f"{k} = {json.dumps(v)}" for k, v in goal.items()]
    (tmp_path / "crossdate4.toml").write_text("\n".join(lines) + "\n")
    m4 = load_mission(tmp_path / "crossdate4.toml")
    assert list(m4.settings.dof) == [0, 1, 2, 5] and m4.world.altimeter_std_m == 0.5
    start = m4.start[:3, 3] + [*m4.frame.origin, 0.0]
    assert start == pytest.approx([620271.0, 3350209.0, 83.0])
    beside = m4.start[:3, 3] - m4.goals[0][:3, 3]  # "1.4 m beside and 3 m above the first goal"
    assert (beside[0] ** 2 + beside[1] ** 2) ** 0.5 == pytest.approx(1.4, abs=0.05)
    assert beside[2] == pytest.approx(3.0)


def test_the_teach_and_repeat_mission_loads(tmp_path):
    from servonav.mission import load_mission
    from servonav.ptr_root import mission_teach_parameters, teach_candidates

    data = resources.files("servonav.data")
    for name in ("demo.png", "demo_newer.png"):
        (tmp_path / name).write_bytes((data / name).read_bytes())
    (tmp_path / "ptr_quad.toml").write_text(mission_block("teach-repeat", 'robot = "quadrotor"'))
    m = load_mission(tmp_path / "ptr_quad.toml", need="teach")
    assert m.profile == "thesis" and m.world.robot == "quadrotor"
    step, slope = mission_teach_parameters(m)
    assert step == pytest.approx(0.25 / 150) and slope == pytest.approx(0.02 / step)
    assert teach_candidates(m) == 127  # as the page's output says


def _prose(text: str) -> str:
    """A page without its fenced code blocks."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def _slugs(text: str) -> set[str]:
    """The anchors of a page's headings, as the toc extension makes them."""
    from markdown.extensions.toc import slugify

    return {slugify(h.strip(), "-") for h in re.findall(r"^#{1,6} (.+)$", _prose(text), re.M)}


def test_links_between_tutorials_lead_somewhere():
    pytest.importorskip("markdown")
    generated = {"reference/mission.md", "results/index.md"}  # written by docs/hooks.py at build time
    for page in PAGES:
        text = (TUTORIALS / f"{page}.md").read_text()
        for target in re.findall(r"\]\(([^)\s]+)\)", _prose(text)):
            assert not target.startswith(("http:", "https:", "/")), (page, target)
            path, _, anchor = target.partition("#")
            where = (TUTORIALS / path).resolve() if path else TUTORIALS / f"{page}.md"
            rel = where.relative_to((ROOT / "docs").resolve()).as_posix()
            if rel in generated or rel.startswith("reference/"):
                continue  # other pages of the site, checked by the strict build
            assert where.is_file(), (page, target)
            if anchor:
                assert anchor in _slugs(where.read_text()), (page, target)


def test_no_tutorial_sentence_quotes_a_benchmark_percentage():
    found = []
    for page in PAGES:
        prose = " ".join((TUTORIALS / f"{page}.md").read_text().split())
        for sentence in re.split(r"(?<=[.;:])\s", prose):
            if re.search(r"\d ?%", sentence) and re.search(r"bench|NAIP|reached|tasks|missions", sentence):
                found.append(f"{page}: {sentence[:100]!r}")
    assert not found, found
