"""Georeferenced scenes: GeoTIFF CRS and transform, goals in map coordinates and WGS84, the ``frame`` of
the outputs, model and world rasters with different extents, pixel sizes and CRSs.

The GeoTIFFs are written here with rasterio (UTM 14N, as NAIP); map coordinates are checked against
pyproj and rasterio directly, not through servonav.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from servonav.camera import Camera
from servonav.cli import main
from servonav.errors import MissionWarning
from servonav.geo import nadir_pose, read_raster
from servonav.geometry import pose_to_matrix
from servonav.mission import MissionError, load_mission
from servonav.render import render
from servonav.synth import aerial_texture

rasterio = pytest.importorskip("rasterio")
pyproj = pytest.importorskip("pyproj")
from rasterio.transform import from_origin  # noqa: E402

UTM = "EPSG:32614"
TRUTH_GSD = 0.25
TRUTH_WEST, TRUTH_NORTH = 620000.0, 3350160.0  # top-left corner of the "true" place, 200 x 160 m
MODEL_BOX = (620020.0, 3350020.0, 620180.0, 3350140.0)  # (west, south, east, north) of the model raster


@pytest.fixture(scope="module")
def truth() -> np.ndarray:
    """The place itself, 800 x 640 px at 0.25 m (all rasters below are resampled from it)."""
    return aerial_texture(800, 640, seed=11)


def place(truth: np.ndarray, box: tuple[float, float, float, float], gsd: float) -> np.ndarray:
    """Resample the truth over ``box`` at ``gsd`` metres per pixel (bilinear, pixel centres exact)."""
    w, s, e, n = box
    cols, rows = round((e - w) / gsd), round((n - s) / gsd)
    k = gsd / TRUTH_GSD
    M = np.array([[k, 0.0, (w - TRUTH_WEST) / TRUTH_GSD + 0.5 * k - 0.5],
                  [0.0, k, (TRUTH_NORTH - n) / TRUTH_GSD + 0.5 * k - 0.5]])
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    return cv2.warpAffine(truth.astype(np.float32), M, (cols, rows), flags=flags,
                          borderMode=cv2.BORDER_REFLECT).round().clip(0, 255).astype(np.uint8)


def write_geotiff(path: Path, img: np.ndarray, box, crs: str = UTM, nodata=None) -> Path:
    rows, cols = img.shape
    t = from_origin(box[0], box[3], (box[2] - box[0]) / cols, (box[3] - box[1]) / rows)
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1, dtype=img.dtype,
                       crs=crs, transform=t, nodata=nodata) as ds:
        ds.write(img, 1)
    return path


MISSION = """\
profile = "thesis"
[scene]
texture = "model.tif"
{world}
[camera]
width = 80
height = 60
fx = 100.0
fy = 100.0
[servo]
dof = 2
eps_d = 0.1
[planning]
domain = 6.0
workers = 1
{goals}
"""


def _lonlat(e: float, n: float) -> tuple[float, float]:
    return pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True).transform(e, n)


def test_plan_with_wgs84_goals_puts_the_memory_at_the_right_map_coordinates(tmp_path, truth):
    write_geotiff(tmp_path / "model.tif", place(truth, MODEL_BOX, 0.25), MODEL_BOX)
    targets = [(620084.0, 3350080.0), (620116.0, 3350086.0)]  # easting, northing (UTM 14N)
    lonlat = [_lonlat(*t) for t in targets]
    goals = "".join(f"[[goals]]\nlat = {lat!r}\nlon = {lon!r}\naltitude_m = 50.0\n" for lon, lat in lonlat)
    (tmp_path / "m.toml").write_text(MISSION.format(world="", goals=goals))
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "out")]) == 0
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    with rasterio.open(tmp_path / "model.tif") as ds:
        centre = ((ds.bounds.left + ds.bounds.right) / 2, (ds.bounds.bottom + ds.bounds.top) / 2)
        band = ds.read(1).astype(np.float32)
        inv = ~ds.transform
    assert plan["frame"]["crs"] == UTM
    np.testing.assert_allclose(plan["frame"]["origin"], centre, atol=1e-6)
    to_utm = pyproj.Transformer.from_crs("EPSG:4326", UTM, always_xy=True)
    origin = np.array(plan["frame"]["origin"])
    path = np.array(plan["path_poses"])
    for pose, (lon, lat), target in zip((path[0], path[-1]), lonlat, targets, strict=True):
        expect = np.array(to_utm.transform(lon, lat))
        assert np.linalg.norm(pose[:2] + origin - expect) < 1e-3  # metres
        assert np.linalg.norm(expect - target) < 1e-6
        assert pose[2] == pytest.approx(50.0)
    # The view at the first goal is the raster around that map coordinate (nadir, north up): a camera
    # with 0.25 m pixels at 50 m sees the texels themselves.
    m = load_mission(tmp_path / "m.toml")
    img, _ = render(m.scene, Camera(81, 61, 200.0, 200.0), pose_to_matrix(path[0]))
    col, row = inv @ tuple(targets[0])
    ref = cv2.getRectSubPix(band, (5, 5), (col - 0.5, row - 0.5))
    centre_px = cv2.getRectSubPix(img, (5, 5), (40.0, 30.0))
    assert np.max(np.abs(centre_px - ref)) < 0.5  # grey levels


def test_easting_northing_and_yaw_goals(tmp_path, truth):
    write_geotiff(tmp_path / "model.tif", place(truth, MODEL_BOX, 0.25), MODEL_BOX)
    goals = ("[[goals]]\neasting = 620090.0\nnorthing = 3350081.0\naltitude_m = 50.0\n"
             "[[goals]]\neasting = 620110.0\nnorthing = 3350081.0\naltitude_m = 50.0\nyaw_deg = 90.0\n"
             "[start]\neasting = 620091.0\nnorthing = 3350080.0\naltitude_m = 51.0\n")
    (tmp_path / "m.toml").write_text(MISSION.format(world="", goals=goals))
    with pytest.warns(MissionWarning, match=r"goals\[0\]: .* in vz by 1 m") as caught:  # 2 DoF
        m = load_mission(tmp_path / "m.toml")
    assert any("goals[1]" in str(w.message) and "wz by -90°" in str(w.message) for w in caught)
    assert m.frame.to_json() == {"crs": UTM, "origin": [620100.0, 3350080.0]}
    np.testing.assert_allclose(m.goals[0][:3, 3], [-10.0, 1.0, 50.0], atol=1e-9)
    np.testing.assert_allclose(m.goals[0], pose_to_matrix([-10.0, 1.0, 50.0, math.pi, 0, 0]), atol=1e-12)
    np.testing.assert_allclose(m.goals[1][:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # camera x axis north
    np.testing.assert_allclose(m.goals[1][:3, 2], [0.0, 0.0, -1.0], atol=1e-12)  # looking down
    np.testing.assert_allclose(m.start[:3, 3], [-9.0, 0.0, 51.0], atol=1e-9)
    np.testing.assert_allclose(nadir_pose(1.0, 2.0, 3.0), [1.0, 2.0, 3.0, math.pi, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("goal, key, words", [
    ("easting = 620170.0\nnorthing = 3350080.0\naltitude_m = 50.0", "goals[1].easting", "raster covers"),
    ("lat = 30.0\nlon = -100.0\naltitude_m = 50.0\npose = [0, 0, 1, 3.14, 0, 0]", "goals[1]",
     "exactly one"),
    ("easting = 620100.0\naltitude_m = 50.0", "goals[1]", "needs both"),
    ("lat = 30.27\nlon = -98.0", "goals[1]", "altitude_m"),
    ("pose = [0, 0, 50, 3.14, 0, 0]\nyaw_deg = 3.0", "goals[1]", "not pose"),
    ("lat = 95.0\nlon = 0.0\naltitude_m = 5.0", "goals[1].lat", "less than or equal"),
])
def test_bad_map_goals_are_refused(tmp_path, truth, capsys, goal, key, words):
    write_geotiff(tmp_path / "model.tif", place(truth, MODEL_BOX, 0.25), MODEL_BOX)
    goals = f"[[goals]]\neasting = 620100.0\nnorthing = 3350080.0\naltitude_m = 50.0\n[[goals]]\n{goal}\n"
    (tmp_path / "m.toml").write_text(MISSION.format(world="", goals=goals))
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f": {key}:" in err and words in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_map_goal_on_a_plain_picture_is_refused(tmp_path):
    cv2.imwrite(str(tmp_path / "tex.png"), aerial_texture(160, 120, seed=2))
    text = MISSION.format(world="", goals="[[goals]]\npose = [0, 0, 50, 3.14, 0, 0]\n"
                          "[[goals]]\nlat = 30.0\nlon = -98.0\naltitude_m = 50.0\n")
    text = text.replace('texture = "model.tif"', 'texture = "tex.png"\ngsd_m = 1.0')
    (tmp_path / "m.toml").write_text(text)
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "m.toml")
    assert info.value.key == "goals[1].lat" and "CRS" in info.value.reason


def test_world_raster_in_another_crs_is_reprojected_and_placed(tmp_path, truth):
    """A world GeoTIFF in WGS84 degrees over another extent: the world's view from a pose matches the
    model's (same place), and the no-data border of the reprojection is masked, not black."""
    write_geotiff(tmp_path / "model.tif", place(truth, MODEL_BOX, 0.25), MODEL_BOX)
    wbox = (620030.0, 3350030.0, 620170.0, 3350130.0)
    src = place(truth, wbox, 0.25)
    geo_dir = tmp_path / "w84.tif"
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    src_t = from_origin(wbox[0], wbox[3], 0.25, 0.25)
    rows, cols = src.shape
    dst_t, w, h = calculate_default_transform(UTM, "EPSG:4326", cols, rows, *wbox)
    out = np.zeros((h, w), np.uint8)
    reproject(src, out, src_transform=src_t, src_crs=UTM, dst_transform=dst_t, dst_crs="EPSG:4326",
              resampling=Resampling.bilinear, dst_nodata=0)
    with rasterio.open(geo_dir, "w", driver="GTiff", width=w, height=h, count=1, dtype="uint8",
                       crs="EPSG:4326", transform=dst_t, nodata=0) as ds:
        ds.write(out, 1)
    assert not read_raster(geo_dir).valid.all()
    goals = ("[[goals]]\neasting = 620090.0\nnorthing = 3350080.0\naltitude_m = 50.0\n"
             "[[goals]]\neasting = 620110.0\nnorthing = 3350080.0\naltitude_m = 50.0\n")
    (tmp_path / "m.toml").write_text(MISSION.format(world='[world]\ntexture = "w84.tif"', goals=goals))
    m = load_mission(tmp_path / "m.toml")
    np.testing.assert_allclose(m.world_scene.center_m, (0.0, 0.0), atol=0.5)  # box centres coincide
    for goal in m.goals:
        a, ma = render(m.scene, m.camera, goal)
        b, mb = render(m.world_scene, m.camera, goal)
        assert ma.all() and mb.all()
        assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.9


