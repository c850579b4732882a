"""Overrides of raw mission data by field path: the one setter behind ``--set`` and the
campaign's axes.

A path names a field the way a problem names it: ``coordination.beta``,
``aircraft[1].lateral_m`` (or ``aircraft.1.lateral_m``). Mappings missing or null on the
way are created; list elements must exist. The value is copied, so one value set in many
runs is never shared between them.
"""

from __future__ import annotations

import copy
import re
from typing import Any

import yaml

from cpf_guidance.mission.errors import MissionError
from cpf_guidance.problems import Problem

__all__ = ["set_path", "apply_overrides"]


_PATH_PART = re.compile(r"[^.\[\]]+|\[\d+\]")


def set_path(data: dict, path: str, value: Any) -> None:
    """``a.b[2].c = value`` (or ``a.b.2.c``) in raw mission data, in place: missing or null
    mappings on the way are created, list elements must exist; ``value`` is copied.
    MissionError naming the path when it cannot be followed."""
    parts = _PATH_PART.findall(path)
    if not parts:
        raise MissionError([Problem(path, "empty key")])
    node: Any = data
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        if part.startswith("[") or (part.isdigit() and isinstance(node, list)):
            idx = int(part.strip("[]"))
            if not isinstance(node, list) or idx >= len(node):
                have = f"{len(node)} elements" if isinstance(node, list) else "not a list"
                raise MissionError([Problem(path, f"no list element {idx} here ({have})")])
            if last:
                node[idx] = copy.deepcopy(value)
            else:
                node = node[idx]
        else:
            if not isinstance(node, dict):
                raise MissionError([Problem(path, f"{part!r} is not inside a mapping")])
            if last:
                node[part] = copy.deepcopy(value)
            else:
                if node.get(part) is None:
                    node[part] = {}
                node = node[part]


def apply_overrides(data: dict, assignments: list[str]) -> dict:
    """``key.sub[2].leaf=value`` assignments applied to raw mission data (values in YAML)."""
    data = copy.deepcopy(data)
    for item in assignments:
        if "=" not in item:
            raise MissionError([Problem(item, "an override must read key.path=value")])
        key, _, raw = item.partition("=")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            why = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise MissionError([Problem(key.strip() or item, f"the value {raw!r} is not YAML "
                                        f"({why}); quote text, write lists as [a, b] and "
                                        f"mappings as {{k: v}}")], "--set") from None
        if not _PATH_PART.findall(key):
            raise MissionError([Problem(item, "empty key")])
        set_path(data, key.strip(), value)
    return data

