"""Profiles (servonav.profiles): the thesis' constants one key away, the field profile's thresholds
derived from the view, units, sources in every output, and one mission alike from 25 cm to 250 m."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from servonav.cli import main
from servonav.errors import MissionWarning
from servonav.mission import MissionError, load_mission
from servonav.planning.stage import PlanParams
from servonav.profiles import FIELD_METHOD, FIELD_THRESHOLDS, View
from servonav.servo import ServoSettings

DATA = Path(__file__).resolve().parents[1] / "src" / "servonav" / "data"
PI = 3.141592653589793


def mission_text(scale: float = 1.0, profile: str | None = None, servo: str = "", planning: str = "",
                 start: bool = True) -> str:
    """The quick demo's geometry (160 x 120, f = 150 px, goals 12.6 cm apart at 25 cm) with every
    length x ``scale``, naming only scene, world, camera, dof and goals (and ``servo``/``planning``)."""
    s = scale
    head = f'profile = "{profile}"\n' if profile else ""
    text = (f'{head}[scene]\ntexture = "demo.png"\nsize_m = [{1.0 * s}, {0.75 * s}]\n'
            f'[world]\ntexture = "demo_newer.png"\nsize_m = [{1.0 * s}, {0.75 * s}]\ngain = 1.1\n'
            f'offset = -8.0\nnoise_std = 1.0\nseed = 1\n'
            f'[camera]\nwidth = 160\nheight = 120\nfx = 150.0\nfy = 150.0\n'
            f'[servo]\ndof = 2\n{servo}\n' + (f"[planning]\n{planning}\n" if planning else "")
            + f"[[goals]]\npose = [{-0.06 * s}, {-0.02 * s}, {0.25 * s}, {PI}, 0.0, 0.0]\n"
            f"[[goals]]\npose = [{0.06 * s}, {0.02 * s}, {0.25 * s}, {PI}, 0.0, 0.0]\n")
    if start:
        text += f"[start]\npose = [{-0.056 * s}, {-0.024 * s}, {0.25 * s}, {PI}, 0.0, 0.0]\n"
    return text


def write(folder: Path, text: str, name: str = "m.toml") -> Path:
    for tex in ("demo.png", "demo_newer.png"):
        if not (folder / tex).exists():
            (folder / tex).write_bytes((DATA / tex).read_bytes())
    p = folder / name
    p.write_text(text)
    return p


def test_thesis_profile_is_the_thesis_constants(tmp_path):
    m = load_mission(write(tmp_path, mission_text(profile="thesis")))
    t, p = ServoSettings(), PlanParams()
    s = m.settings
    assert (s.feature, s.levels, s.bootstrap, s.final_registration) == (t.feature, 1, False, "none")
    assert (s.eps_d, s.eps_o, s.eps_v, s.eps_t) == (5e-4, 1.74e-6, 1e-4, 500)
    assert m.planning.delta == p.delta == 0.002 and m.planning.max_extent_steps == 200
    assert m.planning.domain_ratio == 1.0
    tol = m.effective["servo.goal_tolerance"]
    assert (tol["value"], tol["unit"], tol["source"], tol["view_units"]) == (0.005, "m", "profile", 3.0)
    assert {v["source"] for v in m.effective.values()} == {"profile"}


def test_field_profile_derives_every_threshold_from_the_view(tmp_path):
    """160 x 120, f = 150 px at 25 cm: a ground pixel of 1/600 m."""
    m = load_mission(write(tmp_path, mission_text()))
    g = 0.25 / 150
    s = m.settings
    assert m.profile == "field"
    assert s.eps_d == pytest.approx(0.15 * g) and s.eps_v == pytest.approx(0.06 * g)
    assert s.eps_o == pytest.approx(0.075 / 150) and s.goal_tolerance == pytest.approx(2 * g)
    assert m.planning.delta == pytest.approx(0.6 * g)
    assert (s.feature.kind, s.levels, s.bootstrap, s.final_registration) == ("mind", 4, True, "cfog")
    assert m.planning.domain_ratio == 0.5
    for (t, k), th in FIELD_THRESHOLDS.items():
        e = m.effective[f"{t}.{k}"]
        assert e["source"] == "derived" and e["unit"] == th.si and e["view_units"] == pytest.approx(th.field)
    assert m.stamp()["view"] == {"depth_m": 0.25, "focal_px": 150.0, "ground_px_m": pytest.approx(g)}


def test_a_named_key_wins_in_its_unit_and_a_tiny_one_is_warned_of(tmp_path):
    m = load_mission(write(tmp_path, mission_text(servo='eps_d = "0.5 px"\neps_o = "0.1 deg"\n'
                                                        'feature = "zn"', planning='delta = "2 mm"')))
    assert m.settings.eps_d == pytest.approx(0.5 * 0.25 / 150)
    assert m.settings.eps_o == pytest.approx(np.deg2rad(0.1))
    assert m.planning.delta == pytest.approx(0.002)
    assert m.settings.feature.kind == "zn" and m.settings.levels == 4  # the rest from the profile
    assert m.effective["servo.eps_d"]["source"] == "mission"
    assert m.effective["servo.feature"]["source"] == "mission"
    assert m.effective["servo.levels"]["source"] == "profile"
    with pytest.warns(MissionWarning, match=r"servo\.eps_d: 1e-05 m is 0\.006 ground px .* below the 0\.1"):
        load_mission(write(tmp_path, mission_text(servo="eps_d = 1e-5")))
    with warnings.catch_warnings():
        warnings.simplefilter("error", MissionWarning)
        load_mission(write(tmp_path, mission_text(servo="eps_d = 0.001")))  # 0.6 px: no warning


@pytest.mark.parametrize("line,key,words", [
    ('profile = "fast"\n', "profile", "'field' or 'thesis'"),
    ('[servo]\neps_d = "3 s"\n', "servo.eps_d", "not a length"),
    ('[servo]\neps_v = -1.0\n', "servo.eps_v", "positive"),
    ('[servo]\neps_o = "2 px/s"\n', "servo.eps_o", "not an angle"),
    ('[planning]\ndelta = true\n', "planning.delta", "boolean"),
])
def test_unknown_profile_or_a_threshold_of_the_wrong_sign_or_unit_is_refused(tmp_path, line, key, words):
    text = mission_text()
    if line.startswith("profile"):
        text = line + text
    else:
        table, kv = line.split("\n")[0], line.split("\n", 1)[1]
        text = text.replace(f"{table}\n", f"{table}\n{kv}") if table in text else text + f"{table}\n{kv}"
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, text))
    assert info.value.key == key and words in info.value.reason, str(info.value)
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "o")]) == 2


def test_the_field_thresholds_are_the_naip_benchmarks_values():
    """bench_outdated / bench_crossdate name ε_d 0.5 m, ε_o 1 mrad, ε_v 0.2 m/s, δ 2 m at 250 m with
    f = 75 px, and judge success within 2 ground pixels: the field profile's derivation, exactly."""
    v = View(250.0, 75.0, 160, 120)
    got = {k: v.to_si(th.field, "px", th.kind) for (_, k), th in FIELD_THRESHOLDS.items()}
    assert got == {"eps_d": 0.5, "eps_o": 0.001, "eps_v": 0.2, "delta": 2.0,
                   "goal_tolerance": pytest.approx(2 * 250 / 75)}
    assert FIELD_METHOD[("servo", "feature")] == "mind" and FIELD_METHOD[("planning", "domain_ratio")] == 0.5


