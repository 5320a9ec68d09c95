"""MCAP logs of servo runs with ROS 2 message schemas (Foxglove Studio, rosbags, ``ros2 bag`` read them).

Written with ``mcap`` + ``mcap-ros2-support`` (CDR encoding, ``ros2msg`` schemas; extra ``robot``).
Topics, stamped with the robot's time (the sum of the command periods since the start, from a zero
epoch):

- ``/camera/image`` (``sensor_msgs/msg/Image``): every frame the robot delivered (mono8; no data 0)
- ``/camera/desired`` (``sensor_msgs/msg/Image``): the desired image, once per memory element reached
- ``/cmd_vel`` (``geometry_msgs/msg/TwistStamped``): every command, camera frame (``frame_id`` camera)
- ``/true_pose`` (``geometry_msgs/msg/PoseStamped``): the true camera pose at the start and after every
  command (``frame_id`` map)
- ``/cost`` (``std_msgs/msg/Float64``): the per-iteration photometric cost, at the iteration's image
- ``/memory_index`` (``std_msgs/msg/Int32``): the per-iteration memory element
- ``/altitude`` (``std_msgs/msg/Float64``) and ``/gravity`` (``geometry_msgs/msg/Vector3Stamped``,
  ``frame_id`` camera): the robot's altimeter and IMU as the navigation read them (its holds), once
  per instant read; absent where the robot has neither or nothing read them

``frame_id`` ``map`` is the mission's local frame (see ``frame`` in the output JSON: X east, Y north, Z
up, metres from ``frame.origin`` in ``frame.crs``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .geometry import rotation_from_thetau
from .robots import altitude, gravity_direction

_SEP = "\n" + "=" * 80 + "\n"
_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_VEC3 = "float64 x\nfloat64 y\nfloat64 z\n"
_QUAT = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"


def _msgdef(main: str, *deps: tuple[str, str]) -> str:
    """A ROS 2 message definition with its dependencies, concatenated as ``ros2 bag`` stores them."""
    return main + "".join(f"{_SEP}MSG: {name}\n{text}" for name, text in deps)


HEADER_DEPS = (("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME))
SCHEMAS = {
    "sensor_msgs/msg/Image": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
        "uint32 step\nuint8[] data\n", *HEADER_DEPS),
    "geometry_msgs/msg/TwistStamped": _msgdef(
        "std_msgs/Header header\nTwist twist\n", *HEADER_DEPS,
        ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular\n"), ("geometry_msgs/Vector3", _VEC3)),
    "geometry_msgs/msg/PoseStamped": _msgdef(
        "std_msgs/Header header\nPose pose\n", *HEADER_DEPS,
        ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
        ("geometry_msgs/Point", _VEC3), ("geometry_msgs/Quaternion", _QUAT)),
    "geometry_msgs/msg/Vector3Stamped": _msgdef(
        "std_msgs/Header header\nVector3 vector\n", *HEADER_DEPS, ("geometry_msgs/Vector3", _VEC3)),
    "std_msgs/msg/Float64": "float64 data\n",
    "std_msgs/msg/Int32": "int32 data\n",
}
TOPICS = {
    "/camera/image": "sensor_msgs/msg/Image",
    "/camera/desired": "sensor_msgs/msg/Image",
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/true_pose": "geometry_msgs/msg/PoseStamped",
    "/cost": "std_msgs/msg/Float64",
    "/memory_index": "std_msgs/msg/Int32",
    "/altitude": "std_msgs/msg/Float64",
    "/gravity": "geometry_msgs/msg/Vector3Stamped",
}


def unavailable_reason() -> str | None:
    """None when the MCAP writer is installed, else what to install."""
    try:
        import mcap_ros2.writer  # noqa: F401
    except ImportError:
        return "MCAP logs need the mcap and mcap-ros2-support packages: pip install 'servonav[robot]'"
    return None


def _stamp(t: float) -> dict:
    sec = int(np.floor(t))
    return {"sec": sec, "nanosec": int(round((t - sec) * 1e9)) % 1_000_000_000}


def image_msg(img: np.ndarray, t: float, frame_id: str = "camera") -> dict:
    """``sensor_msgs/Image`` (mono8) of a grey float image; NaN (no data) becomes 0."""
    a = np.nan_to_num(np.asarray(img, dtype=np.float32), nan=0.0)
    u8 = np.clip(np.rint(a), 0, 255).astype(np.uint8)
    h, w = u8.shape
    return {"header": {"stamp": _stamp(t), "frame_id": frame_id}, "height": h, "width": w,
            "encoding": "mono8", "is_bigendian": 0, "step": w, "data": u8.tobytes()}


def display_range(img: np.ndarray) -> np.ndarray:
    """A grey image as is when its values lie in [0, 255], else stretched to it (e.g. a GZN memory)."""
    a = np.asarray(img, dtype=np.float32)
    finite = a[np.isfinite(a)]
    if finite.size == 0 or (finite.min() >= 0.0 and finite.max() <= 255.0):
        return a
    lo, hi = float(finite.min()), float(finite.max())
    return (a - lo) * np.float32(255.0 / max(hi - lo, 1e-12))


def pose_msg(pose: Sequence[float], t: float) -> dict:
    """``geometry_msgs/PoseStamped`` of a pose 6-vector ``[x, y, z, θu]`` in the map frame."""
    from scipy.spatial.transform import Rotation

    p = np.asarray(pose, dtype=float)
    q = Rotation.from_matrix(rotation_from_thetau(p[3:6])).as_quat()  # x, y, z, w
    return {"header": {"stamp": _stamp(t), "frame_id": "map"},
            "pose": {"position": dict(zip("xyz", map(float, p[:3]), strict=True)),
                     "orientation": dict(zip("xyzw", map(float, q), strict=True))}}


def twist_msg(u: Sequence[float], t: float) -> dict:
    """``geometry_msgs/TwistStamped`` of a camera-frame twist ``[vx, vy, vz, wx, wy, wz]``."""
    u = [float(v) for v in u]
    return {"header": {"stamp": _stamp(t), "frame_id": "camera"},
            "twist": {"linear": dict(zip("xyz", u[:3], strict=True)),
                      "angular": dict(zip("xyz", u[3:], strict=True))}}


def vector_msg(v: Sequence[float], t: float, frame_id: str = "camera") -> dict:
    """``geometry_msgs/Vector3Stamped`` of ``v`` (3,)."""
    return {"header": {"stamp": _stamp(t), "frame_id": frame_id},
            "vector": dict(zip("xyz", (float(x) for x in v), strict=True))}


@contextmanager
def recording(path: str | Path | None) -> Iterator[McapRecorder | None]:
    """The recorder of ``--mcap FILE`` (None without it) for the block: a log the block did not
    :meth:`~McapRecorder.finish` (an error, or a signal while it was written) is removed on the way
    out, never left half-written. A missing package is bad input (exit 2)."""
    if path is None:
        yield None
        return
    from .mission import MissionError

    reason = unavailable_reason()
    if reason:
        raise MissionError("--mcap", "", reason)
    rec = McapRecorder(path)
    try:
        yield rec
    finally:
        rec.abort()


class McapRecorder:
    """Records a run: :meth:`wrap` the robot (frames, commands, true poses as they happen), then
    :meth:`finish` with the per-iteration costs and memory indices and the desired images."""

    def __init__(self, path: str | Path) -> None:
        reason = unavailable_reason()
        if reason:
            raise RuntimeError(reason)
        from mcap_ros2.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp")
        self._file = open(self._tmp, "wb")  # noqa: SIM115 (closed in finish)
        try:
            self._writer = Writer(self._file)
            self._schemas = {name: self._writer.register_msgdef(name, text)
                             for name, text in SCHEMAS.items()}
        except BaseException:  # a signal (or a write error) while the header is written: nothing left
            self.abort()
            raise
        self.time = 0.0
        self.iteration_times: list[float] = []  # robot time of every image() call
        self.counts = dict.fromkeys(TOPICS, 0)

    def write(self, topic: str, msg: dict, t: float) -> None:
        ns = int(round(t * 1e9))
        self._writer.write_message(topic, self._schemas[TOPICS[topic]], msg, log_time=ns, publish_time=ns)
        self.counts[topic] += 1

    def wrap(self, robot, truth: Callable[[], np.ndarray] | None = None):
        """The robot seen through the recorder (same interface; ``true_pose`` forwarded)."""
        return _RecordingRobot(robot, self, truth)

    def abort(self) -> None:
        """Close and remove the log of a run that recorded nothing worth keeping (after
        :meth:`finish`, nothing: the log is in place)."""
        if not self._file.closed:
            self._file.close()
        self._tmp.unlink(missing_ok=True)

    def finish(self, costs: Sequence[float] = (), memory_index: Sequence[int] = (),
               desired: Callable[[int], np.ndarray] | None = None) -> dict[str, int]:
        """Write the per-iteration cost and memory index (iteration ``k`` at the time of its image)
        and the desired image of every element when it is first reached; close the file (renamed
        into place: never a half-written log). Returns the message count per topic."""
        times = self.iteration_times or [0.0]
        last = None
        for k, c in enumerate(costs):
            t = times[min(k, len(times) - 1)]
            self.write("/cost", {"data": float(c)}, t)
            if k < len(memory_index):
                i = int(memory_index[k])
                self.write("/memory_index", {"data": i}, t)
                if desired is not None and i != last:
                    self.write("/camera/desired", image_msg(display_range(desired(i)), t, "desired"), t)
                last = i
        if desired is not None and not len(memory_index):
            self.write("/camera/desired", image_msg(display_range(desired(0)), 0.0, "desired"), 0.0)
        self._writer.finish()
        self._file.close()
        self._tmp.replace(self.path)
        return dict(self.counts)

    def written(self) -> str:
        """The line a command prints for its finished log: messages and the topics that carry them."""
        used = {t: c for t, c in self.counts.items() if c}
        return f"wrote {self.path} ({sum(used.values())} messages on {len(used)} topics: {', '.join(used)})"


class _RecordingRobot:
    def __init__(self, robot, rec: McapRecorder, truth) -> None:
        self.robot, self.rec = robot, rec
        self.truth = truth or getattr(robot, "true_pose", None)
        self._logged: dict[str, float] = {}
        self._pose()

    def _pose(self) -> None:
        if self.truth is not None:
            from .geometry import matrix_to_pose

            self.rec.write("/true_pose", pose_msg(matrix_to_pose(self.truth()), self.rec.time), self.rec.time)

    def __getattr__(self, name):  # fault, true_pose, notify, ...: the robot's own
        return getattr(self.robot, name)

    def altitude(self) -> float | None:
        return self._sensor("/altitude", altitude, lambda h: {"data": float(h)})

    def gravity_direction(self) -> np.ndarray | None:
        return self._sensor("/gravity", gravity_direction, lambda g: vector_msg(g, self.rec.time))

    def _sensor(self, topic: str, read: Callable, message: Callable):
        """The robot's reading by ``read``, logged on ``topic`` once per instant (a sensor read twice
        is logged once)."""
        value = read(self.robot)
        if value is not None and self._logged.get(topic) != self.rec.time:
            self._logged[topic] = self.rec.time
            self.rec.write(topic, message(value), self.rec.time)
        return value

    def image(self):
        self.rec.iteration_times.append(self.rec.time)
        frame = self.robot.image()
        if frame is not None:
            self.rec.write("/camera/image", image_msg(frame[0], self.rec.time), self.rec.time)
        return frame

    def command(self, twist, dt: float) -> None:
        self.robot.command(twist, dt)
        self.rec.write("/cmd_vel", twist_msg(twist, self.rec.time), self.rec.time)
        self.rec.time += float(dt)
        self._pose()
