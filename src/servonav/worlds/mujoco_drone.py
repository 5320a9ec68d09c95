"""A quadrotor in MuJoCo with a downward camera, driven by 4-DoF camera velocities (thesis ch. 3).

The vehicle is the Skydio X2 of MuJoCo Menagerie when the ``mujoco_menagerie`` cache holds it, else a
model with the X2's published layout written here (1.325 kg, four rotors at (±0.14, ±0.18) m, thrust
0-13 N each, rotor drag torque 0.0201 N·m per N): a free body, four thrust actuators, gravity, and the
drag of MuJoCo's fluid model (air density and viscosity). Nothing else moves it.

On top of the actuators runs a velocity controller, as a flight controller's velocity mode: the servo's
camera-frame twist ``[vx, vy, vz, wz]`` (4 DoF; ``wx``, ``wy`` are ignored: a quadrotor cannot hold
them) is a set-point of the world velocity and yaw rate; a geometric attitude controller (Lee et al.)
turns the acceleration it needs into a thrust and torques, and a mixer (built from the model's
actuator sites and gears) into the four rotor thrusts, clipped to their range. The controller reads
the vehicle's velocity and attitude (what its IMU / flow sensor estimate), never its position.

The camera hangs under the body on a 2-axis gimbal (``gimbal=True``: roll and pitch stabilized, yaw
follows the body) or is fixed to it (``gimbal=False``: the image tilts as the vehicle accelerates; at
altitude the tilt shifts the view against the motion, 1 degree = 1.7 % of the altitude, and a 4-DoF
servo on those images does not converge). ``derotate=True`` is the electronic stabilization of a
fixed camera: each frame is warped by the infinite homography ``K cRl K⁻¹`` to the level camera of the
attitude it was taken at (the IMU's attitude), so that the servo sees gimballed images again, less
the pixels the tilted view did not cover.
``latency_s`` delays the images (the frame returned was taken that much simulated time earlier);
:meth:`MujocoDrone.latency` reports the measured wall time of the camera pipeline.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from ..camera import Camera
from ..geometry import homogeneous
from ..scene import PlanarScene
from .mujoco_common import (
    CV_FROM_GL,
    Lighting,
    PlaneRenderer,
    add_lighting,
    add_textured_plane,
    import_mujoco,
    set_camera_intrinsics,
    set_clip,
)
from .onboard import Onboard, OnboardSensors
from .world import World

# Camera axes in the body frame (body: x forward, y left, z up): image right = -y, image down = -x
# (image top = forward), optical axis = -z (down).
R_BODY_CAM = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
CAMERA_OFFSET = 0.08  # m, camera below the body origin

_X2_LIKE = """
<mujoco model="quadrotor (Skydio X2 layout)">
  <option timestep="{timestep}" density="1.225" viscosity="1.8e-5"/>
  <default><motor ctrlrange="0 13"/><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="drone" pos="0 0 1">
      <freejoint name="root"/>
      <geom name="hull" type="box" size=".16 .04 .03" pos="0 0 .02" mass=".325" rgba=".2 .2 .25 1"/>
      <geom name="rotor1" type="ellipsoid" size=".13 .13 .01" pos="-.14 -.18 .05" mass=".25"/>
      <geom name="rotor2" type="ellipsoid" size=".13 .13 .01" pos="-.14 .18 .05" mass=".25"/>
      <geom name="rotor3" type="ellipsoid" size=".13 .13 .01" pos=".14 .18 .08" mass=".25"/>
      <geom name="rotor4" type="ellipsoid" size=".13 .13 .01" pos=".14 -.18 .08" mass=".25"/>
      <site name="thrust1" pos="-.14 -.18 .05"/>
      <site name="thrust2" pos="-.14 .18 .05"/>
      <site name="thrust3" pos=".14 .18 .08"/>
      <site name="thrust4" pos=".14 -.18 .08"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="thrust1" site="thrust1" gear="0 0 1 0 0 -.0201"/>
    <motor name="thrust2" site="thrust2" gear="0 0 1 0 0 .0201"/>
    <motor name="thrust3" site="thrust3" gear="0 0 1 0 0 -.0201"/>
    <motor name="thrust4" site="thrust4" gear="0 0 1 0 0 .0201"/>
  </actuator>
