import cv2
import numpy as np
import pytest
import tifffile

from servonav.camera import Camera
from servonav.geometry import nadir
from servonav.render import render
from servonav.scene import PlanarScene, SceneError, read_texture


@pytest.fixture()
def rgb():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)


def test_formats_agree(tmp_path, rgb):
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    cv2.imwrite(str(tmp_path / "c.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "g16.png"), (grey.astype(np.uint16) * 257))
    tifffile.imwrite(tmp_path / "c.tif", rgb)
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    cv2.imwrite(str(tmp_path / "c.jpg"), bgr, [cv2.IMWRITE_JPEG_QUALITY, 100])
    for name, tol in (("c.png", 0.6), ("g16.png", 1.0), ("c.tif", 0.6), ("c.jpg", 12.0)):
        img, gsd = read_texture(tmp_path / name)
        assert img.dtype == np.float32 and img.shape == (60, 80) and gsd is None
        assert np.mean(np.abs(img - grey)) < tol, name


def test_geotiff_gsd(tmp_path, rgb):
    tifffile.imwrite(tmp_path / "geo.tif", rgb, extratags=[
        (33550, "d", 3, (2.5, 2.5, 0.0), True),
        (33922, "d", 6, (0, 0, 0, 500000.0, 5200000.0, 0), True),
    ])
    scene = PlanarScene.from_file(tmp_path / "geo.tif")
    assert scene.size_m == pytest.approx((200.0, 150.0))


def test_missing_size_and_bad_files(tmp_path, rgb):
    cv2.imwrite(str(tmp_path / "c.png"), rgb)
    with pytest.raises(SceneError, match="no metric size"):
        PlanarScene.from_file(tmp_path / "c.png")
    with pytest.raises(SceneError, match="not found"):
        read_texture(tmp_path / "nope.png")
    (tmp_path / "junk.png").write_bytes(b"not an image")
    with pytest.raises(SceneError, match="not a readable image"):
        read_texture(tmp_path / "junk.png")
    with pytest.raises(SceneError, match="positive"):
        PlanarScene(np.zeros((10, 10), np.float32), (0.0, 1.0))


def test_textureless_rectangle_is_uniform(aerial_tex):
    scene = PlanarScene(aerial_tex, (0.8, 0.6), textureless=[(-0.1, -0.05, 0.1, 0.05)])
    cam = Camera(80, 60, 400.0, 400.0)  # 0.05 x 0.0375 m footprint at 0.25 m, inside the patch
    img, mask = render(scene, cam, nadir(0, 0, 0.25))
    assert mask.all() and np.ptp(img) < 1e-3
    r0, r1, c0, c1 = scene.rect_to_texels((-0.1, -0.05, 0.1, 0.05))
    assert (r1 - r0, c1 - c0) == (80, 160)


def test_camera_from_focal_mm():
    cam = Camera.from_focal_mm(13.0, 5.3, 640, 512)  # thesis lens on a 5.3 µm sensor
    assert cam.fx == pytest.approx(13e-3 / 5.3e-6)
    assert (cam.cx, cam.cy) == (319.5, 255.5)
    with pytest.raises(ValueError):
        Camera(10, 10, -1.0, 1.0)


def test_camera_projects_a_point_onto_the_pixel_of_its_ray():
    """Eq. 2.10-2.13: a camera-frame point on pixel (u, v)'s ray, at any depth, projects to (u, v);
    the principal point and each focal length matter (a swapped fx/fy or cx/cy fails)."""
    cam = Camera(width=8, height=6, fx=200.0, fy=150.0, cx=3.2, cy=2.7)
    x, y = cam.normalized_grid
    z = np.linspace(0.5, 50.0, x.size).reshape(x.shape)
    pts = np.stack([x * z, y * z, z], axis=-1).reshape(-1, 3)
    uv = cam.project(pts)
    v, u = np.mgrid[0:6, 0:8]
    assert np.allclose(uv, np.stack([u.ravel(), v.ravel()], axis=1), atol=1e-9)
    assert np.allclose(cam.project([0.0, 0.0, 2.0]), [[3.2, 2.7]])
