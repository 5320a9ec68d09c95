"""Hardening: bounded, fork-safe worker pools; every bad input (mission or memory) a one-line exit 2;
memory files confined and parsed with their headers checked; outputs atomic under concurrency, stale
temporaries cleaned, the umask respected; the mission digest limited to what shapes a memory.
"""

from __future__ import annotations

import io
import json
import multiprocessing as mp
import os
import stat
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_mission import _huge_header, _npy, _npz

from servonav import resources
from servonav.camera import Camera
from servonav.cli import check_out, main
from servonav.features import FeatureSpec
from servonav.io import clean_stale, write_json
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.mission import MissionError, check_memory, load_mission
from servonav.planning.parallel import WorkerError, Workers, WorkersCapped, usable_cpus, worker_count

DATA = Path(__file__).resolve().parents[1] / "src" / "servonav" / "data"
THESIS_QUICK = Path(__file__).resolve().parent / "data" / "thesis_quick.toml"
SRC = str(Path(__file__).resolve().parents[1] / "src")


def quick(folder: Path, old: str = "", new: str = "", name: str = "mission.toml") -> Path:
    """The quick demo mission in ``folder`` (textures copied), with ``old`` replaced by ``new``."""
    for tex in ("demo.png", "demo_newer.png"):
        if not (folder / tex).exists():
            (folder / tex).write_bytes((DATA / tex).read_bytes())
    text = THESIS_QUICK.read_text()  # the mechanics on the thesis profile
    if old:
        assert old in text, old
        text = text.replace(old, new, 1)
    p = folder / name
    p.write_text(text)
    return p


def refused(path: Path, key: str, words: str, need: str = "mission") -> MissionError:
    with pytest.raises(MissionError) as info:
        load_mission(path, need)
    err = info.value
    assert err.key == key, str(err)
    assert words.lower() in err.reason.lower(), str(err)
    assert "\n" not in str(err)
    return err


