"""One module per ``servonav`` subcommand: each exposes ``run(args) -> int``; and what their messages
share."""

from __future__ import annotations

from pathlib import Path

from ..gis import write_geojson
from ..io import signals_held, write_json
from ..outcome import Outcome
from ..profiles import FIELD_METHOD


def _toml(v) -> str:
    return str(v).lower() if isinstance(v, bool) else (f'"{v}"' if isinstance(v, str) else str(v))


# The field profile's method for a model from another date or sensor (servonav.profiles): (section,
# key, value as the mission writes it, does the mission already have it)
_HAS = {"feature": lambda s, p: s.feature.kind in ("mind", "cfog"), "levels": lambda s, p: s.levels > 1,
        "bootstrap": lambda s, p: s.bootstrap,
        "final_registration": lambda s, p: s.final_registration != "none",
        "domain_ratio": lambda s, p: p.domain_ratio < 1.0}
CROSS_DATE_KEYS = tuple((sec, key, _toml(val), _HAS[key]) for (sec, key), val in FIELD_METHOD.items())


def length_text(metres: float, scale_m: float | None = None) -> str:
    """A length as a person reads it in the unit of its scale ``scale_m`` (the mission's depth; default
    the length itself): millimetres below a metre, metres from there."""
    ref = abs(metres) if scale_m is None else abs(scale_m)
    return f"{metres * 1e3:.3f} mm" if ref < 1.0 else f"{metres:.3f} m"


def cross_date_hint(outcome: Outcome, settings, planning) -> str | None:
    """What to try where a navigation was lost with a servo that lacks the field profile's keys for a
    model from another date (``settings`` the mission's servo settings, ``planning`` its
    ``[planning]`` table), or None: a world that differs from its model that much is the usual cause of a lost
    robot, and the message names the keys the mission does not set yet."""
    if outcome is not Outcome.LOST:
        return None
    missing = [(sec, key, val) for sec, key, val, has in CROSS_DATE_KEYS if not has(settings, planning)]
    if not missing:
        return None
    keys = "; ".join(f"[{sec}] {key} = {val}" for sec, key, val in missing)
    replan = any(sec == "planning" or key == "feature" for sec, key, _ in missing)  # the memory changes
    again = ", then plan again" if replan else ""
    return ("hint: a robot gets lost where the world differs from the model more than this servo "
            f"follows (another date, season or sensor); the field profile (profile = \"field\", the "
            f"default) sets for that case: {keys}{again}")


def verdict_line(mission, res, data: dict) -> str:
    """The navigation's verdict for a user: reached or not, the tolerance it was judged against and
    where it comes from, why it stopped, the distances in the unit of the mission's scale, and the
    robot's time beside the computer's."""
    scale = mission.view.depth_m if mission.view is not None else None
    tol = data.get("goal_tolerance_m")
    source = mission.effective.get("servo.goal_tolerance", {}).get("source", "")
    err = res.final_position_error
    verdict = "reached the goal" if res.reached_goal else "did not reach the goal"
    within = "" if tol is None else f" (tolerance {length_text(tol, scale)}, {source}: servo.goal_tolerance)"
    robot_s = res.iterations * mission.settings.dt
    return (f"{verdict}{within}: {res.reason}; {res.memory_updates} memory updates, {res.iterations} "
            f"iterations, final error {length_text(err, scale) if err is not None else 'unknown'}, "
            f"travelled {length_text(res.distance_travelled, scale)} in {robot_s:.4g} s of robot time "
            f"({res.seconds:.2f} s of computing)")


def write_records(out: Path, data: dict, rec, memory, geojson: bool = True) -> None:
    """``navigation.json``, with ``geojson`` ``navigation.geojson``, and (``rec``: an MCAP recorder)
    the MCAP log of a navigation (its ``costs`` and ``memory_index`` against the memory's images),
    whole: a signal while they are written waits until they are (navigate, fly, repeat)."""
    with signals_held():
        write_json(out / "navigation.json", data)
        if geojson:
            write_geojson(out / "navigation.geojson", data)
        if rec is not None:
            rec.finish(data["costs"], data["memory_index"], desired=lambda i: memory.measurements[i])
    if rec is not None:
        print(rec.written())


def learn_into(out: Path, args, mission, memory, views: dict, completed: bool, outcome: str) -> dict:
    """``--learn``: ``OUT/memory``, the input memory plus this run's views as experiences
    (:func:`servonav.experiences.learned`; the input memory is not touched); the report that goes in
    ``navigation.json`` (``learned``), and one line for the user."""
    from ..experiences import learned, provenance

    world = mission.raw.world.texture if mission.raw.world is not None else "the model"
    run = provenance(out.name, str(world), getattr(args, "date", None))
    new, report = learned(memory, views, completed, outcome, run, mission.raw.memory.experiences)
    if new is not None:
        new.save(out / "memory")
        report["memory"] = str(out / "memory")
    print(f"learned: {report['reason']}" + (f"; wrote {out / 'memory'}" if new is not None else ""))
    return report
