"""A robot link: camera frames in over TCP, velocity setpoints out over MAVLink (PX4/ArduPilot offboard).

The navigation stage talks to a :class:`LinkRobot`, which has the robot interface (``image()``,
``command(twist, dt)``, ``fault``) and no ground truth, so the same navigation code that drives the
simulated robots drives a vehicle at the other end of the sockets:

* **commands** — MAVLink 2 ``SET_POSITION_TARGET_LOCAL_NED`` (pymavlink), ``coordinate_frame =
  MAV_FRAME_BODY_NED`` (velocity in the body frame: x forward, y right, z down), ``type_mask`` =
  velocity + yaw rate (:data:`VELOCITY_YAW_RATE_MASK`), one per camera frame, plus a ``HEARTBEAT`` a
  second; sent over UDP (``udpout:HOST:PORT``, PX4's offboard port or a MAVLink router).
* **frames** — a framed stream on a TCP socket beside MAVLink (MAVLink has no image stream for this):
  each frame is a 28-byte little-endian header :data:`HEADER` ``magic b"SNIM", uint32 sequence,
  float64 time_s, uint16 width, uint16 height, uint8 encoding (0 mono8, 1 float32 grey with NaN for
  no data), 7 pad bytes`` followed by ``width * height`` pixels, row-major. On a vehicle a small
  bridge (a camera node, a GStreamer appsink) writes it.

Camera mount: a nadir camera whose image x axis points to the body's right and image y axis to the
body's back (image top = forward), so ``v_body = (-v_cy, v_cx, v_cz)`` and ``yaw_rate = w_cz`` (body z
down = optical axis): :func:`camera_to_body`. A missing frame for ``timeout_s`` (or a closed socket)
sets ``fault`` to a stated reason and the navigation ends there: never a hang.

* **telemetry** (optional, vehicle to ground on the same MAVLink link) — the autopilot's own estimates
  as the robot's sensors for the navigation's holds (:func:`servonav.servo.sensor_holds`):
  ``GLOBAL_POSITION_INT.relative_alt`` (mm above home; PX4 and ArduPilot both stream it) plus the
  home's height over the model's datum is the altimeter (``altitude()``), ``ATTITUDE`` roll and pitch
  under the camera mount above is the IMU (``gravity_direction()``). Each is opt-in on the ground side
  (a relative altitude means the model's height only when the user says where home is), and a reading
  older than ``timeout_s`` counts as none.

:class:`VehicleSim` is the other end for tests and dry runs: a simulated robot (the quadrotor of
:mod:`servonav.worlds.quadrotor`) that listens on both sockets, runs at the camera rate, applies each
setpoint for one camera period (a period without a new setpoint hovers) and streams its frames, with
the telemetry of the robot's own sensors where it has them (its IMU's gravity as ``ATTITUDE``, yaw
NaN: the robot has no compass; its altimeter as ``GLOBAL_POSITION_INT``, home on the datum, latitude
and longitude 0).
"""

from __future__ import annotations

import select
import socket
import struct
import threading
import time

import numpy as np

from .robots import altitude, gravity_direction

HEADER = struct.Struct("<4sIdHHB7x")
MAGIC = b"SNIM"
MONO8, FLOAT32 = 0, 1
# ignore position (1|2|4), acceleration (64|128|256) and yaw (1024): velocity + yaw rate
VELOCITY_YAW_RATE_MASK = 0b0000_0101_1100_0111
# telemetry (module doc): the message each of the robot's sensors travels as
TELEMETRY = {"GLOBAL_POSITION_INT": altitude, "ATTITUDE": gravity_direction}


def camera_to_body(u: np.ndarray) -> tuple[float, float, float, float]:
    """Camera twist ``[vx, vy, vz, wx, wy, wz]`` -> body FRD velocity ``(vx, vy, vz)`` and yaw rate."""
    u = np.asarray(u, dtype=float)
    return -u[1], u[0], u[2], u[5]