def cli(*args: str, cwd: Path | None = None, env: dict | None = None, timeout: float = 60):
    e = dict(os.environ, PYTHONPATH=SRC) | (env or {})
    return subprocess.run([sys.executable, "-m", "servonav.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=e, timeout=timeout)


def one_line_error(r, *words: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    return lines[0]


# -- 1-3: worker pools -------------------------------------------------------------------------------
def _echo(ctx, item):
    return ctx + item


def _sleep(ctx, seconds):
    time.sleep(seconds)
    return os.getpid()


def _die(ctx, item):
    os._exit(3)


def _threads(ctx, item):
    import cv2

    return cv2.getNumThreads(), os.getpid()


def test_worker_count_is_bounded_by_usable_cpus():
    cpus = usable_cpus()
    assert cpus == len(os.sched_getaffinity(0))
    with pytest.warns(WorkersCapped, match=f"capped to the {cpus} usable CPUs"):
        assert worker_count(100000) == cpus
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert worker_count(0) == cpus and worker_count(1) == 1
    with pytest.warns(WorkersCapped):
        w = Workers(1, 100000)
    assert w.n == cpus
    w.close()


def test_cli_caps_a_huge_worker_count_with_one_warning_line(tmp_path):
    m = quick(tmp_path, "delta = 0.008", "delta = 0.008\nworkers = 100000")
    r = cli("domain", str(m), "--out", str(tmp_path / "o"), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("warning") == 1 and "capped" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.skipif(usable_cpus() < 2, reason="needs two CPUs for a pool")
def test_workers_results_in_order_single_threaded_opencv():
    import cv2

    before = cv2.getNumThreads()
    with Workers(10, 2) as w:
        assert w.map(_echo, range(6)) == list(range(10, 16))
        threads = w.map(_threads, range(4))
    assert all(t <= 1 for t, _ in threads) and len({p for _, p in threads}) >= 1
    assert cv2.getNumThreads() == before  # the parent's OpenCV threads are given back


@pytest.mark.parametrize("n", [1, 2])
def test_workers_map_stops_after_the_first_result_that_says_so_in_item_order(n):
    """``stop``: the items after the first (in their order) whose result it holds true are not run or
    their results dropped: the same list on one process or two, whatever finished first."""
    if n > usable_cpus():
        pytest.skip("needs two CPUs for a pool")
    with Workers(10, n) as w:
        assert w.map(_echo, range(8), stop=lambda r: r in (12, 14)) == [10, 11, 12] + [None] * 5
        assert w.map(_echo, range(4), stop=lambda r: False) == [10, 11, 12, 13]
        assert w.map(_echo, range(3), stop=lambda r: True) == [10, None, None]


def _logged(path, item):
    with open(path, "a") as f:
        f.write(f"{item}\n")
    if item:
        time.sleep(0.3)
    return item


@pytest.mark.skipif(usable_cpus() < 2, reason="needs two CPUs for a pool")
def test_a_stopping_map_keeps_one_task_per_worker_in_flight(tmp_path):
    """With ``stop``, a map sends the next item only as one returns: when item 0 stops it, only the
    item the other worker took has started (an executor fed every item at once starts a few more,
    each run to no use, and the next map waits for them)."""
    log = tmp_path / "started"
    with Workers(str(log), 2) as w:
        assert w.map(_logged, range(8), stop=lambda r: r == 0) == [0] + [None] * 7
    assert sorted(int(x) for x in log.read_text().split()) == [0, 1]


@pytest.mark.skipif(usable_cpus() < 2, reason="needs two CPUs for a pool")
def test_a_stuck_worker_ends_at_the_deadline_with_a_reason():
    w = Workers(0, 2, deadline_s=0.5)
    t = time.perf_counter()
    with pytest.raises(WorkerError, match="no result .* for 0 s|no result from the 2 worker"):
        w.map(_sleep, [30, 30])
    assert time.perf_counter() - t < 10
    assert w._pool is None  # killed, not waited for


@pytest.mark.skipif(usable_cpus() < 2, reason="needs two CPUs for a pool")
def test_a_dead_worker_is_an_error_not_a_hang():
    with pytest.raises(WorkerError, match="died"):
        Workers(0, 2, deadline_s=30).map(_die, [1, 2, 3])


def test_workers_die_with_their_parent(tmp_path):
    """SIGKILL of the parent (no cleanup runs): its workers exit by themselves."""
    script = tmp_path / "parent.py"
    script.write_text(
        "import sys, time\n"
        f"sys.path.insert(0, {SRC!r})\n"
        "from servonav.planning.parallel import Workers\n"
        "import test_hardening_helper as h\n"
        "w = Workers(0, 2)\n"
        "print(w.map(h.pid, [0, 1]), flush=True)\n"
        "w.map(h.sleep, [60, 60])\n")
    (tmp_path / "test_hardening_helper.py").write_text(
        "import os, time\n"
        "def pid(ctx, i):\n    time.sleep(0.3)\n    return os.getpid()\n"
        "def sleep(ctx, s):\n    time.sleep(s)\n")
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=f"{SRC}:{tmp_path}"))
    pids = json.loads(p.stdout.readline())
    time.sleep(0.3)
    p.kill()
    p.wait()
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(q) for q in pids):
        time.sleep(0.1)
    assert not any(_alive(q) for q in pids)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


# -- 4, 10: bad mission input --------------------------------------------------------------------------
BAD = [
    ("seed = -1", ("seed = 1", "seed = -1"), "world.seed", "greater than or equal to 0"),
    ("graph_dim = true", ("graph_dim = 2", "graph_dim = true"), "planning.graph_dim", "valid integer"),
    ("workers = 2.0", ("delta = 0.008", "delta = 0.008\nworkers = 2.0"), "planning.workers", "valid integer"),
    ("eps_t = true", ("eps_t = 1000", "eps_t = true"), "servo.eps_t", "valid integer"),
    ("fx = true", ("fx = 150.0", "fx = true"), "camera.fx", "boolean"),
    ("max_width = 8", ('feature = "zn"', 'feature = "zn"\nmax_width = 8'), "servo.max_width",
     "greater than or equal to 16"),
    ("max_width = 320.5", ('feature = "zn"', 'feature = "zn"\nmax_width = 320.5'), "servo.max_width",
     "valid integer"),
    ("gzn sigma = 1e9", ('feature = "zn"', 'feature = "gzn"\nsigma = 1e9'), "servo.sigma", "less than"),
    ("gzn sigma = 500", ('feature = "zn"', 'feature = "gzn"\nsigma = 500'), "servo.sigma", "wider than"),
    ("margin = 1e6", ("delta = 0.008", "delta = 0.008\nmargin = 1e6"), "planning.margin", "less than"),
    ("domain = 1e-9", ('domain = "virtual"', "domain = 1e-9"), "planning.domain", "max_nodes"),
    ("delta = 1e-9, max_extent_steps = 1e9", ("delta = 0.008", "delta = 1e-9\nmax_extent_steps = 1000000000"),
     "planning.max_extent_steps", "max_tasks"),
]


@pytest.mark.parametrize("what,change,key,words", BAD, ids=[b[0] for b in BAD])
def test_bad_mission_values_are_refused(tmp_path, what, change, key, words):
    refused(quick(tmp_path, *change), key, words)


def test_teach_work_is_estimated_for_teach_only(tmp_path):
    p = quick(tmp_path, "[[goals]]", "[ptr]\nstep = 1e-9\n\n[[goals]]")
    refused(p, "ptr.step", "max_tasks", need="teach")
    assert len(load_mission(p).goals) == 2  # planning and navigating never render teach candidates


def test_utf8_bom_is_accepted(tmp_path):
    p = quick(tmp_path)
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert len(load_mission(p).goals) == 2


@pytest.mark.parametrize("kind", ["loop", "folder", "fifo"])
def test_texture_that_is_not_a_regular_file(tmp_path, kind):
    p = quick(tmp_path, 'texture = "demo.png"', 'texture = "odd.png"')
    odd = tmp_path / "odd.png"
    if kind == "loop":
        os.symlink(tmp_path / "loop2", odd)
        os.symlink(odd, tmp_path / "loop2")
        refused(p, "scene.texture", "symbolic-link loop")
    elif kind == "folder":
        odd.mkdir()
        refused(p, "scene.texture", "not a regular file (a folder)")
    else:
        os.mkfifo(odd)
        refused(p, "scene.texture", "not a regular file (a FIFO)")


def test_mission_file_that_is_a_fifo_or_folder(tmp_path):
    os.mkfifo(tmp_path / "m.toml")
    with pytest.raises(MissionError, match="a FIFO"):
        load_mission(tmp_path / "m.toml")
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(MissionError, match="a folder"):
        load_mission(tmp_path / "d.toml")


def test_camera_that_cannot_fit_is_refused_before_allocating(tmp_path, monkeypatch):
    p = quick(tmp_path, "width = 160\nheight = 120\nfx = 150.0\nfy = 150.0",
              "width = 8192\nheight = 6144\nfx = 7680.0\nfy = 7680.0")
    monkeypatch.setattr(resources, "available_bytes", lambda: 4 << 30)
    err = refused(p, "camera", "needs about")
    assert "GB" in err.reason and "available" in err.reason
    monkeypatch.setattr(resources, "available_bytes", lambda: 1 << 40)
    m = load_mission(p)  # fits a 1 TB machine
    monkeypatch.setattr(resources, "available_bytes", lambda: 1 << 30)
    with pytest.raises(MissionError):
        check_memory(m, processes=1)


def test_close_goals_share_one_domain_evaluation(tmp_path):
    from servonav.pns import plan_mission

    goals = "".join(f"[[goals]]\npose = [{-0.003 + 0.0006 * i:.6f}, 0.0, 0.25, 3.14159265358979, 0, 0]\n\n"
                    for i in range(11))
    p = quick(tmp_path, "[[goals]]", goals + "[[old]]")
    text = p.read_text()
    p.write_text(text[:text.index("[[old]]")] + text[text.index("[start]"):])
    m = load_mission(p)
    assert len(m.goals) == 11
    res, memory = plan_mission(m)
    assert res.extra["domain_evaluations"] == 1 and res.extra["domains_shared"] == 9
    assert res.success and memory is not None


def test_first_task_failed_shows_the_first_directions_reason():
    from servonav.planning.stage import Planner, PlanningError

    class Failing:
        dof, false_convergence = (), None

        def target(self, wMc):
            return None

        def judge(self, wMa, target, wMb):
            from servonav.planning.interfaces import Verdict

            # direction 0 is +X: a long reason; the others short ones
            long = wMa[0, 3] > wMb[0, 3] + 1e-12 and abs(wMa[1, 3] - wMb[1, 3]) < 1e-12
            return Verdict(False, "the first direction's reason" if long else "short", 1)

    class Sensor:
        def valid(self, wMc):
            return True

    from servonav.planning.stage import PlanParams

    a, b = np.eye(4), np.eye(4)
    a[:3, 3], b[:3, 3] = (0, 0, 1), (0.1, 0, 1)
    planner = Planner(Sensor(), Failing(), PlanParams(workers=1, max_extent_steps=2))
    with pytest.raises(PlanningError, match="first task failed: the first direction's reason"):
        planner.plan([a, b])


# -- 4, 5: memory tampering -------------------------------------------------------------------------------
def memory(folder: Path, n: int = 3) -> Path:
    rng = np.random.default_rng(0)
    imgs = [rng.uniform(0, 255, (12, 16)).astype(np.float32) for _ in range(n)]
    poses = [np.array([0.01 * i, 0, 0.25, np.pi, 0, 0]) for i in range(n)]
    SensoryMemory(poses, imgs, camera_sensor(Camera(16, 12, 20.0, 20.0)), feature_info(FeatureSpec("zn")),
                  "abc", [0, n - 1]).save(folder / "m")
    return folder / "m"


def tamper_element(mem: Path, data: bytes, i: int = 1, shape=None) -> None:
    """Replace element ``i`` by ``data`` and fix its checksum (and shape) in the manifest."""
    import hashlib

    man = json.loads((mem / "manifest.json").read_text())
    (mem / man["elements"][i]["file"]).write_bytes(data)
    man["elements"][i]["sha256"] = hashlib.sha256(data).hexdigest()
    if shape is not None:
        man["elements"][i]["shape"] = shape
    (mem / "manifest.json").write_text(json.dumps(man))


def _pickled() -> bytes:
    b = io.BytesIO()
    np.save(b, np.array([{"x": 1}] * 4, dtype=object), allow_pickle=True)
    return b.getvalue()


TAMPER = [
    ("npz renamed .npy", _npz, None, "elements[1]", "not an .npy array"),
    ("header 100000 x 100000", _huge_header, [100000, 100000], "elements[1].shape", "more than"),
    ("header 100000 x 100000, manifest agrees", _huge_header, None, "elements[1].shape", "header declares"),
    ("int8", lambda: _npy(np.zeros((12, 16), np.int8)), None, "elements[1]", "dtype int8"),
    ("complex", lambda: _npy(np.zeros((12, 16), np.complex64)), None, "elements[1]", "dtype complex64"),
    ("bool", lambda: _npy(np.zeros((12, 16), bool)), None, "elements[1]", "dtype bool"),
    ("big-endian", lambda: _npy(np.zeros((12, 16), ">f4")), None, "elements[1]", "dtype >f4"),
    ("all NaN", lambda: _npy(np.full((12, 16), np.nan, np.float32)), None, "elements[1]", "no valid value"),
    ("infinity", lambda: _npy(np.full((12, 16), np.inf, np.float32)), None, "elements[1]", "infinite"),
    ("truncated", lambda: _npy(np.zeros((12, 16), np.float32))[:-8], None, "elements[1]", "data bytes"),
    ("pickled object", lambda: _pickled(), None, "elements[1]", "dtype object"),
    ("magic only", lambda: np.lib.format.magic(1, 0), None, "elements[1]", "not an .npy array"),
]


@pytest.mark.parametrize("what,data,shape,key,words", TAMPER, ids=[t[0] for t in TAMPER])
def test_tampered_element_is_refused(tmp_path, what, data, shape, key, words):
    mem = memory(tmp_path)
    tamper_element(mem, data(), shape=shape)
    with pytest.raises(MissionError) as info:
        SensoryMemory.load(mem)
    assert info.value.key == key and words.lower() in info.value.reason.lower(), str(info.value)


MANIFEST = [
    ("elements = 5", {"elements": 5}, "elements", "valid list"),
    ("elements = []", {"elements": [], "poses": []}, "poses", "at least 1"),
    ("version true", {"version": True}, "version", "unsupported version true"),
    ("version 1.0", {"version": 1.0}, "version", "unsupported version 1.0"),
    ("shape of a bool", {"elements.0.shape": [True, 16]}, "elements[0].shape[0]", "valid integer"),
    ("goal index beyond", {"goal_indices": [0, 7]}, "goal_indices", "beyond"),
    ("pose of 5 numbers", {"poses.0": [0, 0, 0.25, 3.14, 0]}, "poses[0]", "at least 6"),
    ("absolute file", {"elements.0.file": "/etc/hostname"}, "elements[0].file", "pattern"),
    ("parent file", {"elements.0.file": "../../x.npy"}, "elements[0].file", "pattern"),
    ("hidden file", {"elements.0.file": ".x.npy"}, "elements[0].file", "pattern"),
    ("file name a number", {"elements.0.file": 3}, "elements[0].file", "valid string"),
]


def _set(man: dict, dotted: str, value) -> None:
    *path, last = dotted.split(".")
    node = man
    for p in path:
        node = node[int(p)] if p.isdigit() else node[p]
    node[int(last) if last.isdigit() else last] = value


@pytest.mark.parametrize("what,change,key,words", MANIFEST, ids=[m[0] for m in MANIFEST])
def test_tampered_manifest_is_refused(tmp_path, what, change, key, words):
    mem = memory(tmp_path)
    man = json.loads((mem / "manifest.json").read_text())
    for k, v in change.items():
        _set(man, k, v)
    (mem / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(MissionError) as info:
        SensoryMemory.load(mem)
    assert info.value.key == key and words.lower() in info.value.reason.lower(), str(info.value)


def test_element_outside_the_folder_is_refused_before_touching_it(tmp_path):
    """A file outside whose checksum matches is still refused, whether or not the path exists, with
    the same message: nothing is learnt about the outside."""
    mem = memory(tmp_path)
    outside = tmp_path / "outside.npy"
    outside.write_bytes((mem / "000000.npy").read_bytes())
    messages = []
    for name in (str(outside), "../outside.npy", "../absent.npy"):
        man = json.loads((mem / "manifest.json").read_text())
        man["elements"][0]["file"] = name
        (mem / "manifest.json").write_text(json.dumps(man))
        with pytest.raises(MissionError) as info:
            SensoryMemory.load(mem)
        messages.append(info.value.reason)
    same = {m.split(" (got")[0] for m in messages}
    assert len(same) == 1 and "pattern" in same.pop()


def test_element_symlink_and_fifo_inside_the_folder_are_refused(tmp_path):
    mem = memory(tmp_path)
    outside = tmp_path / "outside.npy"
    outside.write_bytes((mem / "000000.npy").read_bytes())
    (mem / "000000.npy").unlink()
    os.symlink(outside, mem / "000000.npy")
    with pytest.raises(MissionError, match="symbolic link"):
        SensoryMemory.load(mem)
    (mem / "000000.npy").unlink()
    os.mkfifo(mem / "000000.npy")
    with pytest.raises(MissionError, match="not a regular file"):
        SensoryMemory.load(mem)


def test_memory_larger_than_available_is_refused(tmp_path, monkeypatch):
    import servonav.memory as memory_module

    mem = memory(tmp_path)
    monkeypatch.setattr(memory_module, "available_bytes", lambda: 1000)
    with pytest.raises(MissionError, match="the memory needs"):
        SensoryMemory.load(mem)


# -- 7: output folder ----------------------------------------------------------------------------------
def test_out_checked_before_any_work(tmp_path):
    m = quick(tmp_path)
    (tmp_path / "afile").write_text("x")
    for out, words in (("", "empty output folder"), (str(tmp_path / "afile"), "not a folder"),
                       (str(tmp_path / "afile" / "sub"), "is not a folder")):
        t = time.perf_counter()
        r = cli("plan", str(m), "--out", out, cwd=tmp_path)
        one_line_error(r, words)
        assert time.perf_counter() - t < 20
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "demo.png", "demo_newer.png",
                                                          "mission.toml"]


def test_unwritable_out_is_refused(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != ro)
    with pytest.raises(MissionError, match="not writable"):
        check_out(str(ro / "out"))


# -- 8, 9, 11: saves -----------------------------------------------------------------------------------
def _saver(path: str, k: int, n: int) -> None:
    rng = np.random.default_rng(k)
    for j in range(n):
        imgs = [np.full((12, 16), k * 100 + j, np.float32) + rng.uniform(0, 1, (12, 16)).astype(np.float32)
                for _ in range(4)]
        SensoryMemory([np.zeros(6)] * 4, imgs, {"kind": "x"}, {"kind": "zn"}, f"{k}").save(path)


def test_concurrent_saves_last_complete_memory_wins(tmp_path):
    path = str(tmp_path / "memory")
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_saver, args=(path, k, 20)) for k in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    back = SensoryMemory.load(path)  # complete and consistent
    k = int(back.mission_digest)
    assert all(np.floor(m.min() / 100) == k for m in back.measurements)
    assert sorted(os.listdir(tmp_path)) == ["memory"]  # no temporaries left


