"""What is wrong with a configuration file (a mission, a campaign, an airframe), said as
(field path, reason) pairs.

:class:`Problem` is one finding; :class:`ConfigError` carries every finding of one file
(the mission's ``MissionError``, the campaign's ``CampaignError``, the airframe file's
``ValueError`` are built from them). A single
problem prints as one line, ``file: field: reason``.

:func:`schema_problems` reads a pydantic ``ValidationError`` into problems, for every schema
of the project (missions, campaigns): the field is the path into the user's data (a union's
member tags, which pydantic inserts into its error locations, are told from data keys by
walking the data itself), and the reason is pydantic's message made plain: an unknown key
with the nearest known key, a NaN or an infinity said as such, a number written with its
unit pointed at the key name. Choosing the schema class at a location (to list the keys
allowed there) reads pydantic's tags: a model member is tagged with its class name, a
discriminated member with its discriminator value (pydantic 2; the dependency is pinned
below 3 for this).
"""

from __future__ import annotations

import difflib
import math
import re
import typing
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

__all__ = ["Problem", "ConfigError", "SchemaProblem", "schema_problems",
           "format_loc", "suggest_key"]


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a file: the field (a path such as ``aircraft[1].lateral_m``)
    and why."""

    field: str
    reason: str

    def __str__(self) -> str:
        return f"{self.field}: {self.reason}"


class ConfigError(ValueError):
    """A configuration file that cannot be used; ``problems`` lists every (field, reason)."""

    def __init__(self, problems: list[Problem], source: str = "mission") -> None:
        self.problems = problems
        self.source = source
        if len(problems) == 1:  # one line: the file, the field, the reason
            super().__init__(f"{source}: {problems[0]}")
        else:
            lines = "\n".join(f"  - {p}" for p in problems)
            super().__init__(f"{source}: {len(problems)} problems\n{lines}")


_UNIT_SUFFIX = re.compile(r"_(deg|rad|m|mps|s|ms|hz|per_s|fps|kts|ft|km|kmh)$")


def suggest_key(key: str, allowed: list[str], units_hint: bool = True) -> str:
    """The tail of an unknown-key message: the nearest allowed key (by spelling, or by the
    same stem with another unit suffix), else the list of allowed keys; '' with none."""
    near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
    stem = _UNIT_SUFFIX.sub("", key)
    near += [k for k in allowed if stem and k.startswith(stem + "_") and k not in near]
    if near:
        hint = " (units are part of the key name)" if units_hint else ""
        return f"; did you mean {near[0]!r}?{hint}"
    return f"; known keys: {', '.join(sorted(allowed))}" if allowed else ""


@dataclass(frozen=True)
class SchemaProblem:
    """One pydantic error, read: ``loc`` is the path into the data (keys and list indices),
    ``kind`` pydantic's error type (``missing``, ``extra_forbidden``, ...), ``reason`` the
    message to show."""

    loc: tuple[str | int, ...]
    kind: str
    reason: str


def format_loc(loc: tuple[str | int, ...], keyed: tuple[str, ...] = ()) -> str:
    """A data path as a field name: ``aircraft[0].start.north_m``. Keys of the mappings
    named in ``keyed``, and keys holding a dot or a bracket, are written in brackets
    (``grid[coordination.beta]``)."""
    out = ""
    in_keyed = False  # the previous part was a field named in ``keyed``
    for part in loc:
        s = str(part)
        if isinstance(part, int) or in_keyed or "." in s or "[" in s:
            out += f"[{s}]"
            in_keyed = False
        else:
            out += ("." if out else "") + s
            in_keyed = s in keyed
    return out or "(top level)"


def _data_loc(loc: tuple[Any, ...], data: Any, kind: str) -> tuple[str | int, ...]:
    """The parts of a pydantic location that step into ``data``: a part that names no key
    (or index) of the value reached so far is a union member's tag, except the last part of
    a ``missing`` error, the key that is missing."""
    out: list[str | int] = []
    node = data
    for k, part in enumerate(loc):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, (list, tuple)) and isinstance(part, int) and \
                -len(node) <= part < len(node):
            node = node[part]
        elif kind == "missing" and k == len(loc) - 1:
            node = None
        else:
            continue
        out.append(part)
    return tuple(out)


def _unwrap(ann: Any) -> Any:
    """An annotation without Annotated metadata and without an Optional's None."""
    while True:
        origin = typing.get_origin(ann)
        if origin is typing.Annotated:
            ann = typing.get_args(ann)[0]
        elif origin is typing.Union and type(None) in typing.get_args(ann):
            rest = [a for a in typing.get_args(ann) if a is not type(None)]
            if len(rest) != 1:
                return typing.Union[tuple(rest)]
            ann = rest[0]
        else:
            return ann


