"""Fault injection: SIGINT, SIGTERM and SIGKILL at random (seeded) moments of ``plan``, ``navigate`` and
``teach`` on the quick demo mission. Afterwards no process of ours remains (worker processes included:
they carry the run's tag in their environment, so even orphans are found), every visible output is
complete (a memory that loads, JSON that parses), SIGINT/SIGTERM leave no temporaries and exit 130/143
with one line, and a rerun succeeds and removes whatever a SIGKILL left.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from servonav.memory import SensoryMemory

DATA = Path(__file__).resolve().parents[1] / "src" / "servonav" / "data"
SRC = str(Path(__file__).resolve().parents[1] / "src")
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
OUTPUT = {"plan": ("memory", "plan.json"), "teach": ("memory", "teach.json"),
          "navigate": ("navigation.json",)}


def tagged() -> list[int]:
    """Processes (any parent) whose environment carries a fault-test tag of this session."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes()
            state = (d / "stat").read_text().rsplit(")", 1)[-1].split()[0]
        except OSError:
            continue
        if b"SERVONAV_FAULT_TAG=" + TAG.encode() in env and state != "Z":
            found.append(int(d.name))
    return found


TAG = uuid.uuid4().hex


def run(args: list[str], cwd: Path, at: float | None = None, sig: int | None = None):
    env = dict(os.environ, PYTHONPATH=SRC, SERVONAV_FAULT_TAG=TAG)
    p = subprocess.Popen([sys.executable, "-m", "servonav.cli", *args], cwd=cwd, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if sig is not None:
        try:
            p.wait(at)
        except subprocess.TimeoutExpired:
            p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    return p.returncode, err


def check_complete(out: Path, command: str, allow_hidden: bool) -> None:
    if not out.exists():
        return
    for entry in out.iterdir():
        if entry.name.startswith("."):
            assert allow_hidden, f"temporary left: {entry}"
            continue
        if entry.name == "memory":
            assert len(SensoryMemory.load(entry)) >= 2
        elif entry.name == "edge_cache":  # the planner's append-only store of judged edges
            assert entry.is_dir()
        elif entry.name == "routes":  # a route network: every route's memory whole
            for route in entry.iterdir():
                assert not route.name.startswith(".") or allow_hidden, route
                if not route.name.startswith("."):
                    assert len(SensoryMemory.load(route / "memory")) >= 2
        elif entry.suffix == ".mcap":  # a robot log: closed, readable to its end
            from mcap.reader import make_reader

            with open(entry, "rb") as f:
                assert sum(1 for _ in make_reader(f).iter_messages()) > 0
        else:
            assert entry.suffix in (".json", ".geojson"), entry
            json.loads(entry.read_text())


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    for f in ("demo.png", "demo_newer.png"):
        (d / f).write_bytes((DATA / f).read_bytes())
    # the mechanics on the thesis profile (the signal moments are timed for it)
    thesis = Path(__file__).resolve().parent / "data" / "thesis_quick.toml"
    (d / "demo_quick.toml").write_bytes(thesis.read_bytes())
    rc, err = run(["plan", "demo_quick.toml", "--out", "planned"], d)
    assert rc == 0, err
    return d


@pytest.mark.parametrize("command,duration", [("plan", 3.0), ("navigate", 1.4), ("teach", 1.0)])
def test_signals_at_random_moments(folder, command, duration):
    extra = ["--memory", "planned/memory"] if command == "navigate" else []
    out = folder / f"out-{command}"
    signals_then_rerun([command, "demo_quick.toml", *extra, "--out", out.name], folder, out, command,
                       duration, OUTPUT[command])


def signals_then_rerun(args: list[str], folder: Path, out: Path, label: str, duration: float,
                       outputs) -> None:
    """Run ``args`` once per signal of SIGNALS, sent at a seeded moment within ``duration`` s: no
    process of ours left, 130/143 with one last line (or finished, killed, or signalled before the
    handler), ``out`` whole or absent; then a run to the end that writes ``outputs``."""
    rng = random.Random(f"faults-{label}")
    for sig in SIGNALS:
        at = rng.uniform(0.6, duration)
        rc, err = run(args, folder, at, sig)
        deadline = time.time() + 5
        while tagged() and time.time() < deadline:
            time.sleep(0.05)
        assert tagged() == [], f"{label}: processes left after {sig.name} at {at:.2f} s"
        if rc in (130, 143):
            assert rc == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], (sig, rc)
            assert err.strip().splitlines()[-1].endswith("interrupted" if rc == 130 else "terminated"), err
            assert "Traceback" not in err, err
        else:  # finished first (0), or killed: SIGKILL (-9), or a signal before the handler (-15, 1)
            assert rc in (0, -sig, 1), (sig, rc, err)
        check_complete(out, label, allow_hidden=sig == signal.SIGKILL)
    rc, err = run(args, folder)
    assert rc == 0, err
    check_complete(out, label, allow_hidden=False)
    assert all(out.joinpath(name).exists() for name in outputs), sorted(p.name for p in out.iterdir())


