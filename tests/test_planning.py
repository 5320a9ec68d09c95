"""SNA planning blocks on small graphs, with a toy sensor (the planner never sees images)."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.geometry import nadir
from servonav.planning import (
    KingGraph,
    Planner,
    PlanParams,
    Verdict,
    astar,
    convergence_domain,
    lattice_directions,
    nodes_per_side,
    tessellate,
)
from servonav.planning.convergence_domain import centre_target, domain_min
from servonav.planning.virtual_memory import concatenate


class PositionSensor:
    """Toy sensor: the measurement is the position itself; every pose is valid."""

    def measure(self, wMc):
        return wMc[:3, 3].astype(np.float32), np.ones(3, bool)

    def valid(self, wMc):
        return True

    def target(self, settings, measurement, mask, wMc):
        return measurement

    def description(self):
        return {"kind": "position"}

    def feature_description(self, settings):
        return {"kind": "position"}


class ReachChecker:
    """Toy checker: a -> b is navigable when ‖b − a‖ <= reach(direction) and b is not in ``holes``."""

    dof: tuple[int, ...] = ()
    false_convergence = None

    def __init__(self, reach=1.0, holes=(), radius_of=None):
        self.reach, self.holes, self.radius_of = reach, holes, radius_of
        self.calls: list[tuple] = []

    def target(self, wMc_b):
        return wMc_b[:3, 3].copy()

    def judge(self, wMc_a, target, wMc_b):
        d = target - wMc_a[:3, 3]
        self.calls.append((tuple(np.round(wMc_a[:3, 3], 9)), tuple(np.round(target, 9))))
        reach = self.reach if self.radius_of is None else self.radius_of(d)
        inside = any(x0 <= target[0] <= x1 and y0 <= target[1] <= y1 for x0, y0, x1, y1 in self.holes)
        ok = np.linalg.norm(d) <= reach + 1e-9 and not inside
        return Verdict(bool(ok), "ok" if ok else "too far", 1, target_unusable=inside)



def radial_checker(radii: np.ndarray, dirs: np.ndarray) -> ReachChecker:
    """A checker whose extent in lattice direction ``dirs[i]`` is ``radii[i]`` (the direction the
    probe came from: start - centre = -d)."""
    return ReachChecker(radius_of=lambda d: radii[int(np.argmax(dirs @ (-d / np.linalg.norm(d))))])

def test_tessellation_matches_thesis_graph_sizes():
    a, b = nadir(0, 0, 0.5), nadir(0.495, 0, 0.5)
    assert nodes_per_side(0.495, 0.014) == 37
    lat = tessellate(a, b, 0.014, 2, 0.5)
    assert lat.n_nodes == 1369 and lat.shape == (37, 37)
    assert tessellate(a, b, 0.018, 2, 0.5).n_nodes == 841
    assert tessellate(a, b, 0.014, 1).n_nodes == 37
    assert tessellate(a, b, 0.014, 3).n_nodes == 37**3
    for m in (1, 2, 3):
        lat = tessellate(a, nadir(0.3, 0.4, 0.5), 0.05, m, 0.5)
        np.testing.assert_allclose(lat.pose(lat.start), nadir(0, 0, 0.5), atol=1e-12)
        np.testing.assert_allclose(lat.pose(lat.goal), nadir(0.3, 0.4, 0.5), atol=1e-12)
        assert lat.spacing <= 0.05
        pos = lat.positions()
        assert len(pos) == lat.n_nodes
        if m >= 2:  # the lattice extends half the length across the segment, on both sides
            across = (pos - pos[0]) @ lat.axes[1]
            assert np.ptp(across) == pytest.approx(0.5, abs=0.06)


def test_lattice_directions():
    d2 = lattice_directions(2)
    assert d2.shape == (8, 3)
    np.testing.assert_allclose(d2[0], [1, 0, 0])
    np.testing.assert_allclose(d2[1], [np.sqrt(0.5), np.sqrt(0.5), 0])
    np.testing.assert_allclose(d2[2], [0, 1, 0])  # counter-clockwise
    assert lattice_directions(3).shape == (26, 3)
    assert len({tuple(np.round(v, 6)) for v in lattice_directions(3)}) == 26
    np.testing.assert_allclose(np.linalg.norm(lattice_directions(3), axis=1), 1)
    np.testing.assert_allclose(lattice_directions(1, [0, 2, 0]), [[0, 1, 0], [0, -1, 0]])


def test_straight_line_is_the_first_proposal():
    lat = tessellate(nadir(0, 0, 1), nadir(2, 0, 1), 0.2, 2)
    path, cost, _ = astar(KingGraph(lat))
    assert cost == pytest.approx(2.0) and len(path) == 11


def test_convergence_domain_finds_the_extent_per_direction():
    radii = np.array([0.05, 0.03, 0.02, 0.07, 0.05, 0.03, 0.02, 0.07])
    dirs = lattice_directions(2)

    chk = radial_checker(radii, dirs)
    dom = convergence_domain(chk, nadir(0, 0, 1), dirs, 0.004, 100)
    np.testing.assert_allclose(dom.extents, np.floor(radii / 0.004 + 1e-9) * 0.004)
    assert dom.d_min == pytest.approx(0.02)
    assert dom.tasks == sum(int(r / 0.004 + 1e-9) + 1 for r in radii)
    capped = convergence_domain(ReachChecker(reach=9), nadir(0, 0, 1), dirs, 0.01, 5)
    assert capped.extents == [pytest.approx(0.05)] * 8 and all(capped.capped)


def test_reinitialization_adds_nodes_and_edges_are_simulated_once():
    # spacing 1.0 > reach 0.95: every edge fails; one more node per side gives spacing 10/11 < 0.95
    chk = ReachChecker(reach=0.95)
    pl = Planner(PositionSensor(), chk, PlanParams(domain=1.0, workers=1, refine="reinit"))
    res = pl.plan([nadir(0, 0, 1), nadir(10, 0, 1)])
    pair = res.pairs[0]
    assert res.success
    assert pair.reinitializations == 1 and pair.nodes_initial == 11 * 11
    assert pair.nodes_final == 12 * 13 > pair.nodes_initial
    assert len(res.path_poses) == 12
    assert len(chk.calls) == len(set(chk.calls)) == pair.edges_evaluated
    assert pair.edges_rejected > 0 and len(res.to_json()["rejected_edges"]) == pair.edges_rejected


def test_local_refinement_splits_rejected_edges_instead_of_reinitializing():
    # spacing 1.0 > reach 0.95: each straight edge fails once and is split into two of 0.5 m
    chk = ReachChecker(reach=0.95)
    res = Planner(PositionSensor(), chk, PlanParams(domain=1.0, workers=1)).plan(
        [nadir(0, 0, 1), nadir(10, 0, 1)])
    pair = res.pairs[0]
    assert res.success and pair.reinitializations == 0 and pair.searches == 2
    assert pair.edges_split == pair.edges_rejected == 10 and pair.edges_evaluated == 30
    assert pair.nodes_final == 11 * 11 + 10
    assert len(res.path_poses) == 21
    steps = np.diff([M[0, 3] for M in res.path_poses])
    np.testing.assert_allclose(steps, 0.5)
    assert len(chk.calls) == len(set(chk.calls)) == pair.edges_evaluated
    # a reach below the deepest split (1/2^3 of the spacing) leaves nothing to split: disconnected
    res = Planner(PositionSensor(), ReachChecker(reach=0.1), PlanParams(domain=1.0, workers=1,
                                                                        max_reinit=0)).plan(
        [nadir(0, 0, 1), nadir(3, 0, 1)])
    assert not res.success and res.pairs[0].edges_split > 0


def test_domain_min_stops_at_the_first_failure_with_the_same_d_min():
    radii = np.array([0.05, 0.03, 0.02, 0.07, 0.05, 0.03, 0.02, 0.07])
    dirs = lattice_directions(2)

    full = convergence_domain(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100)
    fast = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100)
    assert fast.d_min == full.d_min == pytest.approx(0.02)
    assert fast.tasks == 8 * 6 < full.tasks and fast.lower_bound
    assert all(f <= e + 1e-12 for f, e in zip(fast.extents, full.extents, strict=True))


def test_gives_up_after_max_reinit():
    pl = Planner(PositionSensor(), ReachChecker(reach=0.1), PlanParams(domain=1.0, max_reinit=2,
                                                                       workers=1, refine="reinit"))
    res = pl.plan([nadir(0, 0, 1), nadir(3, 0, 1)])
    assert not res.success and "re-initializations" in res.reason
    assert res.pairs[0].reinitializations == 2


def test_detour_around_unusable_targets_and_multi_goal_concatenation():
    hole = (0.3, -0.35, 0.7, 0.35)  # measurements inside cannot be servoed to
    chk = ReachChecker(reach=1.5, holes=[hole])
    goals = [nadir(0, 0, 1), nadir(1, 0, 1), nadir(1, 1, 1)]
    res = Planner(PositionSensor(), chk, PlanParams(domain=0.1, workers=1)).plan(goals)
    assert res.success
    p1 = res.pairs[0].path
    assert len(res.path_poses) == len(p1) + len(res.pairs[1].path) - 1  # goal 1 stored once
    assert res.goal_indices == [0, len(p1) - 1, len(res.path_poses) - 1]
    for i, g in zip(res.goal_indices, goals, strict=True):
        np.testing.assert_allclose(res.path_poses[i], g)
    ys = [abs(M[1, 3]) for M in p1]
    assert max(ys) > 0.35  # around the hole
    assert not any(hole[0] <= M[0, 3] <= hole[2] and hole[1] <= M[1, 3] <= hole[3] for M in p1)
    assert len(chk.calls) == len(set(chk.calls))


def test_parallel_evaluation_gives_the_same_plan():
    goals = [nadir(0, 0, 1), nadir(1, 0, 1)]
    hole = [(0.3, -0.35, 0.7, 0.35)]
    a = Planner(PositionSensor(), ReachChecker(1.5, hole), PlanParams(domain=0.1, workers=1)).plan(goals)
    b = Planner(PositionSensor(), ReachChecker(1.5, hole), PlanParams(domain=0.1, workers=2)).plan(goals)
    assert b.workers == 2
    np.testing.assert_allclose(np.array(a.path_poses), np.array(b.path_poses))
    assert a.pairs[0].edges_evaluated == b.pairs[0].edges_evaluated


def test_concatenate():
    p = [np.eye(4) * i for i in range(1, 4)]
    q = [p[-1], np.eye(4) * 7]
    poses, goals = concatenate([p, q])
    assert len(poses) == 4 and goals == [0, 2, 3]
    assert len(poses) == 4 and goals == [0, 2, 3]


def test_domain_min_bisection_finds_the_same_d_min_with_fewer_steps():
    radii = np.array([0.25, 0.13, 0.09, 0.3, 0.2, 0.11, 0.094, 0.27])
    dirs = lattice_directions(2)

    sweep = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100)
    fast = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100, search="bisect")
    assert fast.d_min == sweep.d_min == pytest.approx(0.088)
    assert fast.tasks < sweep.tasks / 2
    capped = domain_min(ReachChecker(reach=9), nadir(0, 0, 1), dirs, 0.01, 5, search="bisect")
    assert capped.d_min == pytest.approx(0.05) and all(capped.capped)


@pytest.mark.parametrize("prior", [0.088, 0.092, 0.06, 0.004, 0.3, 0.4, 1.0, float("inf")])
def test_domain_min_from_a_prior_finds_the_same_d_min(prior):
    """A prior (the pair's 2-DoF d_min) brackets the bisection: the same d_min wherever it lies (below,
    at, above the boundary, beyond the cap), in a few steps where it is close."""
    radii = np.array([0.25, 0.13, 0.09, 0.3, 0.2, 0.11, 0.094, 0.27])
    dirs = lattice_directions(2)
    plain = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100, search="bisect")
    fast = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100, search="bisect",
                      prior=prior)
    assert fast.d_min == plain.d_min == pytest.approx(0.088)
    if abs(prior - 0.088) < 0.005:
        assert fast.tasks <= 2 * len(dirs) < plain.tasks
    capped = domain_min(ReachChecker(reach=9), nadir(0, 0, 1), dirs, 0.01, 5, search="bisect", prior=prior)
    assert capped.d_min == pytest.approx(0.05) and all(capped.capped)
    sweep = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100, prior=prior)
    assert sweep.tasks == 23 * len(dirs)  # the thesis' sweep ignores it: every step from δ


def test_a_domain_expected_near_its_cap_is_bracketed_from_the_cap_down():
    """``prior = inf`` (a servo with the bootstrap: its basin is its registration's, a fraction of the
    view): the cap, then half of it, ... until every direction converges, then the bisection: the same
    d_min as the doubling from δ, in fewer steps where d_min is near the cap, more where it is far."""
    radii = np.array([0.25, 0.13, 0.3, 0.27, 0.2, 0.11, 0.3, 0.35])
    dirs = lattice_directions(2)
    for cap in (40, 70, 100):
        up = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.002, cap, search="bisect")
        down = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.002, cap, search="bisect",
                          prior=float("inf"))
        assert down.d_min == up.d_min == pytest.approx(min(0.11, cap * 0.002))
    near = [domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.002, 70, search="bisect",
                       prior=p).tasks for p in (None, float("inf"))]
    assert near[1] < near[0]
    capped = domain_min(ReachChecker(reach=9), nadir(0, 0, 1), dirs, 0.01, 5, search="bisect",
                        prior=float("inf"))
    assert capped.d_min == pytest.approx(0.05) and all(capped.capped) and capped.tasks == len(dirs)


def test_a_bootstrap_servos_first_domain_is_expected_at_its_registrations_reach():
    """The planner's first domain of a servo with the bootstrap is bracketed from the ground a shift of
    1 − MIN_OVERLAP of the view's smaller side covers at the pair's height (its basin is the
    registration's); from the cap down without a camera to say so; from δ up without the bootstrap."""
    from types import SimpleNamespace

    from servonav.camera import Camera
    from servonav.planning.stage import _first_prior
    from servonav.registration import MIN_OVERLAP

    cam = Camera(160, 120, 150.0, 160.0, 80.0, 60.0)
    a, b = nadir(-0.05, 0.0, 0.2), nadir(0.05, 0.0, 0.3)
    booted = SimpleNamespace(settings=SimpleNamespace(bootstrap=True), sensor=SimpleNamespace(camera=cam))
    reach = (1 - MIN_OVERLAP) * min(160 / 150.0, 120 / 160.0) * 0.25
    assert _first_prior(booted, a, b) == pytest.approx(reach)
    blind = SimpleNamespace(settings=SimpleNamespace(bootstrap=True), sensor=SimpleNamespace())
    assert _first_prior(blind, a, b) == float("inf")
    plain = SimpleNamespace(settings=SimpleNamespace(bootstrap=False), sensor=SimpleNamespace(camera=cam))
    assert _first_prior(plain, a, b) is None
    # a prior beyond the cap brackets from the cap down: the same d_min as a prior of inf
    radii = np.array([0.25, 0.13, 0.3, 0.27, 0.2, 0.11, 0.3, 0.35])
    dirs = lattice_directions(2)
    runs = [domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.002, 70, search="bisect",
                       prior=p) for p in (float("inf"), 0.2, 0.1)]
    assert runs[0].tasks == runs[1].tasks and all(r.d_min == pytest.approx(0.11) for r in runs)


