"""A quadrotor like the thesis' Parrot Bebop 2 (ch. 3.5): 4 DoF, attitude-driven, late images.

The servo computes a camera-frame twist ``u``; only ``vx vy vz wz`` are executable. The Bebop takes
tilt angles, not horizontal velocities, so the thesis approximates the velocity input with a
proportional controller on the attitude, ``[c0⁻¹ Φ, c1⁻¹ Θ] ≈ [vx, vy]`` i.e. ``Φ = c0 vx`` and
``Θ = c1 vy``, and the drone answers with the second-order velocity characterisation of Eq. 3.7
(Luukkonen's model with air resistance)::

    v_x(t) = (g / m) c0 tan(Φ) (1 − exp(−t c0 / m))          (same for y with c1, Θ)

with g = 9.8 m/s², c0 = c1 = 0.35, m = 0.497 kg. We integrate it as its first-order ODE
``dv/dt = (c/m)(v_ss − v)``, ``v_ss = (g/m) c tan(Φ)`` (exact per sub-step), so a constant tilt gives
exactly Eq. 3.7. Note the approximation's steady gain ``g c²/m ≈ 2.4`` and time constant
``m/c ≈ 1.4 s``: the commanded velocity is *not* what the drone does (thesis 3.7), which the servo
gain has to absorb. ``vz`` and ``wz`` are executed by the autopilot (first-order, 0.1 s).

Disturbances: hover drift (a slow Ornstein-Uhlenbeck velocity, 20 s correlation) and gusts (a fast
one, 1 s, std ``wind_std``), from the world's seeded generator. The onboard camera is digitally
stabilised (thesis 3.5: "virtually pointing downwards"), so images are nadir whatever the tilt; they
are late by ``L ~ N(183.9 ms, 11.3 ms)`` (the thesis' measurement) and may be dropped by the world.
"""

from __future__ import annotations

import numpy as np

from ..geometry import nadir
from .onboard import Onboard, OnboardSensors
from .world import PoseHistory, World

G = 9.8  # m/s²
C0 = C1 = 0.35  # air coefficients of Eq. 3.7
MASS = 0.497  # kg, Bebop 2
LATENCY_S, LATENCY_STD_S = 0.1839, 0.01126  # thesis 3.5


class QuadrotorRobot(OnboardSensors):
    """Simulated quadrotor carrying a stabilised nadir camera in ``world``.

    ``command(u (6,), dt)`` applies the camera-frame twist for ``dt`` seconds (wx, wy ignored);
    ``image()`` returns the (late, possibly dropped) frame at the current time. ``true_pose()`` is
    for the logger only. ``fault`` is set on a crash (altitude below ``min_altitude``). ``imu`` (σ,
    rad) and ``altimeter`` (σ, m), seeded by ``sensor_seed``: its IMU and altimeter
    (:class:`~servonav.worlds.onboard.Onboard`; None: none), read now, not late like the images.
    """

    def __init__(
        self,
        world: World,
        wMc: np.ndarray,
        *,
        latency_s: float = LATENCY_S,
        latency_std_s: float = LATENCY_STD_S,
        wind_std: float = 0.0,
        drift_std: float | None = None,
        c: tuple[float, float] = (C0, C1),
        mass: float = MASS,
        max_tilt: float = np.radians(35.0),
        substep: float = 0.005,
        min_altitude: float = 0.02,
        imu: float | None = None,
        altimeter: float | None = None,
        sensor_seed: int = 0,
    ) -> None:
        self.world = world
        self.onboard = Onboard(imu, altimeter, sensor_seed)
        p = np.asarray(wMc, dtype=float)[:3, 3]
        # the camera's heading: image x axis direction in the world
        x_axis = np.asarray(wMc, dtype=float)[:3, 0]
        self.pos = p.copy()
        self.yaw = float(np.arctan2(x_axis[1], x_axis[0]))
        self.v = np.zeros(3)  # world velocity (vx, vy from the attitude model; vz autopilot)
        self.wz = 0.0
        self.c, self.mass, self.max_tilt = np.asarray(c, dtype=float), float(mass), float(max_tilt)
        self.wind_std = float(wind_std)
        self.drift_std = float(0.1 * wind_std if drift_std is None else drift_std)
        self.gust = np.zeros(3)
        self.drift = np.zeros(3)
        self.substep, self.min_altitude = float(substep), float(min_altitude)
        self.rng = world.rng
        self.time = 0.0
        self.fault: str | None = None
        self.tilt = np.zeros(2)
        self.history = PoseHistory(latency_s, latency_std_s, world.rng) if latency_s > 0 else None
        if self.history is not None:
            self.history.record(0.0, self.true_pose())
        self.last_latency = 0.0

    def true_pose(self) -> np.ndarray:
        """Ground truth ``wMc`` (4x4), for the experiment logger and evaluation only."""
        return nadir(*self.pos, yaw=self.yaw)

    def image(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self.history is None:
            seen = self.true_pose()
        else:
            seen, self.last_latency = self.history.seen(self.time)
        self.world.time = self.time
        return self.world.frame(seen, self.time)

    def _ou(self, state: np.ndarray, std: float, tau: float, h: float) -> np.ndarray:
        if std <= 0:
            return state
        a = np.exp(-h / tau)
        return a * state + std * np.sqrt(1 - a * a) * self.rng.normal(size=3) * [1, 1, 0.3]

    def command(self, twist: np.ndarray, dt: float) -> None:
        """Apply the camera-frame twist ``[vx vy vz wx wy wz]`` (m/s, rad/s) for ``dt`` seconds."""
        if self.fault:
            return
        twist = np.asarray(twist, dtype=float)
        R = self.true_pose()[:3, :3]
        v_des = R @ twist[:3]  # world-frame desired velocity
        wz_des = float((R @ twist[3:])[2])
        # Proportional attitude approximation: tilt = c * v (rad), saturated.
        cy, sy = np.cos(self.yaw), np.sin(self.yaw)
        body = np.array([cy * v_des[0] + sy * v_des[1], -sy * v_des[0] + cy * v_des[1]])
        self.tilt = np.clip(self.c * body, -self.max_tilt, self.max_tilt)
        v_ss_body = G / self.mass * self.c * np.tan(self.tilt)  # steady state of Eq. 3.7
        n = max(1, int(np.ceil(dt / self.substep)))
        h = dt / n
        decay = np.exp(-h * self.c / self.mass)  # per body axis
        az = np.exp(-h / 0.1)
        for _ in range(n):
            cy, sy = np.cos(self.yaw), np.sin(self.yaw)
            vb = np.array([cy * self.v[0] + sy * self.v[1], -sy * self.v[0] + cy * self.v[1]])
            vb = v_ss_body + (vb - v_ss_body) * decay
            self.v[:2] = [cy * vb[0] - sy * vb[1], sy * vb[0] + cy * vb[1]]
            self.v[2] = v_des[2] + (self.v[2] - v_des[2]) * az
            self.wz = wz_des + (self.wz - wz_des) * az
            self.gust = self._ou(self.gust, self.wind_std, 1.0, h)
            self.drift = self._ou(self.drift, self.drift_std, 20.0, h)
            self.pos = self.pos + (self.v + self.gust + self.drift) * h
            self.yaw += self.wz * h
            self.time += h
            if self.history is not None:
                self.history.record(self.time, self.true_pose())
        if self.pos[2] < self.min_altitude:
            self.fault = f"crashed (altitude {self.pos[2]:.3f} m)"