def _is_model(ann: Any) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _field(model: type[BaseModel], name: Any) -> Any:
    """The annotation of a model's field, found by name or alias (None if none)."""
    for fname, info in model.model_fields.items():
        if name in (fname, info.alias):
            return info.annotation
    return None


def _tagged_member(members: tuple[Any, ...], tag: Any) -> Any:
    """The union member pydantic tags ``tag``: a model of that class name, or one whose
    discriminator field is the literal ``tag``."""
    for m in map(_unwrap, members):
        if not _is_model(m):
            continue
        if m.__name__ == tag:
            return m
        for info in m.model_fields.values():
            if typing.get_origin(info.annotation) is typing.Literal and \
                    typing.get_args(info.annotation) == (tag,):
                return m
    return None


def _model_at(root: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The schema class at a pydantic location (tags included), to list the keys allowed
    there; None when the location is not inside a model."""
    ann: Any = root
    for part in loc:
        ann = _unwrap(ann)
        origin = typing.get_origin(ann)
        if _is_model(ann):
            ann = _field(ann, part)
        elif origin is typing.Union:
            ann = _tagged_member(typing.get_args(ann), part)
        elif origin is dict:
            ann = typing.get_args(ann)[1]
        elif origin is list:
            ann = typing.get_args(ann)[0]
        elif origin is tuple and isinstance(part, int):
            args = typing.get_args(ann)
            ann = args[0] if len(args) == 2 and args[1] is Ellipsis else args[part]
        else:
            return None
        if ann is None:
            return None
    ann = _unwrap(ann)
    return ann if _is_model(ann) else None


_UNIT_STRING = re.compile(r"^\s*[-+0-9.eE]+\s*[A-Za-z/°%]+\s*$")
_NUMBER_ERRORS = frozenset({"float_parsing", "int_parsing", "float_type", "int_type"})
#: errors that say a value is not of a kind a number never is: a NaN there is no number error
_NOT_NUMBER_KINDS = frozenset({"string_type", "bool_type", "bool_parsing", "dict_type",
                               "list_type", "tuple_type", "model_type",
                               "model_attributes_type", "union_tag_invalid", "literal_error"})


def _non_finite(value: Any) -> str | None:
    """The reason for a NaN or an infinity given where a number is expected, else None."""
    x = value
    if isinstance(x, str):
        try:
            x = float(x)
        except ValueError:
            return None
    if not isinstance(x, float) or math.isfinite(x):
        return None
    return "not a number (NaN)" if math.isnan(x) else f"must be a finite number, got {value}"


def schema_problems(err: ValidationError, root: type[BaseModel], data: Any,
                    units_hint: bool = True) -> list[SchemaProblem]:
    """Every error of ``err`` (raised validating ``data`` against ``root``) as a
    :class:`SchemaProblem`, in pydantic's order, each (location, reason) once.
    ``units_hint``: say that units are part of the key names when suggesting a key."""
    out: list[SchemaProblem] = []
    for e in err.errors():
        loc, kind, value = tuple(e["loc"]), e["type"], e.get("input")
        clean = _data_loc(loc, data, kind)
        msg = e["msg"].removeprefix("Value error, ")
        bad = None if kind in _NOT_NUMBER_KINDS else _non_finite(value)
        if kind == "extra_forbidden":
            key = str(loc[-1])
            model = _model_at(root, loc[:-1])
            allowed = list(model.model_fields) if model else []
            msg = f"unknown key {key!r}{suggest_key(key, allowed, units_hint)}"
        elif bad is not None:
            msg = bad
        elif kind in _NUMBER_ERRORS and isinstance(value, str) and _UNIT_STRING.match(value):
            msg = (f"expected a plain number, got {value!r}: units are fixed by the key "
                   f"name (e.g. _m, _mps, _deg, _s), not written in the value")
        elif kind == "missing":
            msg = "required field is missing"
        p = SchemaProblem(clean, kind, msg)
        if all((q.loc, q.reason) != (p.loc, p.reason) for q in out):
            out.append(p)
    return out
