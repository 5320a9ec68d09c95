"""What the MuJoCo worlds share: the textured plane, the camera, the lighting and the renderer.

The world of a hybrid run in MuJoCo is a plane (the print / the ground) carrying the mission's texture
at its metric size, centred on the origin (as :class:`~servonav.scene.PlanarScene`), lit by a
configurable directional light, and seen by a camera whose intrinsics are our :class:`Camera`'s. The
images come from MuJoCo's own OpenGL renderer (its lighting, its mipmapped texture sampling), offscreen
on the CPU with EGL (``MUJOCO_GL=egl``, Mesa's software rasterizer where there is no GPU).

Frames: MuJoCo cameras look along their −z axis with y up; ours look along +z with y down, so
``R_ours = R_mujoco @ diag(1, −1, −1)`` (:data:`CV_FROM_GL`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from pydantic import ValidationError

from ..camera import Camera
from ..geometry import homogeneous
from ..scene import PlanarScene

CV_FROM_GL = np.diag([1.0, -1.0, -1.0])  # camera frame of ours expressed in MuJoCo's camera frame
MAX_TEXTURE = 4096  # texels per side uploaded to OpenGL (larger textures are resampled)


def import_mujoco():
    """Import MuJoCo with offscreen EGL rendering unless ``MUJOCO_GL`` says otherwise."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    return mujoco


_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
r = mujoco.Renderer(m, 8, 8)
r.update_scene(mujoco.MjData(m))
r.render()
r.close()
"""
_GL_PID: int | None = None  # the process that created an OpenGL context (see PlaneRenderer)


@lru_cache(maxsize=1)
def unavailable_reason() -> str | None:
    """None when MuJoCo imports and renders offscreen here, else why not (one line).

    The rendering probe runs in a child interpreter: an OpenGL (EGL) context created in this process
    would make every process forked from it afterwards (the planner's workers) hang on its first
    frame."""
    try:
        import_mujoco()
    except Exception as exc:  # ImportError, or a GL backend that fails at import
        return f"mujoco is not installed ({exc}); pip install -e '.[mujoco]'"
    env = os.environ | {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120,
                           env=env)
    except subprocess.TimeoutExpired:
        r = None
    if r is None or r.returncode != 0:
        why = "timed out" if r is None else (r.stderr.strip().splitlines() or ["no message"])[-1]
        return (f"MuJoCo offscreen rendering (MUJOCO_GL={env['MUJOCO_GL']}) fails: {why} "
                "(apt-get install libegl1 libegl-mesa0 libgl1)")
    return None


@dataclass(frozen=True)
class Lighting:
    """The scene light (``[world] lighting`` table). Intensities are fractions of full white.

    A pixel's grey level is ``texture * (ambient + diffuse * max(0, n·l)) + specular term``, clipped:
    with the defaults (light from straight above, ambient + diffuse = 1) MuJoCo's image has the
    texture's own grey levels. ``headlight`` adds MuJoCo's camera-attached light.
    """

    ambient: float = 0.3
    diffuse: float = 0.7
    specular: float = 0.0
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    headlight: float = 0.0
    shadows: bool = False

    @classmethod
    def from_table(cls, table: Any = None) -> Lighting:
        """From the validated ``[world] lighting`` table (:class:`servonav.mission.LightingTable`) or
        a plain dict of its keys (validated here the same way); the direction is normalised.

        Raises:
            InputError: ``world.lighting.<key>`` and the reason, for a dict that does not validate.
        """
        from ..errors import validation_error
        from ..mission import LightingTable

        if not isinstance(table, LightingTable):
            try:
                table = LightingTable.model_validate(dict(table or {}))
            except ValidationError as exc:
                raise validation_error(exc, "world.lighting") from None
        d = np.asarray(table.direction, dtype=float)
        return cls(table.ambient, table.diffuse, table.specular,
                   tuple(float(x) for x in d / np.linalg.norm(d)), table.headlight, table.shadows)


def fovy_deg(camera: Camera) -> float:
    """MuJoCo's vertical field of view (degrees) of ``camera``: ``2 atan(height / (2 fy))``."""
    return float(np.degrees(2.0 * np.arctan(camera.height / (2.0 * camera.fy))))


def add_textured_plane(mujoco, spec, scene: PlanarScene, name: str = "print") -> None:
    """Add the scene texture on a plane Z = 0 of the scene's metric size, centred on the origin.

    Texture rows run along −Y (row 0 at the north edge) and columns along +X, as in our renderer.
    Textures wider than :data:`MAX_TEXTURE` are resampled (MuJoCo then mipmaps them).
    """
    import cv2

    tex = np.clip(np.nan_to_num(scene.texture, nan=0.0), 0, 255)
    rows, cols = tex.shape
    scale = min(1.0, MAX_TEXTURE / max(rows, cols))
    if scale < 1.0:
        tex = cv2.resize(tex, (max(1, round(cols * scale)), max(1, round(rows * scale))),
                         interpolation=cv2.INTER_AREA)
    rows, cols = tex.shape
    grey = np.round(tex).astype(np.uint8)
    rgb = np.repeat(grey[:, :, None], 3, axis=2)
    t = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         width=cols, height=rows, nchannel=3)
    t.data = rgb.tobytes()
    mat = spec.add_material(name=f"{name}_mat", texrepeat=[1.0, 1.0], texuniform=False,
                            specular=0.0, shininess=0.0, reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_tex"
    w, h = scene.size_m
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[w / 2, h / 2, 0.01],
                            material=f"{name}_mat", contype=0, conaffinity=0)


