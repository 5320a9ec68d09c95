"""Maps of any size: the scene and the world read only the route's corridor (servonav.corridor), from a
tiled GeoTIFF or a GDAL VRT mosaic written here, with the same memory as the whole raster's; bad
mosaics and corridors outside the map are refused with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from servonav import corridor, geo
from servonav.cli import main
from servonav.mission import load_mission
from servonav.synth import aerial_texture

rasterio = pytest.importorskip("rasterio")
from rasterio.transform import from_origin  # noqa: E402

UTM, GSD = "EPSG:32614", 0.5
WEST, NORTH = 620000.0, 3351024.0  # the map: 2048 x 2048 px at 0.5 m
N = 2048

MISSION = """\
profile = "thesis"
[scene]
texture = "{tex}"
[camera]
width = 64
height = 48
fx = 80.0
[servo]
dof = 2
eps_d = 0.1
[planning]
domain = 8.0
workers = 1
[[goals]]
x = -20.0
y = 10.0
altitude_m = 40.0
[[goals]]
x = 20.0
y = -10.0
altitude_m = 40.0
"""


def write_tif(path: Path, img: np.ndarray, west: float, north: float, crs: str = UTM, **kw) -> Path:
    rows, cols = img.shape
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1, dtype=img.dtype,
                       crs=crs, transform=from_origin(west, north, GSD, GSD), **kw) as ds:
        ds.write(img, 1)
    return path


@pytest.fixture(scope="module")
def maps(tmp_path_factory) -> Path:
    """map.tif (tiled, deflate), its left and right halves and a two-tile VRT of them."""
    d = tmp_path_factory.mktemp("maps")
    img = np.tile(aerial_texture(512, 512, seed=5), (4, 4))
    img[:, 1024:] = np.flipud(img[:, 1024:])  # no period across the middle
    write_tif(d / "map.tif", img, WEST, NORTH, tiled=True, blockxsize=256, blockysize=256, compress="deflate")
    write_tif(d / "left.tif", img[:, :N // 2], WEST, NORTH)
    write_tif(d / "right.tif", img[:, N // 2:], WEST + GSD * N // 2, NORTH)
    geo.write_vrt(d / "mosaic.vrt", [d / "left.tif", d / "right.tif"])
    return d


def mission(d: Path, tex: str, name: str = "m.toml", body: str = MISSION) -> Path:
    p = d / name
    p.write_text(body.format(tex=tex))
    return p


def test_the_corridor_window_renders_what_the_whole_raster_renders(maps, monkeypatch):
    windowed = load_mission(mission(maps, "map.tif"))
    vrt = load_mission(mission(maps, "mosaic.vrt", "v.toml"))
    assert windowed.scene.shape[0] < N and windowed.scene.shape[1] < N  # only the corridor was read
    np.testing.assert_array_equal(windowed.scene.texture, vrt.scene.texture)
    assert windowed.digest() == vrt.digest()
    monkeypatch.setattr(corridor, "route_box", lambda raw, frame: None)
    whole = load_mission(mission(maps, "map.tif"))
    assert whole.scene.shape == (N, N) and whole.frame == windowed.frame
    r0, r1, c0, c1 = whole.scene.rect_to_texels(windowed.scene.bounds)
    np.testing.assert_array_equal(whole.scene.texture[r0:r1, c0:c1], windowed.scene.texture)
    from servonav.render import render

    for g in whole.goals:
        for k in (1.0, 2.0, 4.0):  # pyramid levels 0, 1 and 2 line up too
            pose = g.copy()
            pose[2, 3] *= k
            np.testing.assert_array_equal(render(whole.scene, whole.camera, pose)[0],
                                          render(windowed.scene, windowed.camera, pose)[0])


def test_plan_on_the_window_and_on_the_mosaic_give_the_memory_of_the_whole_map(maps, monkeypatch):
    def memory(tex: str, out: str) -> dict[str, bytes]:
        assert main(["plan", str(mission(maps, tex)), "--out", str(maps / out)]) == 0
        return {p.name: p.read_bytes() for p in sorted((maps / out / "memory").iterdir())}

    tif, vrt = memory("map.tif", "tif"), memory("mosaic.vrt", "vrt")
    assert tif == vrt and len(tif) > 2
    monkeypatch.setattr(corridor, "route_box", lambda raw, frame: None)
    whole = memory("map.tif", "whole")
    assert {k: v for k, v in whole.items() if k.endswith(".npy")} == \
        {k: v for k, v in tif.items() if k.endswith(".npy")}
    poses = [json.loads((maps / o / "plan.json").read_text())["path_poses"] for o in ("tif", "whole")]
    assert poses[0] == poses[1]


def test_a_second_read_of_a_window_comes_from_the_cache(maps):
    geo.WINDOWS.resize(64 << 20)
    geo.read_raster(maps / "map.tif", (256, 256, 512, 512))
    hits = geo.WINDOWS.hits
    r = geo.read_raster(maps / "map.tif", (256, 256, 512, 512))
    assert geo.WINDOWS.hits == hits + 1 and not r.data.flags.writeable
    geo.WINDOWS.resize(1000)  # a bound below one window: nothing kept
    assert geo.WINDOWS.nbytes == 0


def refusal(capsys, path: Path) -> str:
    assert main(["plan", str(path), "--out", str(path.parent / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_bad_mosaics_and_corridors_are_refused(maps, tmp_path, capsys):
    far = MISSION.replace("x = 20.0", "x = 5040.0").replace("x = -20.0", "x = 5000.0")
    err = refusal(capsys, mission(maps, "map.tif", "far.toml", far))
    assert "map.tif" in err and "outside the raster" in err
    # a mosaic whose tiles leave a gap, the route inside it
    img = aerial_texture(512, 512, seed=6)
    write_tif(tmp_path / "a.tif", img, WEST, NORTH)
    write_tif(tmp_path / "b.tif", img, WEST + 2000.0, NORTH)
    geo.write_vrt(tmp_path / "gap.vrt", [tmp_path / "a.tif", tmp_path / "b.tif"])
    gap = MISSION.replace("x = -20.0", "x = 400.0").replace("x = 20.0", "x = 440.0")
    err = refusal(capsys, mission(tmp_path, "gap.vrt", "gap.toml", gap))
    assert "gap.vrt" in err and "outside every tile" in err
    (tmp_path / "b.tif").rename(tmp_path / "gone.tif")
    err = refusal(capsys, mission(tmp_path, "gap.vrt", "missing.toml"))
    assert "gap.vrt" in err and "b.tif is missing" in err
    write_tif(tmp_path / "b.tif", img, WEST + 2000.0, NORTH, crs="EPSG:32615")
    err = refusal(capsys, mission(tmp_path, "gap.vrt", "crs.toml"))
    assert "gap.vrt" in err and "mixed CRSs" in err and "EPSG:32615" in err
