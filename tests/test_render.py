import numpy as np
from scipy.ndimage import map_coordinates

from servonav.camera import Camera
from servonav.geometry import nadir, pose_to_matrix
from servonav.render import depth_map, render
from servonav.scene import PlanarScene
from servonav.synth import smooth_texture


def raycast(scene: PlanarScene, camera: Camera, wMc: np.ndarray) -> np.ndarray:
    """Independent reference: intersect each pixel ray with Z = 0 and sample the texture."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    rw = rays @ wMc[:3, :3].T
    s = -wMc[2, 3] / rw[..., 2]
    X = wMc[0, 3] + s * rw[..., 0]
    Y = wMc[1, 3] + s * rw[..., 1]
    rows, cols = scene.shape
    col = (X + scene.size_m[0] / 2) / scene.size_m[0] * cols - 0.5
    row = (scene.size_m[1] / 2 - Y) / scene.size_m[1] * rows - 0.5
    return map_coordinates(scene.texture, [row, col], order=1, mode="constant", cval=np.nan)


def test_render_matches_raycasting():
    scene = PlanarScene(smooth_texture(400, 300, seed=1), (0.8, 0.6))
    cam = Camera(160, 120, 200.0, 190.0, 81.0, 58.5)
    for pose in ([0, 0, 0.3, np.pi, 0, 0], [0.05, -0.03, 0.25, np.pi - 0.2, 0.15, 0.4],
                 [-0.1, 0.08, 0.35, 2.9, -0.3, -0.2]):
        wMc = pose_to_matrix(pose)
        img, mask = render(scene, cam, wMc, antialias=False)
        ref = raycast(scene, cam, wMc)
        both = mask & np.isfinite(ref)
        assert both.mean() > 0.95
        assert np.mean(np.abs(img[both] - ref[both])) < 0.5


def test_outside_is_masked_not_zero(scene, camera):
    img, mask = render(scene, camera, nadir(0.38, 0.0))  # half the view off the east edge
    assert 0.2 < mask.mean() < 0.8
    assert np.all(np.isnan(img[~mask])) and np.all(np.isfinite(img[mask]))
    assert mask[:, :10].all() and not mask[:, -10:].any()  # east is to the right


def test_orientation_conventions(camera):
    tex = np.zeros((300, 400), np.float32)
    tex[:150, :] = 200.0  # north half bright
    scene = PlanarScene(tex, (0.8, 0.6))
    img, _ = render(scene, camera, nadir(0, 0, 0.25))
    assert img[5, 80] > 150 and img[-5, 80] < 50  # top of the image is north


def test_horizon_and_below_plane(scene, camera):
    wide = Camera(160, 120, 50.0, 50.0)  # 116 degree field of view: the horizon is in the image
    img, mask = render(scene, wide, pose_to_matrix([0, 0, 0.2, 3 * np.pi / 4, 0, 0]))
    assert 0.0 < mask.mean() < 0.9 and mask[0].all() and not mask[-1].any()
    assert np.all(np.isnan(img[~mask]))
    _, mask = render(scene, camera, pose_to_matrix([0, 0, -0.1, np.pi, 0, 0]))
    assert not mask.any()


def test_depth_map_nadir_and_tilted(camera):
    Z = depth_map(camera, nadir(0, 0, 0.4))
    assert np.allclose(Z, 0.4)
    Z = depth_map(camera, pose_to_matrix([0, 0, 0.4, np.pi - 0.3, 0, 0]))
    assert Z.min() < 0.4 < Z.max()


def test_antialias_pyramid(scene):
    far = Camera(64, 48, 400.0, 400.0)  # 5 mm pixels over 1.25 mm texels
    img, mask = render(scene, far, nadir(0, 0, 2.0))
    aliased, _ = render(scene, far, nadir(0, 0, 2.0), antialias=False)
    assert mask.all()
    # Pre-filtering removes the texel-scale detail that plain bilinear sampling aliases.
    assert np.std(np.diff(img, axis=1)) < 0.8 * np.std(np.diff(aliased, axis=1))