def test_stale_temporaries_of_a_killed_writer_are_cleaned(tmp_path):
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    dead = p.pid
    stale = tmp_path / f".memory.{dead}.abcd1234.tmp"
    stale.mkdir()
    (stale / "000000.npy").write_bytes(b"x" * 1000)
    (tmp_path / f".plan.json.{dead}.x1y2.tmp").write_text("{")
    live = tmp_path / f".memory.{os.getppid()}.live.tmp"  # a live writer's: kept
    live.mkdir()
    memory(tmp_path)  # saves tmp_path/m: not the same name, nothing of memory's touched
    assert stale.exists()
    SensoryMemory([np.zeros(6)], [np.zeros((2, 2), np.float32)], {}, {}).save(tmp_path / "memory")
    write_json(tmp_path / "plan.json", {})
    assert not stale.exists() and live.exists()
    assert not list(tmp_path.glob(".plan.json.*"))
    assert clean_stale(tmp_path / "memory") == []


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_outputs_respect_the_umask(tmp_path, umask):
    code = ("import os, sys, numpy as np\n"
            f"os.umask({umask})\n"
            "from servonav.memory import SensoryMemory\n"
            "from servonav.io import write_json\n"
            "mem = SensoryMemory([np.zeros(6)], [np.zeros((2, 2), np.float32)], {}, {})\n"
            "mem.save(sys.argv[1] + '/memory')\n"
            "write_json(sys.argv[1] + '/out/plan.json', {})\n")
    subprocess.run([sys.executable, "-c", code, str(tmp_path)], check=True,
                   env=dict(os.environ, PYTHONPATH=SRC))

    def mode(p: Path) -> int:
        return stat.S_IMODE(p.stat().st_mode)

    assert mode(tmp_path / "memory") == 0o777 & ~umask
    assert mode(tmp_path / "out") == 0o777 & ~umask
    assert mode(tmp_path / "memory" / "manifest.json") == 0o666 & ~umask
    assert mode(tmp_path / "memory" / "000000.npy") == 0o666 & ~umask
    assert mode(tmp_path / "out" / "plan.json") == 0o666 & ~umask


