"""Fuzzing the newer surfaces (hypothesis): the options of ``replay``, ``fly`` and ``vehicle``, the
bytes of an MCAP log, and ``[[routes]]`` tables. Whatever the input: exit code 0 or 2 (one line naming
the option, key or file), never 1, never a traceback, within a bounded time. Each example runs the
command in this process (no interpreter start), so the counts stay cheap."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import time
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from servonav.cli import main  # noqa: E402
from servonav.mission import MissionError, load_mission  # noqa: E402

HERE = Path(__file__).resolve().parent
DATA = HERE.parents[0] / "src" / "servonav" / "data"
THESIS_QUICK = HERE / "data" / "thesis_quick.toml"
EXAMPLES = int(os.environ.get("SERVONAV_FUZZ_EXAMPLES", "12"))
BOUND_S = 30.0  # one example's time bound
FUZZ = dict(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
            suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def run(args: list[str]) -> tuple[int, str]:
    """``main(args)`` in this process: its exit code (argparse's included) and its stderr."""
    err = io.StringIO()
    t0 = time.monotonic()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(args)
        except SystemExit as exc:  # argparse refusing an option
            rc = exc.code
    assert time.monotonic() - t0 < BOUND_S, args
    return rc, err.getvalue()


def contract(rc: int, err: str) -> None:
    assert "Traceback" not in err and "internal error" not in err, err
    assert rc in (0, 2), (rc, err)
    if rc == 2:
        assert len([line for line in err.strip().splitlines() if "error:" in line]) == 1, err


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz-surfaces")
    for tex in ("demo.png", "demo_newer.png"):
        shutil.copy(DATA / tex, d / tex)
    shutil.copy(THESIS_QUICK, d / "m.toml")
    assert main(["plan", str(d / "m.toml"), "--out", str(d / "plan")]) == 0
    return d


numbers = st.one_of(st.sampled_from(["0", "-1", "nan", "inf", "-inf", "1e309", "", " ", "x", "0x10",
                                     "1e-300", "65536", "99999", "3.5"]),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.integers(-10**6, 10**6).map(str), st.text(max_size=8))


@settings(**FUZZ)
@given(rate=numbers, wait=numbers, mav=numbers, img=numbers,
       host=st.sampled_from(["127.0.0.1", "::1", "localhost", "", "256.1.1.1", "x y"]))
def test_any_vehicle_options_exit_0_or_2(planned, tmp_path_factory, rate, wait, mav, img, host):
    out = tmp_path_factory.mktemp("v")
    rc, err = run(["vehicle", str(planned / "m.toml"), "--out", str(out), "--rate", rate, "--wait", wait,
                   "--mavlink-port", mav, "--image-port", img, "--host", host, "--seconds", "0.2"])
    contract(rc, err)


@settings(**FUZZ)
@given(mavlink=st.one_of(st.sampled_from(["udpout:127.0.0.1:1", "tcp:127.0.0.1:9", "udpin:x:0", "foo",
                                          "", "/dev/null", "udp:127.0.0.1:70000", "serial:"]),
                         st.text(max_size=20)),
       images=st.one_of(st.sampled_from(["127.0.0.1:1", "127.0.0.1:x", ":5600", "127.0.0.1:", "[::1]:9"]),
                        st.text(max_size=12)),
       timeout=numbers, home=numbers)
def test_any_fly_options_exit_0_or_2(planned, tmp_path_factory, mavlink, images, timeout, home):
    out = tmp_path_factory.mktemp("f")
    rc, err = run(["fly", str(planned / "m.toml"), "--memory", str(planned / "plan" / "memory"),
                   "--mavlink", mavlink, "--images", images, "--timeout", timeout, "--home-height", home,
                   "--out", str(out)])
    contract(rc, err)


def _good_mcap(path: Path) -> bytes:
    """A small valid MCAP log with a sensor_msgs/Image topic (via the recorder the commands use)."""
    import numpy as np

    from servonav.mcaplog import McapRecorder, image_msg

    rec = McapRecorder(path)
    for k in range(3):
        rec.write("/camera/image", image_msg(np.full((120, 160), 90.0 + k, np.float32), 0.1 * k), 0.1 * k)
    rec.finish()
    return path.read_bytes()


@st.composite
def mcap_bytes(draw, good: bytes):
    data = bytearray(good)
    how = draw(st.sampled_from(["cut", "flip", "splice", "zeros", "random"]))
    if how == "cut":
        return bytes(data[: draw(st.integers(0, len(data)))])
    if how == "flip":
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
        return bytes(data)
    if how == "splice":
        i, j = sorted(draw(st.lists(st.integers(0, len(data)), min_size=2, max_size=2)))
        return bytes(data[:i] + data[j:])
    if how == "zeros":
        i = draw(st.integers(0, len(data) - 1))
        return bytes(data[:i] + bytes(min(64, len(data) - i)) + data[i + 64:])
    return draw(st.binary(max_size=512))


@pytest.fixture(scope="module")
def good_log(tmp_path_factory) -> bytes:
    pytest.importorskip("mcap_ros2")
    return _good_mcap(tmp_path_factory.mktemp("log") / "good.mcap")


def test_the_good_log_replays(planned, good_log, tmp_path):
    (tmp_path / "f.mcap").write_bytes(good_log)
    rc, err = run(["replay", str(planned / "m.toml"), "--memory", str(planned / "plan" / "memory"),
                   "--frames", str(tmp_path / "f.mcap"), "--out", str(tmp_path / "r")])
    assert rc == 0, err


@settings(**FUZZ)
@given(data=st.data())
def test_any_mcap_bytes_exit_0_or_2(planned, good_log, tmp_path_factory, data):
    d = tmp_path_factory.mktemp("m")
    (d / "f.mcap").write_bytes(data.draw(mcap_bytes(good_log)))
    topic = data.draw(st.sampled_from(["/camera/image", "/camera/image", "/cmd_vel", "", "x"]))
    rc, err = run(["replay", str(planned / "m.toml"), "--memory", str(planned / "plan" / "memory"),
                   "--frames", str(d / "f.mcap"), "--topic", topic, "--out", str(d / "r")])
    contract(rc, err)


names = st.one_of(st.sampled_from(["..", ".", "a/b", "/abs", "route000", "ROUTE000", "-x", "a" * 65,
                                   "\u00e9t\u00e9", "con", ".git"]),
                  st.text(max_size=10))
routes = st.lists(st.fixed_dictionaries({"goals": st.lists(st.integers(-2, 4), max_size=5)},
                                        optional={"name": names, "extra": st.integers()}), max_size=4)


def _toml_value(v) -> str:
    import json

    if isinstance(v, list):
        return "[" + ", ".join(map(str, v)) + "]"
    return json.dumps(v, ensure_ascii=False)


@settings(**FUZZ)
@given(tables=routes)
def test_any_routes_table_loads_or_is_refused_by_key(planned, tmp_path_factory, tables):
    d = tmp_path_factory.mktemp("r")
    for tex in ("demo.png", "demo_newer.png"):
        shutil.copy(DATA / tex, d / tex)
    text = THESIS_QUICK.read_text()
    for t in tables:
        text += "\n[[routes]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in t.items())
    (d / "m.toml").write_text(text)
    try:
        m = load_mission(d / "m.toml")
    except MissionError as exc:  # a routes key, or a name that is not even TOML text
        assert exc.key.startswith(("routes", "goals")) or "not valid TOML" in exc.reason, str(exc)
        return
    for i, r in enumerate(m.raw.routes):  # accepted: every name is one plain folder under OUT/routes/
        name = r.name or f"route{i:03d}"
        assert (d / "routes" / name).resolve().parent == (d / "routes").resolve(), name
