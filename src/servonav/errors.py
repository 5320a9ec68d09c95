"""The errors of bad input.

* :class:`InputError` ``(key, reason)``: raised by stages, worlds and sensors, which know the setting
  (a dotted mission key such as ``world.lighting.ambient``) but not the file it came from.
* :class:`MissionError` ``(path, key, reason)``: what the command line reports, one line
  ``FILE: KEY: REASON`` and exit code 2; the composition root turns an :class:`InputError` into it
  (:meth:`InputError.in_file`).
* :class:`MissionWarning`: input that runs but will not do what it says (``FILE: KEY: REASON`` too);
  the command line prints it as one line and goes on.
"""

from __future__ import annotations

from pathlib import Path

SUBKEY = "\x00"  # a pydantic validator's message "\x00key\x00 reason" is about that key of its table


class MissionError(ValueError):
    """Bad input: names the file, the key and the reason."""

    def __init__(self, path: str | Path, key: str, reason: str) -> None:
        self.path, self.key, self.reason = str(path), key, reason
        super().__init__(f"{path}: {key}: {reason}" if key else f"{path}: {reason}")

    def __reduce__(self):  # picklable: raised in the planner's worker processes too
        return (type(self), (self.path, self.key, self.reason))


class MissionWarning(UserWarning):
    """A mission that loads but cannot do what its keys ask (e.g. a start that differs from a goal in
    a DoF the servo does not control)."""


class InputError(ValueError):
    """A setting that cannot be used: ``key`` is its dotted mission key, ``reason`` says why."""

    def __init__(self, key: str, reason: str) -> None:
        self.key, self.reason = key, reason
        super().__init__(f"{key}: {reason}" if key else reason)

    def __reduce__(self):
        return (type(self), (self.key, self.reason))

    def in_file(self, path: str | Path) -> MissionError:
        """The command line's error for this setting of the mission file ``path``."""
        return MissionError(path, self.key, self.reason)


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like KeyboardInterrupt (cleanup runs, workers are stopped; the command
    line raises it in the main thread)."""


def _format_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("function-after", "function-before", "tagged-union") or str(part).startswith(
            ("int", "float", "str", "list", "tuple", "literal")
        ) and out:
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def validation_error(exc, prefix: str = "") -> InputError:
    """The first error of a pydantic validation (``exc``: a ``pydantic.ValidationError``) as an
    :class:`InputError` naming the dotted key (under ``prefix``, e.g. ``"world.lighting"``) and the
    reason."""
    err = exc.errors()[0]
    key = _format_loc(err["loc"])
    if prefix:
        key = prefix if key == "(top level)" else f"{prefix}.{key}"
    msg = err["msg"].removeprefix("Value error, ")
    if msg.startswith(SUBKEY):  # a table validator naming one of its keys
        sub, msg = msg[len(SUBKEY):].split(SUBKEY + " ", 1)
        return InputError(f"{key}.{sub}", msg)
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
    elif err["type"] == "missing" and err["loc"] and isinstance(err["loc"][-1], int):
        key = _format_loc(err["loc"][:-1])  # a tuple with too few items
        msg = f"too few values: item {err['loc'][-1]} is missing"
    elif err["type"] == "missing":
        msg = "missing required key"
    elif "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], dict):
        msg = f"{msg} (got {err['input']!r})"
    return InputError(key, msg)