def test_a_bisection_step_stops_at_its_first_failure_and_tries_that_direction_first():
    """A failing step of the bisection runs its directions in order until one fails (the verdict is
    known): the rest are not run, and the direction that failed goes first at the next step, so a
    failing step costs one task where one direction bounds the domain. The same d_min; every extent
    still a lower bound of its direction's reach."""
    radii = np.array([0.25, 0.13, 0.3, 0.27, 0.2, 0.11, 0.3, 0.089])  # the last direction bounds it
    dirs = lattice_directions(2)
    checker = radial_checker(radii, dirs)
    fast = domain_min(checker, nadir(0, 0, 1), dirs, 0.004, 100, search="bisect")
    sweep = domain_min(radial_checker(radii, dirs), nadir(0, 0, 1), dirs, 0.004, 100)
    assert fast.d_min == sweep.d_min == pytest.approx(0.088)
    assert all(e <= r + 1e-9 for e, r in zip(fast.extents, radii, strict=True))
    assert sum("not run" in r for r in fast.reasons) >= len(dirs) - 2
    bounded = int(np.argmin(radii))
    assert "not run" not in fast.reasons[bounded] and "converging" not in fast.reasons[bounded]
    full_steps = sum(1 for k in (1, 2, 4, 8, 16, 32) if k * 0.004 <= radii.min())  # every direction
    assert fast.tasks <= full_steps * len(dirs) + 8 * len(dirs)  # the failing steps: one task or two