def add_lighting(mujoco, spec, lighting: Lighting) -> None:
    """A directional light (no attenuation) and the headlight, from ``lighting``."""
    light = spec.worldbody.add_light(name="sun", pos=[0.0, 0.0, 10.0], dir=list(lighting.direction))
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.ambient = [lighting.ambient] * 3
    light.diffuse = [lighting.diffuse] * 3
    light.specular = [lighting.specular] * 3
    light.castshadow = lighting.shadows
    hl = spec.visual.headlight
    hl.ambient = [0.0] * 3
    hl.diffuse = [lighting.headlight] * 3
    hl.specular = [0.0] * 3


def set_camera_intrinsics(cam, camera: Camera) -> None:
    """Give a MuJoCo camera (an ``MjsCamera``) our pinhole intrinsics.

    Square pixels with a centred principal point use ``fovy``; anything else MuJoCo's explicit
    intrinsics (``resolution``, ``focal_pixel``, ``principal_pixel``, offset from the image centre).
    """
    off = (camera.cx - (camera.width - 1) / 2, camera.cy - (camera.height - 1) / 2)
    centred = abs(off[0]) < 1e-6 and abs(off[1]) < 1e-6
    if abs(camera.fx - camera.fy) < 1e-9 and centred:
        cam.fovy = fovy_deg(camera)
        return
    cam.resolution = [camera.width, camera.height]
    cam.sensor_size = [camera.width * 1e-6, camera.height * 1e-6]
    cam.focal_pixel = [camera.fx, camera.fy]
    # MuJoCo's principal offset enters its frustum with the opposite sign of OpenCV's (cx, cy)
    cam.principal_pixel = [(camera.width - 1) / 2 - camera.cx, (camera.height - 1) / 2 - camera.cy]


def set_clip(model, near: float, far: float) -> None:
    """Near and far clipping distances in metres (MuJoCo stores them relative to the model extent)."""
    model.vis.map.znear = near / model.stat.extent
    model.vis.map.zfar = far / model.stat.extent


def camera_pose(data, cam_id: int) -> np.ndarray:
    """``wMc`` (4x4) of MuJoCo camera ``cam_id`` in our camera convention (z forward, y down)."""
    R = np.asarray(data.cam_xmat[cam_id], dtype=float).reshape(3, 3) @ CV_FROM_GL
    return homogeneous(R, np.asarray(data.cam_xpos[cam_id], dtype=float))


def plane_mask(camera: Camera, wMc: np.ndarray, size_m: tuple[float, float]) -> np.ndarray:
    """Pixels whose ray meets the plane Z = 0 in front of the camera inside the ``size_m`` rectangle.

    Geometry of the world (the simulator's own pose of its camera), ``(height, width)`` bool.
    """
    x, y = camera.normalized_grid
    R, t = wMc[:3, :3], wMc[:3, 3]
    dz = R[2, 0] * x + R[2, 1] * y + R[2, 2]  # world Z component of the ray (x, y, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -t[2] / dz  # ray parameter (= depth) at Z = 0
        X = t[0] + s * (R[0, 0] * x + R[0, 1] * y + R[0, 2])
        Y = t[1] + s * (R[1, 0] * x + R[1, 1] * y + R[1, 2])
        return (s > 0) & (np.abs(X) <= size_m[0] / 2) & (np.abs(Y) <= size_m[1] / 2)


class PlaneRenderer:
    """MuJoCo's offscreen renderer for one camera of a model over a textured plane.

    One process only: creating it in a process forked from one that already renders raises
    ``RuntimeError`` (instead of hanging: EGL is not fork-safe). ``render(data)`` returns a grey
    float32 image ``(height, width)`` in [0, 255] with NaN where the
    pixel does not see the plane, and that mask; ``last_ms`` is the wall time of the last frame
    (scene update + rasterization + read-back + grey conversion: the camera pipeline).
    """

    def __init__(self, mujoco, model, camera: Camera, cam_name: str, size_m: tuple[float, float]) -> None:
        global _GL_PID
        if _GL_PID is not None and _GL_PID != os.getpid():
            raise RuntimeError("MuJoCo rendering in a process forked after its parent created an OpenGL "
                               "context hangs (EGL is not fork-safe): plan with [planning] workers = 1 "
                               "here, or render in the parent only after planning")
        _GL_PID = os.getpid()
        self.mujoco, self.model, self.camera = mujoco, model, camera
        self.cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam_name)
        if self.cam_id < 0:
            raise ValueError(f"no camera {cam_name!r} in the model")
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, camera.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, camera.height)
        self.size_m = size_m
        self.renderer = mujoco.Renderer(model, camera.height, camera.width)
        self.last_ms = 0.0
        self.frames = 0

    def render(self, data) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        self.renderer.update_scene(data, camera=self.cam_id)
        rgb = self.renderer.render()
        grey = (0.299 * rgb[:, :, 0] + 0.587 * rgb[:, :, 1] + 0.114 * rgb[:, :, 2]).astype(np.float32)
        mask = plane_mask(self.camera, camera_pose(data, self.cam_id), self.size_m)
        grey[~mask] = np.nan
        self.last_ms = 1e3 * (time.perf_counter() - t0)
        self.frames += 1
        return grey, mask

    def segmentation_mask(self, data, geom_id: int) -> np.ndarray:
        """The plane mask from MuJoCo's segmentation rendering (a check of :func:`plane_mask`)."""
        self.renderer.enable_segmentation_rendering()
        try:
            self.renderer.update_scene(data, camera=self.cam_id)
            seg = self.renderer.render()
        finally:
            self.renderer.disable_segmentation_rendering()
        return (seg[:, :, 0] == geom_id) & (seg[:, :, 1] == int(self.mujoco.mjtObj.mjOBJ_GEOM))

    def close(self) -> None:
        self.renderer.close()