# -- 12: mission digest --------------------------------------------------------------------------------
def test_digest_ignores_run_time_keys_and_names_the_key_that_differs(tmp_path):
    base = load_mission(quick(tmp_path))
    same = load_mission(quick(tmp_path, "delta = 0.008", "delta = 0.008\nworkers = 1\ntask_timeout_s = 60",
                              name="b.toml"))
    same2 = load_mission(quick(tmp_path, 'law = "gauss-newton"', 'law = "gauss-newton"\nswitching = "cost"',
                               name="c.toml"))
    assert base.digest() == same.digest() == same2.digest()
    other = load_mission(quick(tmp_path, "eps_d = 0.0005", "eps_d = 0.0006", name="d.toml"))
    assert other.digest() != base.digest()
    mem = memory(tmp_path)
    man = json.loads((mem / "manifest.json").read_text())
    man["mission_digest"], man["mission_keys"] = base.digest(), base.digest_parts()
    (mem / "manifest.json").write_text(json.dumps(man))
    SensoryMemory.load(mem, mission_digest=same.digest(), mission_keys=same.digest_parts())
    with pytest.raises(MissionError, match="with a different servo.eps_d") as info:
        SensoryMemory.load(mem, mission_digest=other.digest(), mission_keys=other.digest_parts())
    assert info.value.key == "mission_digest"


