"""How a positioning task or a navigation ended, as a value.

Every result carries an :class:`Outcome` next to its human-readable ``reason``; code branches on the
outcome, never on the wording of the reason. The JSON outputs keep ``reason`` and add ``outcome``
(the enum's string value).
"""

from __future__ import annotations

import enum


class Outcome(str, enum.Enum):
    """Why a positioning task (``servo.positioning_task``) or a navigation ended.

    Successes: ``CONVERGED`` (a success criterion of the task held: evaluation ε_d/ε_o, or
    navigability ‖u‖ < ε_v), ``SWITCHED`` (a memory-access criterion ended the task early, as a
    success: look-ahead or update criterion), ``COMPLETED`` (navigation: memory access reached the
    end of the memory).

    Failures: ``SINGULAR`` (the interaction matrix has no usable rank: a textureless view),
    ``LEFT_TEXTURE`` (too little of the desired support stays visible), ``DIVERGED`` (the cost rose
    for ``patience`` iterations), ``STALLED`` (the robot stopped short of the goal: a local minimum),
    ``FALSE_CONVERGENCE`` (‖u‖ near ε_v far from the goal: the navigation could switch there),
    ``FAULT`` (the robot reported a fault: reach, joint limit, hover failure), ``BUDGET`` (ε_t or the
    mission's iteration bound ran out), ``LOST`` (navigation: converged in a false minimum, see the
    lost check), ``NOT_STARTED`` (a leg that never ran), ``INTERRUPTED`` (SIGTERM or SIGINT stopped
    the run; what it had done is written before the command ends).
    """

    CONVERGED = "converged"
    SWITCHED = "switched"
    COMPLETED = "completed"
    SINGULAR = "singular"
    LEFT_TEXTURE = "left the texture"
    DIVERGED = "diverged"
    STALLED = "stalled"
    FALSE_CONVERGENCE = "false convergence"
    FAULT = "fault"
    BUDGET = "budget"
    LOST = "lost"
    NOT_STARTED = "not started"
    INTERRUPTED = "interrupted"

    @property
    def success(self) -> bool:
        """True for the outcomes that end a task or a mission as intended."""
        return self in (Outcome.CONVERGED, Outcome.SWITCHED, Outcome.COMPLETED)

    def __str__(self) -> str:
        return self.value


def element_text(index: int, n: int) -> str:
    """Memory element ``index`` of a memory of ``n``, for a person: indices count from 0, as in the JSON
    (``memory_index``), so the last of 48 is "element 47 of 0–47", never a puzzling "47/47"."""
    return f"element {index} of 0–{n - 1}"