def test_checkers_of_one_rendered_model_share_their_centre_target_and_a_worlds_do_not(scene, camera):
    """The planner's 2- and 4-DoF checkers of one model (their pyramids one) serve one centre target;
    a checker whose desired images come from the world (the real configuration: a noisy view, never
    the same twice) builds its own and draws nothing from the world for a key."""
    from servonav.features import FeatureSpec
    from servonav.planning.navigability import ServoNavigability
    from servonav.sensors.plane_camera import CameraSensor
    from servonav.servo import ServoSettings

    st = {d: ServoSettings.make(dof=d, feature=FeatureSpec("mind", 1.0), levels=3) for d in (2, 4)}
    model = CameraSensor(scene, camera)
    two, four = ServoNavigability(model, st[2]), ServoNavigability(model, st[4])
    centre = nadir(0.01, 0.0, 0.25)
    assert two.target_key(centre) == four.target_key(centre) is not None
    assert centre_target(two, centre) is centre_target(four, centre)
    assert four.target_key(nadir(0.02, 0.0, 0.25)) != four.target_key(centre)
    draws = []
    world = CameraSensor(scene, camera, view=lambda wMc: draws.append(1) or model.measure(wMc))
    real = ServoNavigability(world, st[4])
    assert real.target_key(centre) is None and draws == []
    assert centre_target(real, centre) is not centre_target(four, centre) and len(draws) == 1


def test_a_lock_step_builds_its_centre_target_once_per_centre():
    checker = ReachChecker()
    built = []
    checker.target = lambda wMc: built.append(1) or wMc[:3, 3].copy()
    a, b = nadir(0, 0, 1), nadir(0.1, 0, 1)
    assert centre_target(checker, a) is centre_target(checker, a) and len(built) == 1
    centre_target(checker, b)
    centre_target(checker, a)
    assert len(built) == 3  # the last centre only: a changed centre is never served stale
