"""Planning that scales: the persistent edge cache survives a kill, route networks, engines."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from servonav.planning.edges import EdgeStore
from servonav.planning.interfaces import Verdict

SRC = Path(__file__).resolve().parents[1] / "src"

MISSION = """
[scene]
texture = "{tex}"
size_m = [1.0, 0.75]
[camera]
width = 160
height = 120
fx = 150.0
[servo]
feature = "zn"
dof = 2
eps_d = 0.0005
eps_o = 0.001
eps_t = 300
[planning]
domain = {domain}
delta = 0.004
{planning}
[[goals]]
pose = [-0.12, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [0.12, 0.02, 0.25, 3.141592653589793, 0.0, 0.0]
{more}
"""


def write_mission(tmp: Path, planning: str = "workers = 1", more: str = "", name: str = "m.toml",
                  domain: str = '"virtual"') -> Path:
    p = tmp / name
    p.write_text(MISSION.format(tex=files("servonav") / "data" / "demo.png", planning=planning, more=more,
                                domain=domain))
    return p


def plan_cli(mission: Path, out: Path, kill_after: float | None = None) -> subprocess.CompletedProcess | None:
    env = dict(os.environ, PYTHONPATH=str(SRC))
    cmd = [sys.executable, "-m", "servonav.cli", "plan", str(mission), "--out", str(out)]
    if kill_after is None:
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, check=True)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.perf_counter()  # the clock starts at the first verdict on disk (imports take seconds)
    while not list((out / "edge_cache").glob("*.jsonl")) and time.perf_counter() - t0 < 60:
        time.sleep(0.01)
    time.sleep(kill_after)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    return None


def stored_edges(out: Path) -> list[tuple]:
    keys = []
    for f in (out / "edge_cache").glob("*.jsonl"):
        for line in f.read_text().splitlines():
            try:
                d = json.loads(line)
            except ValueError:
                continue
            if "a" in d:
                keys.append((tuple(d["a"]), tuple(d["b"])))
    return keys


def memory_bytes(d: Path, digest: bool = True) -> dict[str, bytes]:
    """Every file of a saved memory; ``digest=False``: the manifest without the mission digest (the
    missions compared differ in workers or engine)."""
    out = {p.name: p.read_bytes() for p in sorted(d.iterdir())}
    if not digest:
        man = json.loads(out["manifest.json"])
        man.pop("mission_digest")
        out["manifest.json"] = json.dumps(man, sort_keys=True).encode()
    return out


def test_edge_store_skips_a_line_cut_by_a_kill(tmp_path):
    s = EdgeStore(tmp_path, "ab" * 32)
    k1, k2 = ((0.0,) * 12, (1.0,) * 12), ((1.0,) * 12, (2.0,) * 12)
    s.add(k1, Verdict(True, "ok", 3, 1e-4))
    s.close()
    with open(s.path, "ab") as f:
        f.write(b'{"a": [1, 2')  # killed mid-line
    s2 = EdgeStore(tmp_path, "ab" * 32)
    assert list(s2.load()) == [k1]
    s2.add(k2, Verdict(False, "far", 9))
    s2.close()
    got = EdgeStore(tmp_path, "ab" * 32).load()
    assert got[k1].navigable and not got[k2].navigable and got[k2].iterations == 9
    assert EdgeStore(tmp_path, "cd" * 32).load() == {}  # another digest: nothing shared


def test_killed_plan_resumes_without_judging_an_edge_twice(tmp_path):
    mission = write_mission(tmp_path, domain="0.006")
    plan_cli(mission, tmp_path / "full")
    full = json.loads((tmp_path / "full" / "plan.json").read_text())
    t_full = full["seconds"]
    n = full["edges_evaluated"]
    assert n > 0 and full["success"]
    rng = np.random.default_rng(12)
    kill_at = float(rng.uniform(0.1, 0.8)) * t_full
    plan_cli(mission, tmp_path / "resumed", kill_after=kill_at)
    before = len(set(stored_edges(tmp_path / "resumed")))
    out = plan_cli(mission, tmp_path / "resumed")
    again = json.loads((tmp_path / "resumed" / "plan.json").read_text())
    keys = stored_edges(tmp_path / "resumed")
    assert 0 < before < n
    print(f"killed {kill_at:.1f} s into {t_full:.1f} s of judging: {before} edges on disk; the rerun judged "
          f"{again['edges_evaluated']} and took {again['edges_cached']} from the cache; "
          f"{len(keys) - len(set(keys))} edges judged twice")
    assert len(keys) == len(set(keys)) == n  # every edge judged once over the two runs
    assert again["edges_evaluated"] == n - before and again["edges_cached"] == before
    assert "from the edge cache" in out.stdout
    assert memory_bytes(tmp_path / "resumed" / "memory") == memory_bytes(tmp_path / "full" / "memory")
    # a third run judges nothing at all
    plan_cli(mission, tmp_path / "resumed")
    third = json.loads((tmp_path / "resumed" / "plan.json").read_text())
    assert third["edges_evaluated"] == 0 and third["edges_cached"] == n


@pytest.mark.parametrize("cost", ["memory"])
def test_a_new_goal_reuses_earlier_work(tmp_path, cost):
    from servonav.mission import load_mission
    from servonav.pns import plan_mission

    one = load_mission(write_mission(tmp_path, f'cost = "{cost}"\nworkers = 1'))
    res1, _ = plan_mission(one, cache_dir=tmp_path / "cache")
    more = '[[goals]]\npose = [0.12, -0.1, 0.25, 3.141592653589793, 0.0, 0.0]'
    two = load_mission(write_mission(tmp_path, f'cost = "{cost}"\nworkers = 1', more, "m2.toml"))
    res2, mem = plan_mission(two, cache_dir=tmp_path / "cache")
    first = res2.pairs[0]
    assert mem is not None and res2.success
    assert first.edges_evaluated == 0 and first.edges_cached == res1.pairs[0].edges_evaluated
    assert res2.pairs[1].edges_evaluated > 0


ROUTES = """
[[goals]]
pose = [0.12, -0.1, 0.25, 3.141592653589793, 0.0, 0.0]
[[routes]]
name = "out"
goals = [0, 1]
[[routes]]
name = "back"
goals = [1, 0]
[[routes]]
name = "tour"
goals = [0, 1, 2]
"""


def plan_network(tmp: Path, planning: str, name: str):
    from servonav.mission import load_mission
    from servonav.pns import plan_mission_routes

    m = load_mission(write_mission(tmp, planning, ROUTES, name, domain="0.012"))
    plans, _ = plan_mission_routes(m, cache_dir=None)
    return plans


def test_route_network_shares_work_and_gives_one_memory_per_route(tmp_path):
    plans = plan_network(tmp_path, "workers = 1", "net.toml")
    by = {p.route.name: p for p in plans}
    assert all(p.memory is not None for p in plans)
    out, tour = by["out"].result, by["tour"].result
    assert tour.pairs[0].edges_evaluated == 0  # its first pair is the route "out", judged already
    np.testing.assert_allclose(np.array(tour.pairs[0].path), np.array(out.pairs[0].path))
    assert by["back"].memory.info["route_goals"] == [1, 0]
    np.testing.assert_allclose(by["back"].memory.poses[0][:2], [0.12, 0.02])
    np.testing.assert_allclose(by["back"].memory.poses[-1][:2], [-0.12, 0.0])


def test_bad_route_is_one_line_naming_the_key(tmp_path):
    from servonav.mission import MissionError, load_mission

    bad = ROUTES.replace("goals = [1, 0]", "goals = [1, 7]")
    with pytest.raises(MissionError, match=r"routes\[1\].goals\[1\]: goal 7 does not exist"):
        load_mission(write_mission(tmp_path, "", bad))


def test_ray_engine_without_ray_is_a_clear_error(tmp_path, monkeypatch):
    import builtins

    from servonav.mission import MissionError, load_mission
    from servonav.pns import plan_mission

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("no ray")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    m = load_mission(write_mission(tmp_path, 'engine = "ray"', domain="0.012"))
    with pytest.raises(MissionError, match=r"planning.engine: .*needs Ray"):
        plan_mission(m)


def test_memories_are_identical_whatever_the_engine_and_workers(tmp_path):
    def saved(plans, tag):
        out = {}
        for p in plans:
            p.memory.save(tmp_path / tag / p.route.name)
            out[p.route.name] = memory_bytes(tmp_path / tag / p.route.name, digest=False)
        return out

    one = saved(plan_network(tmp_path, "workers = 1", "w1.toml"), "w1")
    two = saved(plan_network(tmp_path, "workers = 2", "w2.toml"), "w2")
    assert one == two
    ray = pytest.importorskip("ray")
    try:
        on_ray = saved(plan_network(tmp_path, 'workers = 2\nengine = "ray"', "ray.toml"), "ray")
    finally:
        ray.shutdown()
    assert on_ray == one


def test_early_exit_fails_a_task_that_moves_away(scene, camera):
    from servonav.geometry import nadir
    from servonav.outcome import Outcome
    from servonav.render import render
    from servonav.servo import ServoSettings, make_target, positioning_task
    from servonav.worlds.kinematic import KinematicRobot

    goal, start = nadir(0.0, 0.0, 0.25), nadir(0.01, 0.005, 0.25)
    results = {}
    for ratio in (0.0, 1.25):
        st = ServoSettings.make(dof=2, gain=-0.5, give_up_ratio=ratio)  # a law that pushes away
        view = lambda wMc: render(scene, camera, wMc)  # noqa: E731
        robot = KinematicRobot(view, start)
        target = make_target(st, camera, *view(goal), goal)
        results[ratio] = positioning_task(robot, target, st, "evaluation", goal, robot.true_pose, log=False)
    off, on = results[0.0], results[1.25]
    assert not on.converged and on.outcome is Outcome.DIVERGED and "moved away" in on.reason
    assert not off.converged and on.iterations < off.iterations
    assert on.position_error < 1.5 * np.linalg.norm([0.01, 0.005]) + 0.01