ROUTES = '\n[[routes]]\ngoals = [0, 1]\nname = "there"\n[[routes]]\ngoals = [1, 0]\nname = "back"\n'
# the newer surfaces: (arguments, seconds the run takes about, outputs of a finished run)
SURFACES = {
    "navigate --mcap": (["navigate", "demo_quick.toml", "--memory", "planned/memory",
                         "--mcap", "{out}/f.mcap"], 1.4, ("navigation.json", "f.mcap")),
    "plan routes": (["plan", "routes.toml"], 4.0, ("routes.json", "plan.json", "routes")),
    "vehicle": (["vehicle", "demo_quick.toml", "--image-port", "0", "--mavlink-port", "0", "--wait", "3",
                 "--seconds", "1.5"], 1.5, ("vehicle.json",)),
}


@pytest.mark.parametrize("name", list(SURFACES))
def test_signals_at_random_moments_of_the_newer_surfaces(folder, name):
    """The same for a logged navigation, a route network's plan and the simulated vehicle: whole or
    absent (the MCAP log closed and readable after SIGINT/SIGTERM), and the next run works."""
    pytest.importorskip("mcap_ros2")
    base, duration, outputs = SURFACES[name]
    if not (folder / "routes.toml").exists():
        (folder / "routes.toml").write_text((folder / "demo_quick.toml").read_text() + ROUTES)
    out = folder / f"out-{name.replace(' ', '-')}"
    args = [a.format(out=out.name) for a in base] + ["--out", out.name]
    signals_then_rerun(args, folder, out, name, duration, outputs)


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt in this test, as in a plain Python process (a test runner's
    worker may ignore it)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.mark.parametrize("moment", ["created", "swapped", "old removed", "writing"])
def test_a_signal_at_any_step_of_an_atomic_folder_leaves_no_temporary(tmp_path, monkeypatch, moment,
                                                                       sigint_raises):
    """SIGINT raised at a step of ``atomic_directory`` (the temporary just created, the folders just
    swapped, the old one just removed, the block writing): the interruption still arrives (after the
    step), the folder is the old one or the new one whole, and no temporary (``.tmp``, ``.old``) is
    left, as a killed process's would be."""
    import shutil
    import tempfile

    import servonav.io as sio

    target = tmp_path / "memory"
    with sio.atomic_directory(target) as d:
        (d / "a").write_text("old")

    def then_signal(fn):
        def wrapped(*args, **kw):
            out = fn(*args, **kw)
            signal.raise_signal(signal.SIGINT)
            return out
        return wrapped

    if moment == "created":
        monkeypatch.setattr(tempfile, "mkdtemp", then_signal(tempfile.mkdtemp))
    elif moment == "swapped":
        monkeypatch.setattr(sio.os, "replace", then_signal(os.replace))
    elif moment == "old removed":
        monkeypatch.setattr(shutil, "rmtree", then_signal(shutil.rmtree))
    with pytest.raises(KeyboardInterrupt):
        with sio.atomic_directory(target) as d:
            (d / "a").write_text("new")
            if moment == "writing":
                signal.raise_signal(signal.SIGINT)
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["memory"]
    assert (target / "a").read_text() == ("old" if moment in ("created", "writing") else "new")


def test_a_signal_as_an_atomic_file_is_created_leaves_no_temporary(tmp_path, monkeypatch, sigint_raises):
    """The same for ``write_bytes_atomic``: SIGINT just after its temporary file is created."""
    import tempfile

    import servonav.io as sio

    made = tempfile.mkstemp

    def then_signal(*args, **kw):
        out = made(*args, **kw)
        signal.raise_signal(signal.SIGINT)
        return out

    monkeypatch.setattr(tempfile, "mkstemp", then_signal)
    with pytest.raises(KeyboardInterrupt):
        sio.write_bytes_atomic(tmp_path / "plan.json", b"{}")
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []
