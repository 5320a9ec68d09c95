"""Replay of recorded flights: the navigation stage, open loop, on recorded frames.

The recorded frames stand in for the robot's camera (:class:`ReplayRobot`): every ``image()`` is the
next recorded frame and every ``command(u, dt)`` is logged, not executed, so the one navigation stage
(:func:`~servonav.navigation.hybrid_servo_navigation`, the mission's switching criterion and settings)
says per frame which memory element it would servo to, the photometric cost and the twist it would
have sent. It is how a flight log is evaluated before flying with servonav in the loop.

Frames come from a folder of images (sorted by name; times from a ``times.csv`` of ``file,seconds``
lines when present, else frame index x ``[servo] dt``) or from an MCAP file with a
``sensor_msgs/msg/Image`` topic (its header stamps), see :func:`read_frames`.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .outcome import element_text
from .scene import SceneError, read_texture, to_grey

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


class FramesError(ValueError):
    """Recorded frames that cannot be read (the message names the file and the reason)."""


@dataclass(frozen=True)
class Frame:
    """A recorded frame: time (s from the first), grey image ``(H, W)`` float32, its name."""

    time_s: float
    image: np.ndarray
    name: str


def read_frames(path: str | Path, topic: str = "/camera/image", dt: float = 1.0) -> Iterator[Frame]:
    """Frames of a folder of images or of an MCAP file's ``topic`` (lazily, in time order)."""
    path = Path(path)
    if path.is_dir():
        return _folder_frames(path, dt)
    if path.suffix.lower() == ".mcap" and path.is_file():
        return _mcap_frames(path, topic)
    raise FramesError(f"{path}: not a folder of images nor an .mcap file")


def _folder_frames(path: Path, dt: float) -> Iterator[Frame]:
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise FramesError(f"{path}: no image files ({', '.join(IMAGE_SUFFIXES)})")
    times: dict[str, float] = {}
    table = path / "times.csv"
    if table.is_file():
        with open(table, newline="") as f:
            for k, row in enumerate(csv.reader(f)):
                if not row or row[0].strip().startswith("#") or (k == 0 and row[0].strip() == "file"):
                    continue
                try:
                    t = float(row[1])
                except (IndexError, ValueError):
                    raise FramesError(f"{table}: line {k + 1}: expected 'file,seconds'") from None
                if not np.isfinite(t):
                    raise FramesError(f"{table}: line {k + 1}: time {row[1].strip()!r} is not a finite "
                                      "number of seconds")
                times[row[0].strip()] = t
    t0 = prev = None
    for k, p in enumerate(files):
        t = times.get(p.name, k * dt)
        if prev is not None and t < prev:
            raise FramesError(f"{table}: {p.name}: time {t:g} s is before the previous frame's {prev:g} s "
                              "(frames are taken in name order)")
        t0, prev = (t if t0 is None else t0), t
        try:
            grey, _ = read_texture(p)
        except SceneError as exc:
            raise FramesError(str(exc)) from None
        yield Frame(t - t0, grey, p.name)


IMAGE_SCHEMA = "sensor_msgs/msg/Image"


def _mcap_frames(path: Path, topic: str) -> Iterator[Frame]:
    try:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise FramesError("reading MCAP needs mcap and mcap-ros2-support: pip install 'servonav[robot]'"
                          ) from None
    with open(path, "rb") as f:
        t0 = None
        found = False
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            messages = reader.iter_decoded_messages(topics=[topic])
            while True:
                try:
                    schema, _channel, message, msg = next(messages)
                except StopIteration:
                    break
                if schema is None or schema.name != IMAGE_SCHEMA:
                    raise FramesError(f"{path}: topic {topic} carries "
                                      f"{'no schema' if schema is None else schema.name}, not "
                                      f"{IMAGE_SCHEMA} (choose the camera topic with --topic)")
                found = True
                stamp = msg.header.stamp
                t = (stamp.sec + stamp.nanosec * 1e-9 if (stamp.sec or stamp.nanosec)
                     else message.log_time * 1e-9)
                t0 = t if t0 is None else t0
                yield Frame(t - t0, image_from_msg(msg, path), f"{topic}#{message.sequence or 0}")
        except FramesError:
            raise
        except Exception as exc:  # noqa: BLE001 - anything an untrusted file makes the decoders raise
            why = " ".join(str(exc).split())[:200] or "it ends before its last record"  # one line
            raise FramesError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {why})") from None
        if not found:
            raise FramesError(f"{path}: no message on topic {topic}")