def body_to_camera(vx: float, vy: float, vz: float, yaw_rate: float) -> np.ndarray:
    """Inverse of :func:`camera_to_body` (roll and pitch rates 0)."""
    return np.array([vy, -vx, vz, 0.0, 0.0, yaw_rate])


def attitude_to_gravity(roll: float, pitch: float) -> np.ndarray:
    """Direction of gravity in the camera frame from the body's roll and pitch (rad, FRD body, NED
    world) under the module's camera mount (image x = body right, image y = body back)."""
    gb = np.array([-np.sin(pitch), np.sin(roll) * np.cos(pitch), np.cos(roll) * np.cos(pitch)])
    return np.array([gb[1], -gb[0], gb[2]])


def gravity_to_attitude(g: np.ndarray) -> tuple[float, float]:
    """Inverse of :func:`attitude_to_gravity`: ``(roll, pitch)`` (rad) of a camera-frame gravity."""
    g = np.asarray(g, dtype=float) / np.linalg.norm(g)
    gb = (-g[1], g[0], g[2])
    return float(np.arctan2(gb[1], gb[2])), float(-np.arcsin(np.clip(gb[0], -1.0, 1.0)))


def pack_frame(seq: int, t: float, img: np.ndarray, encoding: int = FLOAT32) -> bytes:
    """One framed image (header + pixels)."""
    h, w = img.shape
    data = (np.asarray(img, "<f4") if encoding == FLOAT32
            else np.clip(np.rint(np.nan_to_num(img)), 0, 255).astype(np.uint8))
    return HEADER.pack(MAGIC, seq, t, w, h, encoding) + data.tobytes()


def _recv_exact(sock: socket.socket, n: int, deadline: float) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("the image stream was closed by the vehicle")
        buf += chunk
    return bytes(buf)


def read_frame(sock: socket.socket, timeout_s: float) -> tuple[int, float, np.ndarray]:
    """``(sequence, time_s, image)`` of the next framed image; TimeoutError / ConnectionError."""
    deadline = time.monotonic() + timeout_s
    magic, seq, t, w, h, enc = HEADER.unpack(_recv_exact(sock, HEADER.size, deadline))
    if magic != MAGIC or enc not in (MONO8, FLOAT32):
        raise ConnectionError(f"not an image frame (magic {magic!r}, encoding {enc})")
    size = w * h * (4 if enc == FLOAT32 else 1)
    data = _recv_exact(sock, size, deadline)
    img = np.frombuffer(data, "<f4" if enc == FLOAT32 else np.uint8).reshape(h, w).astype(np.float32)
    return seq, t, img


def _connect(address: tuple[str, int], timeout_s: float, within_s: float) -> socket.socket:
    """A TCP connection to ``address``, retrying refused attempts for ``within_s`` seconds."""
    deadline = time.monotonic() + within_s
    while True:
        try:
            sock = socket.create_connection(address, timeout=timeout_s)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return sock
        except ConnectionRefusedError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


