"""Reading a mission: the file's YAML, its overrides, its paths, then the schema and the
checks that span fields, every problem reported at once.

:func:`parse_mission` validates plain data: the schema's problems, and the checks that span
fields run on what is valid (the invalid values dropped, their defaults taken) so that one
mistake does not hide the others. :func:`load_mission` reads a file, applies ``--set``
overrides and parses it. Unreadable, non-UTF-8, malformed or empty files are one problem
each, with the line and column where YAML stopped.
"""

from __future__ import annotations

import copy
from pathlib import Path as FsPath
from typing import Any

import yaml
from pydantic import ValidationError

from cpf_guidance.mission.checks import semantic_problems
from cpf_guidance.mission.overrides import apply_overrides
from cpf_guidance.mission.errors import MissionError
from cpf_guidance.problems import ConfigError, Problem, format_loc, schema_problems
from cpf_guidance.mission.schema import Mission
from cpf_guidance.resources import mission_configs_root

__all__ = ["read_yaml_mapping", "read_mission_data", "resolve_paths", "parse_mission",
           "load_mission", "mission_with", "default_mission_path"]


#: libyaml's parser when PyYAML has it (default.yaml: 0.7 ms against 5.4 ms; same data, tested)
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml_mapping(path: str | FsPath, error: type[ConfigError] = ConfigError) -> Any:
    """The YAML data of a file; unreadable, empty or malformed files raise ``error`` with the
    line and column of a syntax error."""
    p = FsPath(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error([Problem("(file)", f"cannot read {p}: {exc.strerror}")], str(p)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error([Problem(f"line {line}", f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                                             f"offset {exc.start}): save the file as UTF-8")],
                    str(p)) from None
    try:
        data = yaml.load(text, Loader=_YAML_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(file)"
        raise error([Problem(where, f"not valid YAML: {getattr(exc, 'problem', exc)}")],
                    str(p)) from None
    if data is None:
        raise error([Problem("(file)", "the file is empty")], str(p))
    return data


def _without(data: Any, loc: tuple[Any, ...]) -> bool:
    """Remove the value at ``loc`` from nested data (in place); False if there is none."""
    node = data
    for part in loc[:-1]:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return False
    try:
        del node[loc[-1]]
    except (KeyError, IndexError, TypeError):
        return False
    return True


def _salvage(data: dict, err: ValidationError) -> Mission | None:
    """The mission with every invalid value dropped (its default taken), for the checks that
    span fields to run beside the schema's; None if what is left still does not validate
    (a required value was the invalid one)."""
    data = copy.deepcopy(data)
    for _ in range(3):
        found = schema_problems(err, Mission, data)
        if any(p.kind == "missing" for p in found):
            return None
        locs = {p.loc for p in found}
        if not any([_without(data, loc) for loc in sorted(locs, key=len, reverse=True) if loc]):
            return None
        try:
            return Mission.model_validate(data)
        except ValidationError as again:
            err = again
    return None


def _problems_from(err: ValidationError, data: Any) -> list[Problem]:
    """The schema's problems of mission data, each field once with its reason."""
    out: list[Problem] = []
    for p in schema_problems(err, Mission, data):
        problem = Problem(format_loc(p.loc), p.reason)
        if problem not in out:
            out.append(problem)
    return out


def parse_mission(data: Any, source: str = "mission") -> Mission:
    """Validate a mission given as plain data; raises :class:`MissionError` with every problem:
    the schema's, and the checks that span fields (run on what is valid when the schema
    found problems, so that one mistake does not hide the others)."""
    if not isinstance(data, dict):
        raise MissionError([Problem("(top level)", "a mission must be a mapping of keys")],
                           source)
    try:
        mission = Mission.model_validate(data)
    except ValidationError as err:
        problems = _problems_from(err, data)
        partial = _salvage(data, err)
        if partial is not None:
            named = {p.field for p in problems}
            problems += [p for p in semantic_problems(partial) if p.field not in named]
        raise MissionError(problems, source) from None
    problems = semantic_problems(mission)
    if problems:
        raise MissionError(problems, source)
    return mission


def read_mission_data(path: str | FsPath) -> dict:
    """A mission file's raw data (MissionError when it cannot be read as YAML)."""
    return read_yaml_mapping(path, MissionError)


def resolve_paths(data: Any, base: FsPath | None) -> Any:
    """Mission data with its file paths (``security.key_file``) made absolute: relative to
    ``base`` (the mission file's folder), else to the working directory."""
    if not isinstance(data, dict):
        return data
    sec = data.get("security")
    if isinstance(sec, dict) and isinstance(sec.get("key_file"), str) and sec["key_file"]:
        p = FsPath(sec["key_file"]).expanduser()
        if not p.is_absolute():
            p = (base / p) if base is not None else p
        data = {**data, "security": {**sec, "key_file": str(p.absolute())}}
    return data


def load_mission(path: str | FsPath, overrides: list[str] | None = None) -> Mission:
    """Read, override and validate a mission file. Paths inside the file are relative to
    it; paths given in ``overrides`` are relative to the working directory."""
    data = resolve_paths(read_mission_data(path), FsPath(path).parent)
    if overrides:
        data = resolve_paths(apply_overrides(data, overrides), None)
    return parse_mission(data, str(path))


def default_mission_path() -> FsPath:
    """``mission_configs/default.yaml``, shipped with the package."""
    return mission_configs_root() / "default.yaml"


def mission_with(mission: Mission, **sections: Any) -> Mission:
    """A copy of ``mission`` with whole top-level sections replaced (``seed=3``,
    ``session={...}``), validated again like a file."""
    data = mission.model_dump(mode="python", by_alias=True)
    data.update(sections)
    return parse_mission(data)