_ENCODINGS = {"mono8": (np.uint8, 1), "8uc1": (np.uint8, 1), "mono16": (np.uint16, 1),
              "16uc1": (np.uint16, 1),
              "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
              "32fc1": (np.float32, 1)}


def image_from_msg(msg, where: str | Path = "image") -> np.ndarray:
    """Grey float32 image of a decoded ``sensor_msgs/Image`` (mono8/16, rgb8, bgr8, rgba8, 32FC1)."""
    enc = str(msg.encoding).lower()
    if enc not in _ENCODINGS:
        raise FramesError(f"{where}: unsupported image encoding {msg.encoding!r}")
    dtype, ch = _ENCODINGS[enc]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)
    a = raw[:, : msg.width * ch * dt.itemsize].copy().view(dt).reshape(msg.height, msg.width, ch)
    if enc.startswith("bgr"):
        a = a[..., [2, 1, 0] + ([3] if ch == 4 else [])]
    a = a[..., 0] if ch == 1 else a
    if enc == "32fc1":
        return np.ascontiguousarray(a, dtype=np.float32)
    return to_grey(a.astype(a.dtype.newbyteorder("=")))


@dataclass
class ReplayRobot:
    """A robot whose camera plays recorded frames and whose commands are only logged (open loop).

    ``fault`` is set once the frames run out, which ends the navigation with that reason."""

    frames: Iterator[Frame]
    shape: tuple[int, int]
    current: Frame | None = None
    log: list[dict] = field(default_factory=list)
    fault: str | None = None

    def image(self):
        try:
            self.current = next(self.frames)
        except StopIteration:
            self.fault = f"recorded frames exhausted after {len(self.log)} frames"
            self.current = None
            return None
        img = self.current.image
        if img.shape != self.shape:
            raise FramesError(f"{self.current.name}: frame of {img.shape[1]}x{img.shape[0]} px but the "
                              f"[camera] is {self.shape[1]}x{self.shape[0]}")
        return img, np.isfinite(img)

    def command(self, twist: np.ndarray, dt: float) -> None:
        if self.current is not None:
            self.log.append({"frame": self.current.name, "time_s": self.current.time_s,
                             "command": np.asarray(twist, dtype=float).tolist()})


def replay_frames(memory, frames: Iterator[Frame], camera, settings, access) -> dict:
    """Run the navigation stage through ``memory`` on ``frames`` (open loop): the ``camera`` the
    memory was made with, the servo ``settings``, the memory ``access``
    (:class:`~servonav.navigation.MemoryAccess`).

    Returns the ``replay.json`` dictionary: per evaluated frame its time, command (camera-frame twist,
    m/s and rad/s), cost and memory element, and the navigation's outcome (``completed`` when memory
    access reached the last element on these frames)."""
    from .navigation import hybrid_servo_navigation

    robot = ReplayRobot(frames, camera.shape)
    costs: list[tuple[float, int]] = []
    res = hybrid_servo_navigation(
        robot, memory, camera, settings, switching=access,
        max_iterations=None, lost_ratio=None,
        on_iteration=lambda k, index, c, u: costs.append((float(c), int(index))))
    rows = [r | {"cost": c, "memory_index": i} for r, (c, i) in zip(robot.log, costs, strict=False)]
    reason, outcome = res.reason, res.outcome.value
    if robot.fault and not res.completed:  # the log ended: not a fault of any robot
        at = costs[-1][1] if costs else 0
        reason = (f"every recorded frame used ({len(robot.log)} frames) at {element_text(at, len(memory))}, "
                  "before the memory was completed")
        outcome = "frames_exhausted"
    return {"frames_evaluated": len(rows), "completed": bool(res.completed), "reason": reason,
            "outcome": outcome,
            "memory_updates": int(res.memory_updates), "switching": access.name,
            "memory_size": len(memory), "memory_poses": [np.asarray(p, float).tolist() for p in memory.poses],
            "frames": rows}
