"""The mission-file reference page (``reference/mission.md``), generated from the schema.

Every table and key comes from the pydantic models of :mod:`servonav.mission`: a key's meaning is its
``Field(description=...)``, its unit the ``unit`` of its JSON schema, its thesis default the schema's
(or the thesis' constant where the schema leaves it to the profile); the field profile's method and
derived thresholds come from :mod:`servonav.profiles`. ``python docs/gen_mission.py`` prints the page.
"""

from __future__ import annotations

import sys
import types
import typing
from dataclasses import dataclass, field
from importlib import resources

from servonav import mission, profiles
from servonav.navigation import goal_tolerance
from servonav.planning.stage import PlanParams
from servonav.servo import ServoSettings

#: The thesis profile's constants, where the schema leaves a key to the profile (``None``).
THESIS = {"servo": ServoSettings(), "planning": PlanParams()}
NAMES = {float: "number", int: "integer", bool: "boolean", str: "string"}
COLUMNS = ("key", "type", "unit", "thesis", "field", "meaning")


@dataclass
class Section:
    """One table of the file: its model, its dotted name ("servo", "world.lighting"; "" at the top
    level), its TOML headers ("[servo]"; "[[goals]]" and "[start]" share a model) and what each is."""

    model: type
    name: str
    headers: list[str] = field(default_factory=list)
    about: list[str] = field(default_factory=list)


def table_of(tp: object) -> tuple[type, bool] | None:
    """The table model an annotation holds (``X``, ``X | None``, ``list[X]``) and whether it is an
    array of tables; None for a plain value."""
    if isinstance(tp, type) and hasattr(tp, "model_fields"):
        return tp, False
    args = typing.get_args(tp)
    if typing.get_origin(tp) is list and args and table_of(args[0]):
        return table_of(args[0])[0], True
    found = [t for t in map(table_of, args) if t]
    return found[0] if found else None


def sections() -> list[Section]:
    """Every table of a mission file, depth first from the top level."""
    out = [Section(mission.MissionFile, "")]
    _add_tables(out, mission.MissionFile, "")
    return out


def _add_tables(out: list[Section], model: type, prefix: str) -> None:
    for key, f in model.model_fields.items():
        table = table_of(f.annotation)
        if table is None:
            continue
        name = prefix + key
        header = f"[[{name}]]" if table[1] else f"[{name}]"
        same = next((s for s in out if s.model is table[0]), None)
        if same is None:
            same = Section(table[0], name)
            out.append(same)
            _add_tables(out, table[0], name + ".")
        same.headers.append(header)
        same.about.append(f.description or "")


def anchor(section: Section) -> str:
    return section.name.replace(".", "-") or "top-level"


# --- types ---------------------------------------------------------------------------------------------

