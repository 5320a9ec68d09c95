"""Fuzzing the command line with generated mission files and memory manifests (hypothesis).

Whatever the input, ``servonav navigate`` ends with exit code 0 (it ran) or 2 (one line naming the
file, key and reason), never 1 and never a traceback, within a bounded time and under an address-space
limit (``ulimit -v``, so a run that would allocate without bound fails rather than swap). Each example
is one subprocess; the example counts keep the test under about 30 s.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "src" / "servonav" / "data"
SRC = str(Path(__file__).resolve().parents[1] / "src")
ADDRESS_SPACE = 1536 << 20  # bytes: the quick mission needs about 600 MB of address space
TIME_LIMIT_S = 60
EXAMPLES = int(os.environ.get("SERVONAV_FUZZ_EXAMPLES", "12"))  # per test; more for a longer hunt
THESIS_QUICK = Path(__file__).resolve().parent / "data" / "thesis_quick.toml"
BASE = tomllib.loads(THESIS_QUICK.read_text())
KEYS = {  # the tables and a few of their keys (known ones, so the fuzz reaches deep validation)
    "scene": ["texture", "size_m", "gsd_m", "textureless"],
    "world": ["texture", "size_m", "seed", "noise_std", "robot", "gain", "occluders", "drop_rate"],
    "camera": ["width", "height", "fx", "fy", "cx", "focal_mm", "pixel_um"],
    "servo": ["feature", "sigma", "dof", "law", "eps_t", "eps_d", "mu_switch", "switching", "robust"],
    "planning": ["graph_dim", "domain", "delta", "margin", "workers", "max_extent_steps", "max_nodes",
                 "max_tasks", "cost", "task_timeout_s"],
    "ptr": ["step", "eps_d", "settle"],
    "start": ["pose"],
    "nonsense": ["x"],
}


def limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def servonav(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "servonav.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=TIME_LIMIT_S, preexec_fn=limited,
                          env=dict(os.environ, PYTHONPATH=SRC))


def assert_contract(r: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode in (0, 2), (r.returncode, r.stderr)
    if r.returncode == 2:
        errors = [line for line in r.stderr.strip().splitlines() if ": error: " in line]
        assert len(errors) == 1, r.stderr


# -- a small TOML writer (tables, arrays of tables, scalars, arrays) --------------------------------------
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    lines = [f"{json.dumps(k)} = {_value(v)}" for k, v in data.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and
                                                 all(isinstance(x, dict) for x in v))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{json.dumps(k)}]")
            lines += [f"{json.dumps(a)} = {_value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                lines.append(f"\n[[{json.dumps(k)}]]")
                lines += [f"{json.dumps(a)} = {_value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


scalars = st.one_of(
    st.integers(min_value=-2**70, max_value=2**70), st.integers(min_value=-3, max_value=10),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1e-9, 1e-300, 1e9, 1e300, -1.0]),
    st.booleans(), st.text(max_size=8), st.sampled_from(["demo.png", "virtual", "gzn", "..", "/dev/zero"]),
)
values = st.one_of(scalars, st.lists(scalars, max_size=7), st.dictionaries(st.text(max_size=4), scalars,
                                                                           max_size=2))


@st.composite
def missions(draw) -> bytes:
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 4))):
        table = draw(st.sampled_from(sorted(KEYS) + ["goals"]))
        if table == "goals":
            i = draw(st.integers(0, len(data["goals"]) - 1))
            data["goals"][i]["pose"] = draw(st.lists(st.floats(-1, 1), min_size=0, max_size=8))
            continue
        if draw(st.booleans()) and table in data and table != "camera":
            if draw(st.integers(0, 4)) == 0:
                del data[table]
                continue
        key = draw(st.sampled_from(KEYS[table]))
        node = data.setdefault(table, {})
        if isinstance(node, dict):
            node[key] = draw(values)
    text = to_toml(data).encode()
    cut = draw(st.sampled_from([None, None, None, "truncate", "bom", "flip"]))
    if cut == "truncate":
        text = text[: draw(st.integers(0, len(text)))]
    elif cut == "bom":
        text = b"\xef\xbb\xbf" + text
    elif cut == "flip":
        i = draw(st.integers(0, len(text) - 1))
        text = text[:i] + bytes([draw(st.integers(0, 255))]) + text[i + 1:]
    return text


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    for f in ("demo.png", "demo_newer.png"):
        shutil.copy(DATA / f, d / f)
    shutil.copy(THESIS_QUICK, d / "demo_quick.toml")  # the mechanics on the thesis profile
    r = servonav(["plan", "demo_quick.toml", "--out", "planned"], d)
    assert r.returncode == 0, r.stderr
    return d


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=missions())
def test_any_mission_file_exit_0_or_2(folder, text):
    (folder / "fuzz.toml").write_bytes(text)
    r = servonav(["navigate", "fuzz.toml", "--memory", "absent", "--out", "out-m"], folder)
    assert_contract(r)


# -- memory manifests ------------------------------------------------------------------------------------
def _npy(a: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**40, 2**40), st.floats(allow_nan=True),
              st.text(max_size=8), st.sampled_from(["/etc/passwd", "../x.npy", "000000.npy", ".", ""])),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner,
                                                                          max_size=3)),
    max_leaves=8)


@st.composite
def manifest_changes(draw):
    changes = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["top", "element", "pose", "file", "delete"]))
        if kind == "top":
            changes.append(("top", draw(st.sampled_from(["version", "format", "elements", "poses",
                                                          "goal_indices", "sensor", "feature", "info",
                                                          "mission_keys"])), draw(json_values)))
        elif kind == "element":
            changes.append(("element", draw(st.integers(0, 8)), draw(st.sampled_from(["file", "sha256",
                                                                                       "shape"])),
                            draw(json_values)))
        elif kind == "pose":
            changes.append(("pose", draw(st.integers(0, 8)), draw(st.lists(st.floats(allow_nan=True),
                                                                           max_size=7))))
        elif kind == "file":
            dtype = draw(st.sampled_from(["<f4", ">f4", "i1", "c8", "?", "<f8"]))
            shape = draw(st.sampled_from([(120, 160), (160, 120), (3,), (0, 160), (2, 2, 2)]))
            changes.append(("file", draw(st.integers(0, 8)), dtype, shape, draw(st.booleans()),
                            draw(st.sampled_from([None, "nan", "inf", "zip", "junk"]))))
        else:
            changes.append(("delete", draw(st.sampled_from(["poses", "elements", "sensor", "version"]))))
    return changes


def apply(mem: Path, changes) -> None:
    man = json.loads((mem / "manifest.json").read_text())
    for ch in changes:
        n = len(man.get("elements", []) or [1]) if isinstance(man.get("elements"), list) else 1
        if ch[0] == "top":
            man[ch[1]] = ch[2]
        elif ch[0] == "delete":
            man.pop(ch[1], None)
        elif ch[0] == "element" and isinstance(man.get("elements"), list) and man["elements"]:
            el = man["elements"][ch[1] % n]
            if isinstance(el, dict):
                el[ch[2]] = ch[3]
        elif ch[0] == "pose" and isinstance(man.get("poses"), list) and man["poses"]:
            man["poses"][ch[1] % len(man["poses"])] = ch[2]
        elif ch[0] == "file" and isinstance(man.get("elements"), list) and man["elements"]:
            _, i, dtype, shape, fix, special = ch
            el = man["elements"][i % n]
            if not isinstance(el, dict):
                continue
            a = np.ones(shape, dtype=dtype)
            if special in ("nan", "inf") and a.dtype.kind in "fc":
                a[...] = np.nan if special == "nan" else np.inf
            data = _npy(a)
            if special == "zip":
                data = b"PK\x03\x04" + data
            elif special == "junk":
                data = bytes(range(256)) * 4
            (mem / "000000.npy").write_bytes(data)
            el["file"] = "000000.npy"
            if fix:
                el["sha256"], el["shape"] = hashlib.sha256(data).hexdigest(), list(shape)
    (mem / "manifest.json").write_text(json.dumps(man))


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(changes=manifest_changes())
def test_any_memory_manifest_exit_0_or_2(folder, changes):
    mem = folder / "fuzz-memory"
    shutil.rmtree(mem, ignore_errors=True)
    shutil.copytree(folder / "planned" / "memory", mem)
    apply(mem, changes)
    r = servonav(["navigate", "demo_quick.toml", "--memory", mem.name, "--out", "out-n"], folder)
    assert_contract(r)