def test_navigation_with_model_and_world_of_other_extent_and_pixel_size(tmp_path, truth):
    """Model: 160 x 120 m at 0.25 m/px; world: 150 x 125 m at 0.2 m/px, shifted; both UTM 14N."""
    write_geotiff(tmp_path / "model.tif", place(truth, MODEL_BOX, 0.25), MODEL_BOX)
    wbox = (620040.0, 3350030.0, 620190.0, 3350155.0)
    write_geotiff(tmp_path / "world.tif", place(truth, wbox, 0.2), wbox)
    goals = ("[[goals]]\neasting = 620088.0\nnorthing = 3350078.0\naltitude_m = 50.0\n"
             "[[goals]]\neasting = 620112.0\nnorthing = 3350084.0\naltitude_m = 50.0\n"
             "[start]\neasting = 620089.5\nnorthing = 3350077.0\naltitude_m = 50.0\n")
    (tmp_path / "m.toml").write_text(MISSION.format(world='[world]\ntexture = "world.tif"', goals=goals))
    m = load_mission(tmp_path / "m.toml")
    assert m.world_scene.size_m == pytest.approx((150.0, 125.0))
    np.testing.assert_allclose(m.world_scene.center_m, (15.0, 12.5), atol=1e-9)
    out = tmp_path / "out"
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(out)]) == 0
    assert main(["navigate", str(tmp_path / "m.toml"), "--memory", str(out / "memory"),
                 "--out", str(tmp_path / "nav")]) == 0
    nav = json.loads((tmp_path / "nav" / "navigation.json").read_text())
    assert nav["frame"] == {"crs": UTM, "origin": [620100.0, 3350080.0]}
    assert nav["reached_goal"], nav["reason"]
    # 3.5 mm measured: the world resampled from the same truth, so the georeferences agree exactly;
    # 5 cm is a tenth of the 0.5 m ground pixel (50 m, f = 100 px)
    assert nav["final_position_error_m"] < 0.05