def test_every_output_states_profile_and_settings(tmp_path):
    task = mission_text(start=False).split("[[goals]]")[0] + (
        f"[initial]\npose = [0.004, -0.003, 0.25, {PI}, 0.0, 0.0]\n"
        f"[desired]\npose = [0.0, 0.0, 0.25, {PI}, 0.0, 0.0]\n")
    assert main(["servo", str(write(tmp_path, task, "task.toml")), "--out", str(tmp_path / "s"),
                 "--config", "hybrid"]) == 0
    out = json.loads((tmp_path / "s" / "servo.json").read_text())
    assert out["profile"] == "field" and out["settings"]["servo.eps_v"]["source"] == "derived"
    assert out["converged"] and out["position_error_m"] < 2 * 0.25 / 150
    assert main(["teach", str(write(tmp_path, mission_text(profile="thesis"))), "--out",
                 str(tmp_path / "t")]) == 0
    teach = json.loads((tmp_path / "t" / "teach.json").read_text())
    assert teach["profile"] == "thesis" and teach["settings"]["servo.eps_d"]["value"] == 5e-4


def test_a_task_out_of_iterations_says_which_criterion_and_how_near(tmp_path):
    from servonav.pns import mission_robot
    from servonav.servo import make_target, positioning_task
    from servonav.worlds.world import World

    task = mission_text(profile="thesis", start=False, servo="eps_t = 3").split("[[goals]]")[0] + (
        f"[initial]\npose = [0.02, -0.01, 0.25, {PI}, 0.0, 0.0]\n"
        f"[desired]\npose = [0.0, 0.0, 0.25, {PI}, 0.0, 0.0]\n")
    m = load_mission(write(tmp_path, task, "task.toml"), need="task")
    model = World(m.scene, m.camera)
    target = make_target(m.settings, m.camera, *model.view(m.desired), m.desired)
    res = positioning_task(mission_robot(m, model, m.initial), target, m.settings, "navigability")
    assert res.outcome.value == "budget"
    assert res.reason.startswith("max iterations (eps_t): 3 iterations without the navigability criterion")
    assert "raise servo.eps_v" in res.reason and f"eps_v = {m.settings.eps_v:.3g}" in res.reason