class LinkRobot:
    """The navigation's robot over a MAVLink + image-stream link (module doc).

    ``mavlink`` is a pymavlink connection string (``udpout:127.0.0.1:14540``), ``images`` the
    ``(host, port)`` of the vehicle's image stream; ``timeout_s`` bounds every wait for a frame and
    the age of a telemetry reading, ``connect_timeout_s`` the attempts to reach the image stream
    (refused connections are retried). ``altimeter``: the vehicle's relative altitude plus
    ``home_height_m`` (home's height over the model's datum, m) is the robot's altitude; ``imu``: its
    attitude's roll and pitch give gravity (module doc). ``telemetry`` counts what was received."""

    def __init__(self, mavlink: str, images: tuple[str, int], shape: tuple[int, int],
                 timeout_s: float = 2.0, target_system: int = 1, target_component: int = 1,
                 connect_timeout_s: float = 10.0, altimeter: bool = False, home_height_m: float = 0.0,
                 imu: bool = False) -> None:
        from pymavlink import mavutil

        self.mavutil, self.shape, self.timeout = mavutil, shape, float(timeout_s)
        self.target = (target_system, target_component)
        self.fault: str | None = None
        self.frames = self.commands = self.skipped = 0
        self.use_altimeter, self.home_height, self.use_imu = altimeter, float(home_height_m), imu
        self.telemetry = dict.fromkeys(TELEMETRY, 0)
        self._latest: dict[str, tuple[float, object]] = {}  # type -> (receipt time, message)
        self.t0 = time.monotonic()
        self._beat = -1.0
        self.mav = mavutil.mavlink_connection(mavlink, source_system=255, source_component=190)
        self.sock = _connect(images, self.timeout, connect_timeout_s)
        self.heartbeat()

    def heartbeat(self) -> None:
        m = self.mavutil.mavlink
        self.mav.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._beat = time.monotonic()

    def image(self):
        if self.fault:
            return None
        try:
            _, _, img = read_frame(self.sock, self.timeout)
            while select.select([self.sock], [], [], 0.0)[0]:  # a slow ground takes the newest frame
                _, _, img = read_frame(self.sock, self.timeout)
                self.skipped += 1
        except TimeoutError:
            self.fault = f"link lost: no image for {self.timeout:g} s"
            return None
        except (ConnectionError, OSError) as exc:
            self.fault = f"link lost: {exc}"
            return None
        if img.shape != self.shape:
            h, w = self.shape
            self.fault = f"image of {img.shape[1]}x{img.shape[0]} px, camera is {w}x{h}"
            return None
        self.frames += 1
        self._poll()
        return img, np.isfinite(img)

    def altitude(self) -> float | None:
        """The camera's height over the model's datum from the vehicle's relative altitude (m), or
        None: not asked for, or no reading within ``timeout_s``."""
        msg = self._fresh("GLOBAL_POSITION_INT") if self.use_altimeter else None
        return None if msg is None else msg.relative_alt / 1e3 + self.home_height

    def gravity_direction(self) -> np.ndarray | None:
        """Gravity in the camera frame from the vehicle's roll and pitch, or None: not asked for, or
        no reading within ``timeout_s``."""
        msg = self._fresh("ATTITUDE") if self.use_imu else None
        return None if msg is None else attitude_to_gravity(msg.roll, msg.pitch)

    def _poll(self) -> None:
        """Keep the newest telemetry message of each kind the vehicle sent."""
        try:
            while (msg := self.mav.recv_match(type=list(TELEMETRY), blocking=False)) is not None:
                kind = msg.get_type()
                self._latest[kind] = (time.monotonic(), msg)
                self.telemetry[kind] += 1
        except OSError:
            pass  # the frames' socket reports a lost link; telemetry just ages out

    def _fresh(self, kind: str):
        self._poll()
        got = self._latest.get(kind)
        return None if got is None or time.monotonic() - got[0] > self.timeout else got[1]

    def command(self, twist: np.ndarray, dt: float) -> None:
        if self.fault:
            return
        vx, vy, vz, yaw_rate = camera_to_body(twist)
        ms = int((time.monotonic() - self.t0) * 1e3) & 0xFFFFFFFF
        try:
            self.mav.mav.set_position_target_local_ned_send(
                ms, *self.target, self.mavutil.mavlink.MAV_FRAME_BODY_NED, VELOCITY_YAW_RATE_MASK,
                0, 0, 0, vx, vy, vz, 0, 0, 0, 0, yaw_rate)
            if time.monotonic() - self._beat > 1.0:
                self.heartbeat()
        except OSError as exc:
            self.fault = f"link lost: {exc}"
            return
        self.commands += 1

    def close(self) -> None:
        for c in (self.sock, self.mav):
            try:
                c.close()
            except OSError:
                pass