def test_plain_picture_frame_is_null(tmp_path):
    cv2.imwrite(str(tmp_path / "tex.png"), aerial_texture(320, 240, seed=2))
    text = MISSION.format(world="", goals="[[goals]]\npose = [0, 0, 50, 3.141592653589793, 0, 0]\n"
                          "[[goals]]\npose = [20, 0, 50, 3.141592653589793, 0, 0]\n")
    text = text.replace('texture = "model.tif"', 'texture = "tex.png"\ngsd_m = 0.5')
    (tmp_path / "m.toml").write_text(text)
    m = load_mission(tmp_path / "m.toml")
    assert m.frame.to_json() == {"crs": None, "origin": [0.0, 0.0]} and m.scene.center_m == (0.0, 0.0)


def test_projected_north_up_rasters_are_not_resampled(tmp_path, truth):
    """A UTM raster is used as it is (no reprojection): the scene texture is the file's pixels."""
    img = place(truth, MODEL_BOX, 0.25)
    write_geotiff(tmp_path / "model.tif", img, MODEL_BOX)
    goals = ("[[goals]]\neasting = 620090.0\nnorthing = 3350081.0\naltitude_m = 50.0\n"
             "[[goals]]\neasting = 620110.0\nnorthing = 3350081.0\naltitude_m = 50.0\n")
    (tmp_path / "m.toml").write_text(MISSION.format(world="", goals=goals))
    m = load_mission(tmp_path / "m.toml")
    np.testing.assert_array_equal(m.scene.texture, img.astype(np.float32))
    assert m.scene.size_m == (160.0, 120.0)