@pytest.mark.slow
def test_one_mission_alike_at_25_cm_and_at_250_m(tmp_path):
    """The same mission with every length x 1000 and no threshold named: same memory size within one
    image, both reach, the errors the same within a ground pixel's tenth (in ground pixels)."""
    out = {}
    for scale in (1.0, 1000.0):
        d = tmp_path / f"x{scale:g}"
        d.mkdir()
        p = write(d, mission_text(scale))
        assert main(["plan", str(p), "--out", str(d / "plan")]) == 0
        assert main(["navigate", str(p), "--memory", str(d / "plan" / "memory"),
                     "--out", str(d / "nav")]) == 0
        plan = json.loads((d / "plan" / "plan.json").read_text())
        nav = json.loads((d / "nav" / "navigation.json").read_text())
        g = nav["view"]["ground_px_m"]
        out[scale] = (plan["memory_size"], nav["reached_goal"], nav["final_position_error_m"] / g,
                      plan["d_min_m"] / g)
    (n1, r1, e1, d1), (n2, r2, e2, d2) = out[1.0], out[1000.0]
    assert r1 and r2, out
    assert abs(n1 - n2) <= 1 and d1 == pytest.approx(d2, rel=0.05), out
    assert abs(e1 - e2) < 0.1 and max(e1, e2) < 2.0, out


NAIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "naip"


@pytest.mark.skipif(not NAIP.is_dir(), reason="the NAIP tiles (../shared/data/naip) are not here")
def test_a_naip_mission_naming_only_map_camera_dof_and_goals_reaches_its_goal(tmp_path):
    """The 2009 tile as the map, 2016 as the world with sensor noise 2, WGS84 goals 1.4 km apart at
    500 m, 160 x 120, f = 75 px (6.7 m per ground pixel): reached within 2 ground pixels."""
    import pyproj
    import rasterio

    model, world = (next(NAIP.glob(f"*_{y}*.tif")) for y in (2009, 2016))
    with rasterio.open(model) as ds:
        b, crs = ds.bounds, ds.crs
    to_wgs = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    e, n = 0.5 * (b.left + b.right), 0.5 * (b.bottom + b.top)
    text = (f'[scene]\ntexture = "{model}"\n[world]\ntexture = "{world}"\nnoise_std = 2.0\nseed = 1\n'
            "[camera]\nwidth = 160\nheight = 120\nfx = 75.0\n[servo]\ndof = 2\n")
    for dx in (-700.0, 700.0):
        lon, lat = to_wgs.transform(e + dx, n)
        text += f"[[goals]]\nlat = {lat!r}\nlon = {lon!r}\naltitude_m = 500.0\n"
    p = tmp_path / "m.toml"
    p.write_text(text)
    assert main(["plan", str(p), "--out", str(tmp_path / "plan")]) == 0
    assert main(["navigate", str(p), "--memory", str(tmp_path / "plan" / "memory"),
                 "--out", str(tmp_path / "nav")]) == 0
    nav = json.loads((tmp_path / "nav" / "navigation.json").read_text())
    g = nav["view"]["ground_px_m"]
    assert g == pytest.approx(500 / 75) and nav["goal_tolerance_m"] == pytest.approx(2 * g)
    assert nav["reached_goal"] and nav["final_position_error_m"] < 2 * g, nav["reason"]