class VehicleSim:
    """A simulated vehicle behind the link: ``robot`` (``image``, ``command``, ``true_pose``) stepped
    at ``rate_hz`` (wall clock), ``dt`` seconds of robot time per camera period.

    Listens for MAVLink on ``udpin:HOST:PORT`` and serves frames on a TCP port (``image_port``; 0 picks
    a free one). ``drop_after`` frames: the link drops — ``drop="close"`` closes the sockets,
    ``drop="silent"`` stops sending and keeps them open (a radio out of range). ``stop()``
    ends it; ``join`` waits. Counters: ``frames_sent``, ``setpoints``, ``hover_periods``."""

    def __init__(self, robot, dt: float, rate_hz: float = 30.0, host: str = "127.0.0.1",
                 mav_port: int = 0, image_port: int = 0, drop_after: int | None = None,
                 drop: str = "close", accept_timeout_s: float = 5.0) -> None:
        from pymavlink import mavutil

        self.robot, self.dt, self.period = robot, float(dt), 1.0 / float(rate_hz)
        self.drop_after, self.drop = drop_after, drop
        self.frames_sent = self.setpoints = self.hover_periods = 0
        self.server = socket.create_server((host, image_port))
        self.server.settimeout(accept_timeout_s)
        self.image_address = self.server.getsockname()
        if mav_port == 0:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind((host, 0))
                mav_port = s.getsockname()[1]
        self.mavlink_address = f"udpout:{host}:{mav_port}"  # what the ground side connects to
        self.mav = mavutil.mavlink_connection(f"udpin:{host}:{mav_port}", source_system=1,
                                              source_component=1)
        self._stop = threading.Event()
        self.error: str | None = None
        self.thread = threading.Thread(target=self._run, name="vehicle-sim", daemon=True)

    def start(self) -> VehicleSim:
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float | None = None) -> None:
        self.thread.join(timeout)

    def _latest_setpoint(self) -> np.ndarray | None:
        u = None
        while True:
            msg = self.mav.recv_match(blocking=False)
            if msg is None:
                return u
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                if msg.coordinate_frame != 8 or msg.type_mask != VELOCITY_YAW_RATE_MASK:
                    continue  # only body-frame velocity setpoints are understood here
                u = body_to_camera(msg.vx, msg.vy, msg.vz, msg.yaw_rate)
                self.setpoints += 1

    @property
    def streams(self) -> list[str]:
        """The telemetry messages it streams: those of the sensors its robot has."""
        return [kind for kind, read in TELEMETRY.items() if read(self.robot) is not None]

    def _send_telemetry(self, t: float) -> None:
        """The robot's IMU and altimeter, where it has them, as the autopilot would stream them."""
        ms = int(t * 1e3) & 0xFFFFFFFF
        g = gravity_direction(self.robot)
        if g is not None:
            self.mav.mav.attitude_send(ms, *gravity_to_attitude(g), float("nan"), 0.0, 0.0, 0.0)
        h = altitude(self.robot)
        if h is not None:
            mm = int(round(h * 1e3))
            self.mav.mav.global_position_int_send(ms, 0, 0, mm, mm, 0, 0, 0, 65535)

    def _run(self) -> None:
        try:
            conn, _ = self.server.accept()
        except OSError as exc:
            self.error = f"no ground station connected: {exc}"
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        seq, t, nxt = 0, 0.0, time.monotonic()
        try:
            while not self._stop.is_set():
                if self.drop_after is not None and self.frames_sent >= self.drop_after:
                    if self.drop == "silent":
                        self._stop.wait()
                    break
                frame = self.robot.image()
                if frame is not None:
                    conn.sendall(pack_frame(seq, t, frame[0]))
                    self.frames_sent += 1
                    self._send_telemetry(t)
                seq += 1
                nxt += self.period
                time.sleep(max(0.0, nxt - time.monotonic()))
                u = self._latest_setpoint()
                if u is None:
                    self.hover_periods += 1
                    u = np.zeros(6)
                self.robot.command(u, self.dt)
                t += self.dt
        except OSError as exc:
            self.error = f"link closed by the ground: {exc}"
        finally:
            conn.close()
            self.server.close()
            self.mav.close()
