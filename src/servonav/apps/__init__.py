"""One module per ``servonav`` subcommand: each exposes ``run(args) -> int``; and what their messages
share."""

from __future__ import annotations

from ..outcome import Outcome

# The README's keys for a model from another date or sensor ("A model from another date"): (section,
# key, value as the mission writes it, does the mission already have it)
CROSS_DATE_KEYS = (
    ("servo", "feature", '"mind"', lambda s, p: s.feature.kind in ("mind", "cfog")),
    ("servo", "levels", "4", lambda s, p: s.levels > 1),
    ("servo", "bootstrap", "true", lambda s, p: s.bootstrap),
    ("servo", "final_registration", '"cfog"', lambda s, p: s.final_registration != "none"),
    ("planning", "domain_ratio", "0.5", lambda s, p: p.domain_ratio < 1.0),
)


def length_text(metres: float) -> str:
    """A length as a person reads it: millimetres below a metre, metres from there."""
    return f"{metres * 1e3:.3f} mm" if abs(metres) < 1.0 else f"{metres:.3f} m"


def cross_date_hint(outcome: Outcome, settings, planning) -> str | None:
    """What to try where a navigation was lost with a servo that lacks the README's keys for a model
    from another date (``settings`` the mission's servo settings, ``planning`` its ``[planning]``
    table), or None: a world that differs from its model that much is the usual cause of a lost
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
            f"follows (another date, season or sensor); the README's keys for that case: {keys}{again}")
