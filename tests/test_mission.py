"""Mission-file validation: every bad input is refused before any work with one line naming the file,
the key and the reason (exit code 2, no traceback); GeoTIFF textures carry their own GSD.

``python tests/test_mission.py`` rewrites the "bad input -> message" table of the error catalogue
(``docs/reference/errors.md``, between its ``errors:begin`` and ``errors:end`` markers) from real runs.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from servonav.cli import main
from servonav.io import write_bytes_atomic
from servonav.mission import MissionError, load_mission
from servonav.scene import PlanarScene, read_texture
from servonav.synth import aerial_texture

GOOD = """\
[scene]
texture = "tex.png"
size_m = [0.8, 0.6]

[camera]
width = 160
height = 120
fx = 200.0
fy = 200.0

[servo]
dof = 2

[[goals]]
pose = [0.0, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]

[[goals]]
pose = [0.1, 0.05, 0.25, 3.141592653589793, 0.0, 0.0]
"""

# (what is wrong, (old, new) text replacement in GOOD, expected key, expected words of the reason)
CASES = [
    ("unknown key", ("fy = 200.0", "fy = 200.0\nfocus = 3.0"), "camera.focus", "unknown key"),
    ("misspelt table", ("[servo]", "[servos]"), "servos", "unknown key"),
    ("wrong type", ("width = 160", 'width = "wide"'), "camera.width", "valid integer"),
    ("NaN", ("fx = 200.0", "fx = nan"), "camera.fx", "finite"),
    ("infinity", ("size_m = [0.8, 0.6]", "size_m = [inf, 0.6]"), "scene.size_m[0]", "finite"),
    ("negative focal", ("fx = 200.0", "fx = -200.0"), "camera.fx", "greater than 0"),
    ("zero size", ("size_m = [0.8, 0.6]", "size_m = [0.8, 0.0]"), "scene.size_m[1]", "greater than 0"),
    ("negative gsd", ("size_m = [0.8, 0.6]", "gsd_m = -0.001"), "scene.gsd_m", "greater than 0"),
    ("zero image size", ("height = 120", "height = 0"), "camera.height", "greater than 0"),
    ("unknown DoF name", ("dof = 2", 'dof = ["vx", "vq"]'), "servo.dof", "unknown DoF name"),
    ("bad DoF count", ("dof = 2", "dof = 5"), "servo.dof", "dof"),
    ("unknown feature", ("dof = 2", 'dof = 2\nfeature = "sift"'), "servo.feature", "zn"),
    ("goal view outside the scene", ("pose = [0.1, 0.05,", "pose = [0.35, 0.05,"), "goals[1].pose",
     "outside the scene"),
    ("goal below the plane", ("pose = [0.1, 0.05, 0.25,", "pose = [0.1, 0.05, -0.25,"), "goals[1].pose",
     "not above"),
    ("pose of 5 numbers", ("pose = [0.1, 0.05, 0.25, 3.141592653589793, 0.0, 0.0]",
                           "pose = [0.1, 0.05, 0.25, 3.141592653589793, 0.0]"), "goals[1].pose",
     "too few values"),
    ("missing texture file", ('texture = "tex.png"', 'texture = "nope.png"'), "scene.texture",
     "file not found"),
    ("missing table", ("[camera]\nwidth = 160\nheight = 120\nfx = 200.0\nfy = 200.0\n", ""), "camera",
     "missing required key"),
    ("one goal only", ("[[goals]]\npose = [0.1, 0.05, 0.25, 3.141592653589793, 0.0, 0.0]\n", ""), "goals",
     "at least two"),
    ("size and gsd both", ("size_m = [0.8, 0.6]", "size_m = [0.8, 0.6]\ngsd_m = 0.001"), "scene",
     "not both"),
    ("unknown robot", ("[servo]", '[world]\nrobot = "tank"\n\n[servo]'), "world.robot", "unknown robot"),
    ("not TOML", ("[scene]", "[scene"), "", "not valid TOML"),
    ("bad lighting", ("[servo]", "[world]\nlighting = { ambient = 3.0 }\n\n[servo]"),
     "world.lighting.ambient", "less than or equal to 2"),
    ("a key the robot does not read", ("[servo]", "[world]\nwind_std = 0.01\n\n[servo]"), "world.wind_std",
     "does not read it"),
    ("PT&R threshold twice", ("[servo]", "[ptr]\neps_d = 2.0\neps_slope = 2.0\n\n[servo]"), "ptr",
     "not both"),
    ("a removed PT&R key", ("[servo]", "[ptr]\neps_max = 1.5\n\n[servo]"), "ptr", "eps_max: removed"),
    ("float where an integer is expected", ("width = 160", "width = 160.0"), "camera.width", "valid integer"),
    ("boolean where an integer is expected", ("[servo]", "[planning]\ngraph_dim = true\n\n[servo]"),
     "planning.graph_dim", "valid integer"),
    ("negative seed", ("[servo]", "[world]\nseed = -1\n\n[servo]"), "world.seed", "greater than or equal"),
    ("huge GZN sigma", ("dof = 2", 'dof = 2\nfeature = "gzn"\nsigma = 1e9'), "servo.sigma", "less than"),
    ("GZN sigma wider than the image", ("dof = 2", 'dof = 2\nfeature = "gzn"\nsigma = 500'), "servo.sigma",
     "wider than"),
    ("huge margin", ("[servo]", "[planning]\nmargin = 1e6\n\n[servo]"), "planning.margin", "less than"),
    ("tiny given d_min", ("[servo]", "[planning]\ndomain = 1e-9\n\n[servo]"), "planning.domain",
     "max_nodes"),
    ("unbounded domain evaluation", ("[servo]", "[planning]\nmax_extent_steps = 1000000000"
                                                "\n\n[servo]"), "planning.max_extent_steps", "max_tasks"),
    ("texture is a folder", ('texture = "tex.png"', 'texture = "."'), "scene.texture",
     "not a regular file (a folder)"),
    ("unknown profile", ("[scene]", 'profile = "fast"\n[scene]'), "profile", "'field' or 'thesis'"),
    ("threshold in the wrong unit", ("dof = 2", 'dof = 2\neps_d = "3 s"'), "servo.eps_d", "not a length"),
    ("negative threshold", ("dof = 2", "dof = 2\neps_v = -0.1"), "servo.eps_v", "positive"),
    ("misspelt key", ("dof = 2", "dof = 2\neps_dd = 0.001"), "servo.eps_dd", "did you mean servo.eps_d"),
    ("key in the wrong table", ("dof = 2", "dof = 2\ndelta = 0.001"), "servo.delta",
     "did you mean planning.delta"),
    ("route name that leaves OUT/routes/", ("[servo]", '[[routes]]\ngoals = [0, 1]\nname = ".."\n\n[servo]'),
     "routes[0].name", "should match pattern"),
]


def _memory_for(folder: Path) -> Path:
    """A valid memory of the GOOD mission in ``folder/memory`` (rendered, not planned)."""
    from servonav.geometry import matrix_to_pose
    from servonav.memory import SensoryMemory, camera_sensor, feature_info
    from servonav.render import render

    m = load_mission(_write(folder))
    imgs = [render(m.scene, m.camera, g)[0] for g in m.goals]
    SensoryMemory([matrix_to_pose(g) for g in m.goals], imgs, camera_sensor(m.camera),
                  feature_info(m.settings.feature), m.digest(), [0, 1], {},
                  mission_keys=m.digest_parts()
                  ).save(folder / "memory")
    return folder / "memory"


def _manifest(change):
    def apply(mem: Path) -> None:
        man = json.loads((mem / "manifest.json").read_text())
        change(man)
        (mem / "manifest.json").write_text(json.dumps(man))
    return apply


def _element(data: bytes):
    def apply(mem: Path) -> None:
        import hashlib

        man = json.loads((mem / "manifest.json").read_text())
        (mem / "000001.npy").write_bytes(data)
        man["elements"][1]["sha256"] = hashlib.sha256(data).hexdigest()
        (mem / "manifest.json").write_text(json.dumps(man))
    return apply


def _npz() -> bytes:
    import io
    import zipfile

    b = io.BytesIO()
    with zipfile.ZipFile(b, "w") as z:
        z.writestr("arr_0.npy", b"x" * 100)
    return b.getvalue()


def _npy(a: np.ndarray) -> bytes:
    import io

    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


def _huge_header() -> bytes:
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000), }"
    header += " " * (63 - (10 + len(header)) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode()


# (what is wrong, how the memory is changed, expected key, expected words): `navigate --memory memory`
MEMORY_CASES = [
    ("element outside the folder", _manifest(lambda m: m["elements"][0].update(file="/etc/hostname")),
     "elements[0].file", "pattern"),
    ("element in a parent folder", _manifest(lambda m: m["elements"][0].update(file="../../x.npy")),
     "elements[0].file", "pattern"),
    (".npz renamed .npy, checksum fixed", _element(_npz()), "elements[1]", "not an .npy array"),
    ("header declaring 100000 x 100000", _element(_huge_header()), "elements[1].shape", "header declares"),
    ("int8 element", _element(_npy(np.zeros((120, 160), np.int8))), "elements[1]", "dtype int8"),
    ("element of NaN only", _element(_npy(np.full((120, 160), np.nan, np.float32))), "elements[1]",
     "no valid value"),
    ('"elements": 5', _manifest(lambda m: m.update(elements=5)), "elements", "valid list"),
    ('"elements": []', _manifest(lambda m: m.update(elements=[])), "elements", "at least 1"),
    ("manifest version true", _manifest(lambda m: m.update(version=True)), "version", "unsupported"),
    ("manifest version 1.0", _manifest(lambda m: m.update(version=1.0)), "version", "unsupported"),
    ("memory of other settings", _manifest(lambda m: m["mission_keys"].update({"servo.gain": "0"})) ,
     "mission_digest", "different servo.gain"),
]


def _write(folder: Path, text: str = GOOD) -> Path:
    if not (folder / "tex.png").exists():
        cv2.imwrite(str(folder / "tex.png"), aerial_texture(320, 240, seed=3))
    p = folder / "mission.toml"
    p.write_text(text)
    return p


def _bad(folder: Path, change: tuple[str, str]) -> Path:
    old, new = change
    assert old in GOOD, old
    return _write(folder, GOOD.replace(old, new, 1))


def test_good_mission_loads(tmp_path):
    m = load_mission(_write(tmp_path))
    assert len(m.goals) == 2 and m.scene.size_m == (0.8, 0.6) and m.camera.fx == 200.0


@pytest.mark.parametrize("what,change,key,words", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_clear_error(tmp_path, what, change, key, words):
    path = _bad(tmp_path, change)
    with pytest.raises(MissionError) as info:
        load_mission(path)
    err = info.value
    assert Path(err.path).name == "mission.toml"
    assert err.key == key, str(err)
    assert words.lower() in err.reason.lower(), str(err)
    assert "\n" not in str(err)


def test_tables_build_the_settings_with_their_own_defaults(tmp_path):
    """One source of truth: [servo] and [planning] build ServoSettings and PlanParams, whose defaults
    they share; the DoF are always stored as twist indices."""
    import dataclasses

    from servonav.mission import PlanningTable, ServoTable
    from servonav.planning import PlanParams
    from servonav.servo import ServoSettings

    assert ServoTable().to_settings() == ServoSettings()
    assert PlanningTable().to_params() == PlanParams()
    from servonav.errors import MissionWarning

    with pytest.warns(MissionWarning, match=r"goals\[1\]: .* in vy by -0.05 m, which servo.dof \(vx, wz\)"):
        m = load_mission(_write(tmp_path, GOOD.replace("dof = 2", 'dof = ["vx", "wz"]\neps_v = 0.002')))
    assert m.settings.dof == (0, 5) and m.settings.eps_v == 0.002
    assert ServoSettings(dof=4).dof == ServoSettings.make(4).dof == (0, 1, 2, 5)
    assert dataclasses.replace(m.settings, dof=(1, 0)).dof == (0, 1)
    with pytest.raises(ValueError, match="0..5"):
        ServoSettings(dof=(0, 7))


def test_ptr_threshold_old_name_still_parses(tmp_path):
    """[ptr] eps_slope was eps_d (the metre ε_d's name): the old key parses to the same mission."""
    new = load_mission(_write(tmp_path, GOOD + "[ptr]\neps_slope = 2.5\n"))
    old = load_mission(_write(tmp_path, GOOD + "[ptr]\neps_d = 2.5\n"))
    assert new.raw.ptr.eps_slope == old.raw.ptr.eps_slope == 2.5
    assert new.digest() == old.digest()  # memories taught before the rename still load


def test_missing_mission_file(tmp_path):
    with pytest.raises(MissionError, match="file not found"):
        load_mission(tmp_path / "absent.toml")


@pytest.mark.parametrize("what,change,key,words", [CASES[0], CASES[3], CASES[12], CASES[15]],
                         ids=["unknown-key", "nan", "outside", "missing-file"])
def test_cli_exit_code_2_without_traceback(tmp_path, what, change, key, words):
    path = _bad(tmp_path, change)
    r = subprocess.run([sys.executable, "-m", "servonav.cli", "navigate", str(path), "--memory",
                        str(tmp_path / "memory"), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert "mission.toml" in lines[0] and key in lines[0] and words.lower() in lines[0].lower()
    assert not (tmp_path / "out").exists()  # refused before any work


@pytest.mark.parametrize("what,change,key,words", MEMORY_CASES, ids=[c[0] for c in MEMORY_CASES])
def test_bad_memory_is_one_clear_error(tmp_path, capsys, what, change, key, words):
    change(_memory_for(tmp_path))
    if key == "mission_digest":  # the digest must differ too
        _manifest(lambda m: m.update(mission_digest="0" * 64))(tmp_path / "memory")
    assert main(["navigate", str(tmp_path / "mission.toml"), "--memory", str(tmp_path / "memory"), "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f": {key}: " in err and words.lower() in err.lower(), err


def test_in_process_exit_code_2(tmp_path, capsys):
    path = _bad(tmp_path, CASES[5][1])
    assert main(["navigate", str(path), "--memory", str(tmp_path / "m"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "camera.fx" in err and "greater than 0" in err


def _geotiff(path: Path, img: np.ndarray, gsd: float) -> None:
    import tifffile

    tags = [
        (33550, "d", 3, (gsd, gsd, 0.0), False),  # ModelPixelScaleTag
        (33922, "d", 6, (0.0, 0.0, 0.0, 500000.0, 5200000.0, 0.0), False),  # ModelTiepointTag
    ]
    tifffile.imwrite(path, img, extratags=tags)


def test_geotiff_gsd_from_model_pixel_scale(tmp_path):
    img = aerial_texture(200, 150, seed=5)
    _geotiff(tmp_path / "ortho.tif", img, 0.5)
    grey, gsd = read_texture(tmp_path / "ortho.tif")
    assert grey.shape == (150, 200) and gsd == pytest.approx(0.5)
    assert np.allclose(grey, img)
    scene = PlanarScene.from_file(tmp_path / "ortho.tif")
    assert scene.size_m == pytest.approx((100.0, 75.0))
    # A mission with a GeoTIFF texture needs neither size_m nor gsd_m.
    text = GOOD.replace('texture = "tex.png"\nsize_m = [0.8, 0.6]', 'texture = "ortho.tif"')
    text = text.replace("0.25,", "25.0,").replace("[0.1, 0.05,", "[10.0, 5.0,")
    (tmp_path / "geo.toml").write_text(text)
    m = load_mission(tmp_path / "geo.toml")
    assert m.scene.size_m == pytest.approx((100.0, 75.0))


def test_plain_tiff_without_gsd_is_refused(tmp_path):
    import tifffile

    tifffile.imwrite(tmp_path / "plain.tif", aerial_texture(64, 48, seed=1))
    text = GOOD.replace('texture = "tex.png"\nsize_m = [0.8, 0.6]', 'texture = "plain.tif"')
    (tmp_path / "m.toml").write_text(text)
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "m.toml")
    assert info.value.key == "scene.texture" and "gsd" in info.value.reason


NAIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "naip"


@pytest.mark.skipif(not NAIP.is_dir() or not any(NAIP.glob("*.tif")), reason="../shared/data/naip absent")
def test_naip_geotiff_reads_its_gsd():
    path = sorted(NAIP.glob("*.tif"))[0]
    grey, gsd = read_texture(path)
    assert grey.ndim == 2 and grey.shape[0] > 100 and gsd == pytest.approx(5.0, rel=0.05)


ERRORS_PAGE = Path(__file__).resolve().parents[1] / "docs" / "reference" / "errors.md"
BEGIN, END = "<!-- errors:begin -->", "<!-- errors:end -->"


def errors_table() -> str:
    """The error catalogue's table, from real runs of ``servonav navigate`` on each bad input."""
    import tempfile

    rows = ["| bad input | message (`servonav navigate mission.toml ...` unless said, exit code 2) |",
            "|---|---|"]
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        nav = ["navigate", "mission.toml", "--memory", "memory", "--out"]
        for what, change, _, _ in CASES:
            _bad(folder, change)
            rows.append(_row(folder, what, [*nav, "out"]))
        _write(folder)
        for what, change, key, _ in MEMORY_CASES:
            shutil.rmtree(folder / "memory", ignore_errors=True)
            change(_memory_for(folder))
            if key == "mission_digest":
                _manifest(lambda m: m.update(mission_digest="0" * 64))(folder / "memory")
            rows.append(_row(folder, what, [*nav, "out"]))
        (folder / "afile").write_text("x")
        for what, out in (("`--out \"\"`", ""), ("`--out` an existing file", "afile"),
                          ("`--out` where nothing can be written", "/proc/servonav-out")):
            rows.append(_row(folder, what, [*nav, out]))
        shutil.rmtree(folder / "memory", ignore_errors=True)
        _memory_for(folder)
        for what, args in SURFACE_CASES(folder):
            rows.append(_row(folder, what, args))
    return "\n".join(rows)


def SURFACE_CASES(folder: Path) -> list[tuple[str, list[str]]]:
    """The replay, fly and vehicle commands' bad input (files written in ``folder``)."""
    (folder / "noise.mcap").write_bytes(bytes(range(256)) * 4)
    (folder / "frames").mkdir(exist_ok=True)
    cv2.imwrite(str(folder / "frames" / "a.png"), aerial_texture(160, 120, seed=1))
    cv2.imwrite(str(folder / "frames" / "b.png"), aerial_texture(160, 120, seed=2))
    (folder / "frames" / "times.csv").write_text("file,seconds\na.png,0.5\nb.png,0.1\n")
    replay = ["replay", "mission.toml", "--memory", "memory", "--out", "out", "--frames"]
    fly = ["fly", "mission.toml", "--memory", "memory", "--out", "out", "--images", "127.0.0.1:5600"]
    vehicle = ["vehicle", "mission.toml", "--out", "out"]
    return [("replay: an MCAP log that is not one", [*replay, "noise.mcap"]),
            ("replay: frame times going backwards", [*replay, "frames"]),
            ("fly: a MAVLink address that is none", [*fly, "--mavlink", "foo"]),
            ("fly: a zero link timeout", [*fly, "--mavlink", "udpout:127.0.0.1:14540", "--timeout", "0"]),
            ("vehicle: a frame rate of zero", [*vehicle, "--rate", "0"]),
            ("vehicle: a port out of range", [*vehicle, "--mavlink-port", "99999"])]


def _row(folder: Path, what: str, args: list[str]) -> str:
    """The table row of the command line ``args`` run in ``folder`` (in this process)."""
    import contextlib
    import io
    import os

    err, cwd = io.StringIO(), os.getcwd()
    os.chdir(folder)
    try:
        with contextlib.redirect_stderr(err):
            try:
                rc = main(args)
            except SystemExit as exc:  # an option refused while parsing
                rc = exc.code
                err = io.StringIO(err.getvalue().strip().splitlines()[-1])  # argparse's usage line off
    finally:
        os.chdir(cwd)
    assert rc == 2, err.getvalue()
    msg = err.getvalue().strip()
    for where in {str(folder.resolve()), str(folder)}:
        msg = msg.replace(where, "/path/to")
    return f"| {what} | {_code(msg)} |"


def _code(text: str) -> str:
    """``text`` as code in a table cell: a code span, or where it holds a "|" (which ends a cell on
    GitHub, and whose escape a code span shows on the site) an HTML ``<code>`` with the bar as &#124;."""
    import html

    if "|" not in text:
        return f"`{text}`"
    return "<code>" + html.escape(text, quote=False).replace("|", "&#124;") + "</code>"


def test_local_xy_goals_are_nadir_views_with_their_yaw(tmp_path):
    """``x``/``y`` (local metres, any scene) with ``altitude_m`` and ``yaw_deg``: the yaw a 4-DoF
    start needs without a θu vector (no uncontrolled-DoF warning), where ``pose = [.., π, 0, 0.12]``
    is a tilt (warned of)."""
    import warnings

    from servonav.errors import MissionWarning
    from servonav.geo import nadir_pose
    from servonav.geometry import pose_to_matrix

    goals = GOOD[GOOD.index("[[goals]]"):]
    local = ("[[goals]]\nx = 0.0\ny = 0.0\naltitude_m = 0.25\n[[goals]]\nx = 0.1\ny = 0.05\n"
             "altitude_m = 0.25\n[start]\nx = 0.01\ny = -0.01\naltitude_m = 0.26\nyaw_deg = 7.0\n")
    text = GOOD.replace(goals, local).replace("dof = 2", "dof = 4")
    with warnings.catch_warnings():
        warnings.simplefilter("error", MissionWarning)
        m = load_mission(_write(tmp_path, text))
    np.testing.assert_allclose(m.goals[1], pose_to_matrix(nadir_pose(0.1, 0.05, 0.25)), atol=1e-12)
    np.testing.assert_allclose(m.start, pose_to_matrix(nadir_pose(0.01, -0.01, 0.26, 7.0)), atol=1e-12)
    assert m.start[:3, 2] == pytest.approx([0, 0, -1])  # looking down: a yaw, not a tilt
    tilted = text.replace("x = 0.01\ny = -0.01\naltitude_m = 0.26\nyaw_deg = 7.0",
                          "pose = [0.01, -0.01, 0.26, 3.141592653589793, 0.0, 0.12]")
    with pytest.warns(MissionWarning, match=r"goals\[[01]\]: .* wy by"):
        load_mission(_write(tmp_path, tilted))
    for bad, words in (("x = 0.1\naltitude_m = 0.25", "needs both"), ("x = 0.1\ny = 0.0", "altitude_m"),
                       ("x = 0.1\ny = 0.0\naltitude_m = 0.25\npose = [0, 0, 1, 3.14, 0, 0]", "exactly one")):
        with pytest.raises(MissionError, match=words) as exc:
            load_mission(_write(tmp_path, text.replace("x = 0.1\ny = 0.05\naltitude_m = 0.25", bad)))
        assert exc.value.key.startswith("goals[1]")


def with_table(page: str, table: str) -> str:
    """``page`` with ``table`` between its markers (each marker once, ``BEGIN`` first)."""
    head, sep, rest = page.partition(BEGIN)
    _, end, tail = rest.partition(END)
    assert sep and end and BEGIN not in tail, f"{ERRORS_PAGE}: needs one {BEGIN} and one {END} after it"
    return f"{head}{BEGIN}\n{table}\n{END}{tail}"


def write_errors_page() -> Path:
    """Rewrite the table of ``docs/reference/errors.md`` from real runs (atomically: the page is the old
    one or the new one at every moment)."""
    page = with_table(ERRORS_PAGE.read_text(encoding="utf-8"), errors_table())
    return write_bytes_atomic(ERRORS_PAGE, page.encode("utf-8"))


def test_error_catalogue_is_what_the_commands_say():
    """The error catalogue's bad-input table is this file's real runs (``python tests/test_mission.py``)."""
    page = ERRORS_PAGE.read_text(encoding="utf-8")
    assert with_table(page, errors_table()) == page, \
        "docs/reference/errors.md: the bad-input table is stale: run python tests/test_mission.py"


if __name__ == "__main__":
    print(f"wrote {write_errors_page()}")