def toml(value: object) -> str:
    """A value as a TOML file writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(map(toml, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml(v)}" for k, v in value.items()) + "}"
    return str(value)


def one_of(values) -> str:
    return "one of " + ", ".join(map(toml, values))


def plural(noun: str) -> str:
    first, _, rest = noun.partition(" ")
    return f"{first}s {rest}".strip()


def bounds(metadata) -> str:
    """The range the constraints of ``metadata`` allow: " > 0", " in [0, 2]", " (at least 2)"."""
    items = [x for m in metadata for x in (getattr(m, "metadata", None) or [m])]
    b = {k: getattr(m, k) for m in items for k in ("gt", "ge", "lt", "le", "min_length")
         if getattr(m, k, None) is not None}
    lo = ("(", b["gt"]) if "gt" in b else ("[", b["ge"]) if "ge" in b else None
    hi = (")", b["lt"]) if "lt" in b else ("]", b["le"]) if "le" in b else None
    text = ""
    if lo and hi:
        text = f" in {lo[0]}{toml(lo[1])}, {toml(hi[1])}{hi[0]}"
    elif lo:
        text = f" {'>' if lo[0] == '(' else '≥'} {toml(lo[1])}"
    elif hi:
        text = f" {'<' if hi[0] == ')' else '≤'} {toml(hi[1])}"
    return text + (f" (at least {b['min_length']})" if "min_length" in b else "")


def noun(tp: object, metadata=()) -> str:
    """A readable type: "number > 0", "list of 2 numbers", 'one of "a", "b"'."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        return noun(args[0], (*metadata, *args[1:]))
    if origin is typing.Literal:
        return one_of(args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(noun(a) for a in args if a is not type(None))
    if origin is tuple:
        return f"list of {len(args)} {plural(noun(args[0]))}"
    if origin is list:
        return f"list of {plural(noun(args[0]))}" + bounds(metadata)
    if origin is dict:
        return f"table of name = {noun(args[1])}"
    return NAMES.get(tp, getattr(tp, "__name__", str(tp))) + bounds(metadata)


def type_text(section: Section, key: str, f) -> str:
    th = profiles.FIELD_THRESHOLDS.get((section.name, key))
    if th is not None:
        units = ", ".join(profiles.UNITS[th.kind])
        return f"{th.kind}: a number in {th.si} or a string with a unit ({units})"
    if "enum" in (f.json_schema_extra or {}):
        return one_of(f.json_schema_extra["enum"])
    table = table_of(f.annotation)
    if table is not None:
        return "array of tables" if table[1] else "table"
    return noun(f.annotation, f.metadata)


# --- defaults ------------------------------------------------------------------------------------------

def thesis_default(section: Section, key: str, f) -> str:
    """What a key the file does not name gets under ``profile = "thesis"`` ("—": nothing)."""
    if f.is_required():
        return "required"
    table = table_of(f.annotation)
    if table is not None and not table[1]:
        return "—" if f.default is None else "its keys' defaults"
    if f.default is not None:
        return toml(f.default)
    if (section.name, key) == ("servo", "goal_tolerance"):
        s = THESIS["servo"]
        return f"{toml(goal_tolerance(s))} ({toml(goal_tolerance(s) / s.eps_d)} × eps_d)"
    value = getattr(THESIS.get(section.name), key, None)
    return "—" if value is None else toml(value)


def derived(th: profiles.Threshold) -> str:
    """A field-profile threshold in the view's unit, with its formula."""
    k = f"{th.field:g}"
    if th.kind == "angle":
        return f"{k} px at f ({k} / f rad)"
    if th.kind == "speed":
        return f"{k} ground px × λ (Z/f at the lowest goal)"
    return f"{k} ground px (Z/f at the lowest goal)"


def field_default(section: Section, key: str, f) -> str:
    """What a key the file does not name gets under ``profile = "field"``."""
    at = (section.name, key)
    field = profiles.FIELD_METHOD | profiles.FIELD_RATE
    if at in field:
        return toml(field[at])
    if at in profiles.FIELD_THRESHOLDS:
        return derived(profiles.FIELD_THRESHOLDS[at])
    if at == ("planning", "max_extent_steps"):
        steps, share = THESIS["planning"].max_extent_steps, profiles.EXTENT_VIEW
        return (f"max({steps}, ⌈{share:g} × min(width, height) / δ⌉), δ in ground px: the probes reach "
                f"{share:g} of the view's smaller side")
    return thesis_default(section, key, f)


# --- the page ------------------------------------------------------------------------------------------

def meaning(section: Section, key: str, f) -> str:
    notes = []
    if section.name == "world" and key in mission.ROBOT_KEYS:
        robots = ", ".join(map(toml, mission.ROBOT_KEYS[key]))
        notes.append(f"for robot = {robots} only: refused for another robot")
    if f"{section.name}.{key}" in mission.RUN_TIME_KEYS:
        notes.append("a run-time key: not in the memory's digest")
    table = table_of(f.annotation)
    if table is not None:
        sub = next(s for s in sections() if s.model is table[0])
        notes.append(f"[its keys](#{anchor(sub)})")
    return (f.description or "") + (f" (*{'; '.join(notes)}*)" if notes else "")


def cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table_rows(section: Section) -> list[str]:
    rows = [f"| {' | '.join(COLUMNS)} |", "|" + "---|" * len(COLUMNS)]
    for key, f in section.model.model_fields.items():
        unit = (f.json_schema_extra or {}).get("unit", "")
        values = (f"`{key}`", type_text(section, key, f), unit, thesis_default(section, key, f),
                  field_default(section, key, f), meaning(section, key, f))
        rows.append("| " + " | ".join(map(cell, values)) + " |")
    return rows


def section_text(section: Section) -> str:
    heading = ", ".join(f"`{h}`" for h in section.headers) if section.name else "Top level"
    about = [f"`{h}`: {a}." for h, a in zip(section.headers, section.about, strict=True)] or [
        "The keys outside any table, and the tables themselves."]
    return "\n\n".join([f"## {heading} {{ #{anchor(section)} }}", *about, "\n".join(table_rows(section))])


def profile_list() -> str:
    method = ", ".join(f"`{t}.{k} = {toml(v)}`" for (t, k), v in profiles.FIELD_METHOD.items())
    resolved = ", ".join(f"`{k}` under {v:g}" for k, v in profiles.RESOLVED.items())
    units = "; ".join(f"{kind}: {', '.join(u)}" for kind, u in profiles.UNITS.items())
    return f"""The root key `profile` chooses what the keys a file does not name get:

* `"field"` (the default): the method that holds on a real map from another date ({method}) and
  every threshold the thesis states in metres, m/s or radians derived from the view, in **ground
  pixels**: g = Z / f, the metres one image pixel covers on the scene plane at the lowest goal's
  height Z (a task's desired pose), f the focal length in pixels. One mission then behaves alike
  from 25 cm to 1 km.
* `"thesis"`: the thesis' law, constants and criteria exactly (the schema's own defaults). The
  thesis benchmarks name it.

A key the file names always wins, as a number in its SI unit or as a string with a unit:
`eps_d = "0.2 px"`, `delta = "5 cm"`, `eps_o = "0.1 deg"` (units {units}; `px` is a ground pixel,
for an angle a pixel at the focal length, for a speed a ground pixel × λ per second). A named
threshold below what the camera resolves ({resolved}, in px) gets a one-line warning.
`servo.json`, `plan.json`, `navigation.json` and `teach.json` state the `profile`, the `view` and
every effective threshold with its value, unit and source ("mission", "profile" or "derived"):
see [Commands and outputs](interface.md)."""


def intro() -> str:
    demo = resources.files("servonav.data").joinpath("demo.toml").read_text(encoding="utf-8")
    return f"""# Mission file

<!-- generated by docs/gen_mission.py from the schema in servonav.mission: edit the schema, not this page -->

A mission is a TOML file: the model of the scene (`[scene]`), the world the robot moves in
(`[world]`), the camera, the settings of the servo, of the planner and of PT&R, and the goals.
Every command but `report` reads one; `servonav servo` reads a *task file*, the same tables with
`[initial]` and `[desired]` poses instead of `[[goals]]`. File names in it are relative to it.
Every key is checked before any work: an unknown key (with the nearest known one), a wrong type, a
value out of range or a missing required key is one line naming the file, the key and the reason,
exit code 2 (see the [error catalogue](errors.md)). Numbers are finite, a boolean is not a number
and an integer key takes no fraction.

The shipped demo mission (`src/servonav/data/demo.toml`; `servonav demo --out DIR` copies it into
`DIR/input/`):

```toml
{demo.rstrip()}
```

## Profiles and units

{profile_list()}

## The tables

Each table below lists its keys: the type, the unit (SI unless said), the default under
`profile = "thesis"` and under `profile = "field"` ("—": none; the meaning says what its absence
does) and the meaning. A *run-time* key does not enter the digest a memory carries: a memory
planned with another value of it is still accepted."""


def mission_reference() -> str:
    """The Markdown of the page ``reference/mission.md``."""
    return "\n\n".join([intro(), *map(section_text, sections())]) + "\n"


if __name__ == "__main__":
    sys.stdout.write(mission_reference())
