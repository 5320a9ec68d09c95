"""The ``servonav`` command line. Each subcommand lives in ``servonav.apps.<name>``.

Exit codes: 0 success (a mission that ran but failed says so in its JSON), 2 bad input (one line on
stderr naming file, key and reason; also an output folder that cannot be written, checked before any
work, and a run out of memory), 1 internal error (also worker processes stuck past their deadline),
130 interrupted (SIGINT), 143 terminated (SIGTERM). An interrupted or terminated command stops its
worker processes and leaves no half-written output.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import re
import signal
import sys
import tempfile
import traceback
import warnings
from contextlib import contextmanager
from pathlib import Path

from . import __version__
from .errors import InputError, MissionWarning, Terminated
from .mission import MissionError
from .navigation import SWITCHING

COMMANDS: dict[str, str] = {
    "demo": "Run the whole PNS mission (plan, then hybrid navigation) on the shipped demo scene.",
    "servo": "Run one positioning task (virtual, hybrid or real configuration).",
    "domain": "Evaluate the convergence domain around the centre of the first two goals.",
    "plan": "SNA path-planning stage: A* over the kinggraph, verified edges, visual memory.",
    "navigate": "SNA navigation stage: servo through the visual memory in the world.",
    "teach": "PT&R teach: straight-line visual memory with the GZN selection criterion.",
    "repeat": "PT&R repeat: hybrid GZN navigation with the update criterion (round trips).",
    "replay": "Replay recorded frames through the navigation stage (open loop): commands, cost, element.",
    "fly": "Navigate a vehicle over the robot link: frames in over TCP, MAVLink velocity setpoints out.",
    "vehicle": "Simulated vehicle behind the robot link (the [world] robot), for dry runs of fly.",
    "report": "Gather the figures and JSON of an output folder into one report.html.",
}


def _mission_arg(p: argparse.ArgumentParser, what: str = "MISSION") -> None:
    p.add_argument("mission", metavar=f"{what}.toml",
                   help=f"{what.lower()} file (TOML; servonav demo writes an example in OUT/input/)")


def _mcap_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mcap", metavar="FILE", default=None,
                   help="also record an MCAP log (ROS 2 messages: images, commands, true pose, cost)")


def _learn_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--learn", action="store_true",
                   help="also write OUT/memory: the input memory plus the views this run saw where each "
                   "element was accepted, as experiences (only from a run that completed its memory)")
    p.add_argument("--date", default=None, help="the date of this run, for the experiences' provenance "
                   "(default: now)")


def _memory_args(p: argparse.ArgumentParser, switching_help: str | None = None, by: str = "plan") -> None:
    """``--memory`` (a memory folder written by ``by``) and ``--switching`` (the memory access;
    default: ``[servo] switching``)."""
    p.add_argument("--memory", required=True, help=f"visual memory folder written by {by}")
    p.add_argument("--switching", choices=SWITCHING, default=None, help=switching_help)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="servonav",
        description="Localization-free visual navigation from a prior model of the scene (SNA/PNS/PT&R).",
    )
    parser.add_argument("--version", action="version", version=f"servonav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add(name: str, written: str | None = None, what: str | None = "MISSION") -> argparse.ArgumentParser:
        """The subcommand ``name``: its ``WHAT.toml`` argument and ``--out`` (where ``written`` goes)."""
        p = sub.add_parser(name, help=COMMANDS[name], description=COMMANDS[name])
        if what is not None:
            _mission_arg(p, what)
        if written is not None:
            p.add_argument("--out", required=True, help=f"output folder, where it writes {written}")
        return p

    p = add("demo", what=None)
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--quick", action="store_true", help="smaller mission, for a smoke test")

    p = add("servo", "servo.json", "TASK")
    p.add_argument("--config", choices=("virtual", "hybrid", "real"), default="virtual",
                   help="virtual: model only; hybrid: world images to a model target; real: both world")
    _mcap_arg(p)

    p = add("domain", "domain.json")
    p.add_argument("--config", choices=("virtual", "hybrid", "real"), default="virtual",
                   help="virtual: model only; hybrid: robot in the world to model images; real: world "
                        "images to world images (thesis Table 6.1)")
    p.add_argument("--dof", default=None, help="override [servo] dof (2, 4, 6 or names)")

    add("plan", "memory/, plan.json and plan.geojson (routes/ and routes.json for a route network)")

    p = add("navigate", "navigation.json")
    _memory_args(p, "memory access: velocity = |u| < eps_v (thesis Eq. 4.5); error = cost < eps_e "
                 "(PT&R); cost/blend = look-ahead switch without stopping (default: [servo])")
    _mcap_arg(p)
    _learn_args(p)

    p = add("replay", "replay.json")
    _memory_args(p, "memory access criterion (default: [servo] switching)")
    p.add_argument("--frames", required=True,
                   help="recorded frames: a folder of images (optional times.csv) or an MCAP file")
    p.add_argument("--topic", default="/camera/image", help="image topic of an MCAP file")

    p = add("fly", "navigation.json")
    _memory_args(p)
    p.add_argument("--mavlink", required=True, type=mavlink_url,
                   help="pymavlink connection, e.g. udpout:127.0.0.1:14540")
    p.add_argument("--images", required=True, help="HOST:PORT of the vehicle's framed image stream (TCP)")
    p.add_argument("--timeout", type=positive_seconds, default=2.0,
                   help="seconds without a frame = link lost")
    p.add_argument("--altimeter", action="store_true",
                   help="the vehicle's relative altitude (GLOBAL_POSITION_INT) as the altimeter of the "
                   "navigation's altitude hold")
    p.add_argument("--home-height", type=finite_float, default=0.0,
                   help="with --altimeter: height of the vehicle's home over the model's plane (m)")
    p.add_argument("--imu", action="store_true",
                   help="the vehicle's roll and pitch (ATTITUDE) as the IMU of the navigation's holds "
                   "(a camera fixed nadir on the body)")
    _mcap_arg(p)

    p = add("vehicle", "vehicle.json")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--mavlink-port", type=port, default=14540, help="UDP port for MAVLink setpoints")
    p.add_argument("--image-port", type=port, default=5600, help="TCP port of the image stream")
    p.add_argument("--rate", type=positive_rate, default=30.0,
                   help="camera frames per second (wall clock)")
    p.add_argument("--wait", type=positive_seconds, default=60.0,
                   help="seconds to wait for the ground station")
    p.add_argument("--seconds", type=positive_seconds, default=None,
                   help="stop after this long (default: when "
                   "the ground station disconnects)")

    add("teach", "memory/ and teach.json")

    p = add("repeat", "navigation.json")
    p.add_argument("--memory", required=True, help="visual memory folder written by teach")
    p.add_argument("--round-trip", action="store_true", help="go to the last goal and come back")
    _mcap_arg(p)
    _learn_args(p)

    p = add("report", what=None)
    p.add_argument("dir", help="an output folder of demo/plan/navigate/servo/teach/repeat")
    return parser


def _raise_terminated(signum, frame) -> None:
    raise Terminated


@contextmanager
def _sigterm_unwinds():
    """SIGTERM raises :class:`Terminated` in the main thread for the duration of the block."""
    try:
        old = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def finite_float(text: str) -> float:
    """An argparse type: a finite number (``nan``, ``inf`` refused)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def positive_seconds(text: str) -> float:
    """An argparse type: a duration in seconds, finite and above zero."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected seconds above 0, got {text!r}")
    return v


MAX_RATE = 1000.0  # frames per second a simulated camera may be asked for


def positive_rate(text: str) -> float:
    """An argparse type: frames per second in (0, MAX_RATE]."""
    v = finite_float(text)
    if not 0 < v <= MAX_RATE:
        raise argparse.ArgumentTypeError(f"expected frames per second in (0, {MAX_RATE:g}], got {text!r}")
    return v


def port(text: str) -> int:
    """An argparse type: a TCP/UDP port 0..65535 (0: a free one, said when the vehicle starts)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= v < 65536:
        raise argparse.ArgumentTypeError(f"expected a port in 0..65535 (0: a free one), got {text!r}")
    return v