def test_navigate_accepts_a_memory_planned_with_other_workers(tmp_path):
    m1 = quick(tmp_path, "delta = 0.008", "delta = 0.008\nworkers = 1")
    assert main(["plan", str(m1), "--out", str(tmp_path / "p")]) == 0
    m2 = quick(tmp_path, "delta = 0.008", "delta = 0.008\nworkers = 2", name="m2.toml")
    assert main(["navigate", str(m2), "--memory", str(tmp_path / "p" / "memory"), "--out",
                 str(tmp_path / "n"), "--switching", "cost"]) == 0
    m3 = quick(tmp_path, "eps_v = 0.00001", "eps_v = 0.00002", name="m3.toml")
    r = cli("navigate", str(m3), "--memory", str(tmp_path / "p" / "memory"), "--out", str(tmp_path / "n3"))
    one_line_error(r, "mission_digest", "servo.eps_v")


def test_work_estimate_of_a_route_network_counts_shared_domains(tmp_path):
    """A depot network counts its routes' goal pairs, and pairs whose centres lie within
    ``domain_reuse_m`` share one domain evaluation, as the planner does (not one per consecutive goal)."""
    rng = np.random.default_rng(0)
    drops = "".join(f"[[goals]]\npose = [{x:.4f}, {y:.4f}, 0.25, 3.141592653589793, 0.0, 0.0]\n"
                    for x, y in rng.uniform(-0.08, 0.08, size=(40, 2)))

    def mission(reuse: str) -> Path:
        return quick(tmp_path, "delta = 0.008", "delta = 0.008\nmax_extent_steps = 100\nmax_tasks = 20000"
                     f"{reuse}\n\n[depot]\ngoal = 0\n\n{drops}")

    # 40 routes from the depot, 40 distinct centres x 8 directions x 100 steps = 32000 > 20000
    refused(mission(""), "planning.max_extent_steps", "max_tasks")
    # within a 1 m reuse radius every route shares the first domain: 800 tasks
    assert len(load_mission(mission("\ndomain_reuse_m = 1.0")).goals) == 42