</mujoco>
"""


def _menagerie_x2(mujoco):
    """The Menagerie Skydio X2 spec when its cache holds it (nothing is downloaded), else None."""
    try:
        import mujoco_menagerie as mm

        robot = mm.get("skydio_x2")
        cache = mm.Cache()
        if cache.root is None and not cache.is_cached(robot):
            return None
        path = robot.path(cache, progress=None) / "x2.xml"
        return mujoco.MjSpec.from_file(str(path)), "menagerie skydio_x2"
    except Exception:
        return None


def _yaw(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class MujocoDrone(OnboardSensors):
    """A quadrotor over ``scene`` whose camera starts at ``wMc`` (4x4, must look down).

    Args:
        scene, camera: the world's plane and the camera intrinsics.
        wMc: initial camera pose; the vehicle hovers there (level, yaw from the image orientation).
        lighting: the scene light.
        gimbal: stabilized camera (True) or fixed to the body.
        derotate: with ``gimbal=False``, warp each frame to the level attitude (module doc).
        latency_s: simulated image latency (s).
        timestep: physics step (s); the controller runs at every step.
        max_speed: horizontal/vertical speed set-point bound (m/s); max_tilt: radians.
        world: the world whose effects (:meth:`~servonav.worlds.world.World.drop`, ``occlude``,
            ``sensor_effects``) each frame gets, as its own renderer's do; None: none.
        imu, altimeter, sensor_seed: its IMU (σ, rad) and altimeter (σ, m) and their seed
            (:class:`~servonav.worlds.onboard.Onboard`; None: none), read at the camera's pose now.
    """

    def __init__(
        self,
        scene: PlanarScene,
        camera: Camera,
        wMc: np.ndarray,
        lighting: Lighting | None = None,
        gimbal: bool = True,
        latency_s: float = 0.0,
        derotate: bool = False,
        timestep: float = 0.005,
        max_speed: float = 3.0,
        max_tilt: float = 0.35,
        world: World | None = None,
        imu: float | None = None,
        altimeter: float | None = None,
        sensor_seed: int = 0,
    ) -> None:
        mujoco = self.mujoco = import_mujoco()
        self.onboard = Onboard(imu, altimeter, sensor_seed)
        self.scene, self.camera, self.gimbal = scene, camera, gimbal
        self.derotate = bool(derotate) and not gimbal
        self.latency_s, self.max_speed, self.max_tilt = float(latency_s), max_speed, max_tilt
        self.world = world
        found = _menagerie_x2(mujoco)
        if found is None:
            spec = mujoco.MjSpec.from_string(_X2_LIKE.format(timestep=timestep))
            self.model_source = "built-in X2 layout"
        else:
            spec, self.model_source = found
            spec.option.timestep = timestep
            for light in list(spec.worldbody.lights):
                spec.delete(light)
        body = spec.bodies[1]  # the vehicle: the first body under the world
        self.body_name = body.name
        if gimbal:
            cam = spec.worldbody.add_camera(name="eye", pos=[0.0, 0.0, 1.0])
        else:
            q = np.zeros(4)
            mujoco.mju_mat2Quat(q, (R_BODY_CAM @ CV_FROM_GL).reshape(-1))
            cam = body.add_camera(name="eye", pos=[0.0, 0.0, -CAMERA_OFFSET], quat=q.tolist())
        set_camera_intrinsics(cam, camera)
        add_textured_plane(mujoco, spec, scene)
        add_lighting(mujoco, spec, lighting or Lighting())
        self.model = m = spec.compile()
        self.data = mujoco.MjData(m)
        self.render_data = mujoco.MjData(m)
        self.body_id = m.body(self.body_name).id
        self.mass = float(m.body_subtreemass[self.body_id])
        # inertia tensor in the body frame: MuJoCo gives principal moments in the frame body_iquat
        R_i = np.zeros(9)
        mujoco.mju_quat2Mat(R_i, m.body_iquat[self.body_id])
        R_i = R_i.reshape(3, 3)
        self.inertia = R_i @ np.diag(m.body_inertia[self.body_id]) @ R_i.T
        self.gravity = float(-m.opt.gravity[2])
        self._mixer(m)
        self.renderer = PlaneRenderer(mujoco, m, camera, "eye", scene.size_m)
        set_clip(m, 0.05, 10.0 * max(scene.size_m))
        # initial state: hover at the camera pose
        R_wc = np.asarray(wMc, dtype=float)[:3, :3]
        if R_wc[2, 2] > -0.9:
            raise ValueError("the drone's camera looks down: the initial pose must be (near) nadir")
        psi = _yaw(R_wc @ R_BODY_CAM.T)
        p = np.asarray(wMc, dtype=float)[:3, 3] + np.array([0.0, 0.0, CAMERA_OFFSET])
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, _rz(psi).reshape(-1))
        self.data.qpos[:3], self.data.qpos[3:7] = p, q
        self.data.ctrl[:] = np.clip(self.A_inv @ [self.mass * self.gravity, 0, 0, 0], *self.ctrl_range.T)
        mujoco.mj_forward(m, self.data)
        self.psi_ref = psi
        self.v_ref = np.zeros(3)
        self.yaw_rate_ref = 0.0
        self.history: deque = deque()
        self.fault: str | None = None
        self.time = 0.0
        self.physics_s = 0.0
        self.render_ms: list[float] = []
        self._record()

    # -- model ------------------------------------------------------------------------------------
    def _mixer(self, m) -> None:
        """Allocation ``A`` (4x4): rotor thrusts -> [thrust, τx, τy, τz] about the body's centre of mass."""
        mujoco = self.mujoco
        com = np.asarray(m.body_ipos[self.body_id], dtype=float)
        cols, ranges = [], []
        for i in range(m.nu):
            if m.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_SITE:
                raise ValueError("quadrotor actuators must act on sites")
            sid = m.actuator_trnid[i, 0]
            gear = m.actuator_gear[i]
            Rs = np.asarray(m.site_quat[sid])
            M = np.zeros(9)
            mujoco.mju_quat2Mat(M, Rs)
            Rs = M.reshape(3, 3)
            f = Rs @ gear[:3]
            tau = Rs @ gear[3:] + np.cross(m.site_pos[sid] - com, f)
            cols.append([f[2], *tau])
            ranges.append(m.actuator_ctrlrange[i])
        self.A = np.array(cols).T
        self.A_inv = np.linalg.pinv(self.A)  # least squares where a layout cannot produce every torque
        self.ctrl_range = np.array(ranges)

    # -- camera -----------------------------------------------------------------------------------
    def _camera_wMc(self, qpos: np.ndarray) -> np.ndarray:
        R_b = np.zeros(9)
        self.mujoco.mju_quat2Mat(R_b, qpos[3:7])
        R_b = R_b.reshape(3, 3)
        if self.gimbal:
            return homogeneous(_rz(_yaw(R_b)) @ R_BODY_CAM, qpos[:3] - np.array([0.0, 0.0, CAMERA_OFFSET]))
        return homogeneous(R_b @ R_BODY_CAM, qpos[:3] - CAMERA_OFFSET * R_b[:, 2])

    def _level(self, img: np.ndarray, mask: np.ndarray, wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Warp a frame of the body-fixed camera at ``wMc`` to the level camera at the same centre.

        A level pixel ``p`` sees the ray ``wRl K⁻¹ p``, i.e. the camera pixel ``K cRw wRl K⁻¹ p``;
        pixels whose bilinear support leaves the frame or its plane mask become NaN."""
        import cv2

        R_c = wMc[:3, :3]
        R_l = _rz(_yaw(R_c @ R_BODY_CAM.T)) @ R_BODY_CAM
        K = self.camera.K
        H = K @ R_c.T @ R_l @ np.linalg.inv(K)  # level pixel -> camera pixel
        size = (self.camera.width, self.camera.height)
        flags = cv2.WARP_INVERSE_MAP
        out = cv2.warpPerspective(np.where(mask, img, 0.0).astype(np.float32), H, size,
                                  flags=cv2.INTER_LINEAR | flags, borderValue=0.0)
        valid = cv2.warpPerspective(mask.astype(np.float32), H, size, flags=cv2.INTER_LINEAR | flags,
                                    borderValue=0.0) > 0.999
        out[~valid] = np.nan
        return out, valid

    def _record(self) -> None:
        self.history.append((self.time, self.data.qpos.copy()))
        while len(self.history) > 2 and self.history[1][0] <= self.time - self.latency_s:
            self.history.popleft()

    def image(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The frame taken ``latency_s`` ago (grey float32 with NaN off the plane, mask); None for a
        frame the world drops."""
        if self.world is not None and self.world.drop():
            return None
        t0 = time.perf_counter()
        qpos = self.history[0][1]
        for t, q in self.history:
            if t <= self.time - self.latency_s + 1e-9:
                qpos = q
        d = self.render_data
        d.qpos[:] = qpos
        if self.gimbal:
            wMc = self._camera_wMc(qpos)
            q = np.zeros(4)
            self.mujoco.mju_mat2Quat(q, (wMc[:3, :3] @ CV_FROM_GL).reshape(-1))
            self.model.cam_pos[self.renderer.cam_id] = wMc[:3, 3]
            self.model.cam_quat[self.renderer.cam_id] = q
        self.mujoco.mj_kinematics(self.model, d)
        self.mujoco.mj_camlight(self.model, d)
        img, mask = self.renderer.render(d)
        if self.world is not None:  # the occluders where the camera saw them, before any warp
            img = self.world.occlude(img, mask, self._camera_wMc(qpos), self.time - self.latency_s)
        if self.derotate:
            img, mask = self._level(img, mask, self._camera_wMc(qpos))
        if self.world is not None:
            img = self.world.sensor_effects(img, mask)
        self.render_ms.append(1e3 * (time.perf_counter() - t0))
        return img, mask

    # -- control ----------------------------------------------------------------------------------
    def command(self, twist: np.ndarray, dt: float) -> None:
        """Hold the camera-frame velocity set-point ``twist`` (6,; uses vx vy vz wz) for ``dt`` seconds."""
        u = np.asarray(twist, dtype=float)
        R_level = _rz(self.psi_ref) @ R_BODY_CAM
        v = R_level @ u[:3]
        n = np.linalg.norm(v)
        self.v_ref = v if n <= self.max_speed else v * (self.max_speed / n)
        self.yaw_rate_ref = float(-u[5])  # camera z points down: +wz turns the vehicle clockwise
        steps = max(1, int(round(dt / self.model.opt.timestep)))
        t0 = time.perf_counter()
        for _ in range(steps):
            self._control_step()
            self.mujoco.mj_step(self.model, self.data)
            self.time += self.model.opt.timestep
            self._record()
        self.physics_s += time.perf_counter() - t0
        if self.data.qpos[2] < 0.2:
            self.fault = f"crashed (altitude {self.data.qpos[2]:.2f} m)"

    def _control_step(self) -> None:
        d, h = self.data, self.model.opt.timestep
        self.psi_ref += self.yaw_rate_ref * h
        R = np.zeros(9)
        self.mujoco.mju_quat2Mat(R, d.qpos[3:7])
        R = R.reshape(3, 3)
        vel, omega = d.qvel[:3], d.qvel[3:6]  # world linear velocity, body angular velocity
        a = 3.0 * (self.v_ref - vel)
        g = self.gravity
        a[2] = np.clip(a[2], -0.5 * g, g)  # keep half the weight on the rotors: attitude authority
        horiz = np.linalg.norm(a[:2])
        a_max = (g + a[2]) * np.tan(self.max_tilt)  # the thrust stays within max_tilt of vertical
        if horiz > a_max:
            a[:2] *= a_max / horiz
        F = self.mass * (a + np.array([0.0, 0.0, self.gravity]))
        b3 = F / np.linalg.norm(F)
        b1c = np.array([np.cos(self.psi_ref), np.sin(self.psi_ref), 0.0])
        b2 = np.cross(b3, b1c)
        b2 /= np.linalg.norm(b2)
        Rd = np.column_stack([np.cross(b2, b3), b2, b3])
        E = 0.5 * (Rd.T @ R - R.T @ Rd)
        e_R = np.array([E[2, 1], E[0, 2], E[1, 0]])
        w_d = R.T @ np.array([0.0, 0.0, self.yaw_rate_ref])
        e_w = omega - w_d
        wn, zeta = 25.0, 0.9
        J = self.inertia
        tau = -J @ (wn**2 * e_R + 2 * zeta * wn * e_w) + np.cross(omega, J @ omega)
        thrust = float(F @ R[:, 2])
        f = self.A_inv @ np.concatenate([[thrust], tau])
        d.ctrl[:] = np.clip(f, self.ctrl_range[:, 0], self.ctrl_range[:, 1])

    # -- ground truth and reports -----------------------------------------------------------------
    def true_pose(self) -> np.ndarray:
        """Ground truth ``wMc`` (4x4) of the camera now, for the logger and the evaluation only."""
        return self._camera_wMc(self.data.qpos)

    def latency(self) -> dict[str, float]:
        """Camera pipeline latency: measured wall time per frame (ms) and the simulated image delay (s)."""
        ms = np.asarray(self.render_ms) if self.render_ms else np.zeros(1)
        return {"frames": len(self.render_ms), "pipeline_ms_median": float(np.median(ms)),
                "pipeline_ms_p90": float(np.percentile(ms, 90)), "pipeline_ms_max": float(ms.max()),
                "simulated_latency_s": self.latency_s,
                "image_age_s": self.latency_s + float(np.median(ms)) * 1e-3}

    def close(self) -> None:
        self.renderer.close()