_MAVLINK = re.compile(r"^(udpin|udpout|udp|udpbcast|tcp|tcpin):([^:\s]+):(\d{1,5})$")


def mavlink_url(text: str) -> str:
    """An argparse type: a pymavlink connection, ``udpin|udpout|udp|udpbcast|tcp|tcpin:HOST:PORT``, or
    a serial device that exists (``/dev/ttyACM0`` or ``/dev/ttyACM0,57600``; needs pyserial)."""
    m = _MAVLINK.match(text)
    if m:
        if not 0 < int(m.group(3)) < 65536:
            raise argparse.ArgumentTypeError(f"port {m.group(3)} of {text!r} is not in 1..65535")
        return text
    device = text.split(",")[0]
    if text.strip() and Path(device).exists() and not Path(device).is_dir():
        try:
            import serial  # noqa: F401 - pymavlink opens a serial device with pyserial
        except ImportError:
            raise argparse.ArgumentTypeError(f"{device} is a serial device: pymavlink needs pyserial "
                                             "for it (pip install pyserial)") from None
        return text
    raise argparse.ArgumentTypeError(f"expected udpin|udpout|udp|udpbcast|tcp|tcpin:HOST:PORT or a serial "
                                     f"device that exists, got {text!r}")


def check_out(value: str) -> Path:
    """The ``--out`` folder, refused before any work when it cannot be a writable folder."""
    if not value.strip():
        raise MissionError("--out", "", "empty output folder name")
    out = Path(value)
    if out.exists() and not out.is_dir():
        raise MissionError(out, "--out", "exists and is not a folder")
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    probe = probe if probe.exists() else Path.cwd()
    if not probe.is_dir():
        raise MissionError(out, "--out", f"{probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise MissionError(out, "--out", f"folder {probe} is not writable")
    try:  # proven by writing (root passes os.access where /proc, a read-only mount, refuses)
        fd, name = tempfile.mkstemp(prefix=".servonav-probe-", dir=probe)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise MissionError(out, "--out", f"cannot write in {probe} ({exc.strerror or exc})") from None
    return out


def _one_line_warnings(command: str):
    """``showwarning`` printing servonav's own warnings as one line; others go to the previous one."""
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, MissionWarning):
            print(f"servonav {command}: warning: {message}", file=sys.stderr)
        else:
            previous(message, category, filename, lineno, file, line)

    return show


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cmd = args.command
    try:
        with _sigterm_unwinds(), warnings.catch_warnings():
            warnings.showwarning = _one_line_warnings(cmd)
            if getattr(args, "out", None) is not None:
                check_out(args.out)
            module = importlib.import_module(f"servonav.apps.{cmd}")
            return int(module.run(args) or 0)
    except MissionError as exc:
        print(f"servonav {cmd}: error: {exc}", file=sys.stderr)
        return 2
    except InputError as exc:  # a setting a root did not name the file of: the mission's
        where = getattr(args, "mission", None)
        print(f"servonav {cmd}: error: {exc.in_file(where) if where else exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"servonav {cmd}: error: out of memory (reduce camera width/height, planning.workers or "
              "the scene size)", file=sys.stderr)
        return 2
    except OSError as exc:  # an output folder that cannot be created or written, a full disk, ...
        where = exc.filename or ""
        print(f"servonav {cmd}: error: {where}{': ' if where else ''}{exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"servonav {cmd}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"servonav {cmd}: terminated", file=sys.stderr)
        return 143
    except Exception as exc:  # an internal error: say so, keep the trace for developers
        from .planning.parallel import WorkerError

        if os.environ.get("SERVONAV_DEBUG"):
            traceback.print_exc()
        kind = "error" if isinstance(exc, WorkerError) else "internal error"
        print(f"servonav {cmd}: {kind}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
