"""Campaign files: YAML → a validated, frozen :class:`CampaignSpec` (the format is in
docs/campaigns.md).

A campaign names a base mission (a path relative to the campaign file), fixed overrides
(``set``), the parameters to vary — a cartesian ``grid`` and seeded ``random`` draws, each
keyed by a mission field as a dotted override path (``coordination.beta``,
``aircraft[1].lateral_m``, ``network.loss``, ``seed``), by ``team_size``, or, for a grid entry
whose values are a mapping, by a name that labels bundles of overrides — and the number of
``repetitions`` (mission seeds). Validation reports every problem at once as
(field, reason), like the mission's; unknown keys are rejected with the nearest known key.
Whether each run's mission is valid is checked later, run by run, by
:func:`cpf_guidance.campaign.expand.plan_campaign`, before anything is submitted.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from cpf_guidance.mission import ConfigError, Problem, read_yaml_mapping
from cpf_guidance.problems import format_loc, schema_problems

__all__ = ["CampaignSpec", "CampaignFile", "CampaignError", "Draw", "RandomDraws",
           "Repetitions", "TeamSpec", "Outputs", "load_campaign", "parse_campaign",
           "PATH_RE", "TEAM_SIZE"]

TEAM_SIZE = "team_size"
#: a mission field as an override path: ``coordination.beta``, ``aircraft[1].lateral_m``, ``seed``
PATH_RE = re.compile(r"^[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*$")
# YAML 1.1 (PyYAML) reads 1e-3 as a string; YAML 1.2 and every reader reads a number
_FLOAT_RE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)$")


class CampaignError(ConfigError):
    """A campaign that cannot run; ``problems`` lists every (field, reason) found."""

    def __init__(self, problems: list[Problem], source: str = "campaign") -> None:
        super().__init__(problems, source)


def _number(v: Any) -> Any:
    """Values as YAML 1.2 reads them: '1e-3' is the number 0.001, recursively."""
    if isinstance(v, str) and _FLOAT_RE.match(v.strip()):
        return float(v)
    if isinstance(v, list):
        return [_number(x) for x in v]
    if isinstance(v, dict):
        return {k: _number(x) for k, x in v.items()}
    return v


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Finite = Annotated[float, Field(allow_inf_nan=False)]


class Draw(_Strict):
    """One random parameter: exactly one of ``uniform``, ``normal``, ``choice``, ``integers``."""

    uniform: Union[tuple[Finite, Finite], None] = None  # [low, high)
    normal: Union[tuple[Finite, Annotated[float, Field(ge=0, allow_inf_nan=False)]],
                  None] = None  # [mean, standard deviation]
    choice: Union[list[Any], None] = Field(default=None, min_length=1)
    integers: Union[tuple[int, int], None] = None  # [low, high], both included
    weights: Union[list[Annotated[float, Field(ge=0, allow_inf_nan=False)]], None] = None
    clip: Union[tuple[Finite, Finite], None] = None  # [low, high] applied to a normal draw

    @field_validator("choice", mode="before")
    @classmethod
    def _numbers(cls, v: Any) -> Any:
        return _number(v)

    @model_validator(mode="after")
    def _exactly_one(self) -> Draw:
        kinds = [k for k in ("uniform", "normal", "choice", "integers")
                 if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("a draw names exactly one of uniform: [low, high], "
                             "normal: [mean, std], choice: [values...], integers: [low, high]"
                             + (f" (got {', '.join(kinds)})" if kinds else ""))
        if self.uniform is not None and not self.uniform[0] < self.uniform[1]:
            raise ValueError(f"uniform needs low < high, got {list(self.uniform)}")
        if self.integers is not None and not self.integers[0] <= self.integers[1]:
            raise ValueError(f"integers needs low <= high, got {list(self.integers)}")
        if self.weights is not None:
            if self.choice is None:
                raise ValueError("weights go with choice")
            if len(self.weights) != len(self.choice) or not sum(self.weights) > 0:
                raise ValueError("weights need one non-negative weight per choice, not all 0")
        if self.clip is not None:
            if self.normal is None:
                raise ValueError("clip goes with normal")
            if not self.clip[0] < self.clip[1]:
                raise ValueError(f"clip needs low < high, got {list(self.clip)}")
        return self

    def sample(self, gen: np.random.Generator, n: int) -> list[Any]:
        """``n`` draws as plain Python values (float, int or the choice's own values)."""
        if self.uniform is not None:
            return [float(x) for x in gen.uniform(self.uniform[0], self.uniform[1], n)]
        if self.normal is not None:
            x = gen.normal(self.normal[0], self.normal[1], n)
            if self.clip is not None:
                x = np.clip(x, self.clip[0], self.clip[1])
            return [float(v) for v in x]
        if self.integers is not None:
            return [int(v) for v in gen.integers(self.integers[0], self.integers[1],
                                                 n, endpoint=True)]
        assert self.choice is not None
        p = None
        if self.weights is not None:
            w = np.asarray(self.weights, float)
            p = w / w.sum()
        idx = gen.choice(len(self.choice), size=n, p=p)
        return [self.choice[int(i)] for i in idx]


class RandomDraws(_Strict):
    """``samples`` seeded draws of every parameter (each from its own stream)."""

    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    samples: Annotated[int, Field(ge=1, le=1_000_000)]
    parameters: dict[str, Draw] = Field(min_length=1)


class Repetitions(_Strict):
    """Each combination flown ``count`` times, with mission seeds first_seed, first_seed+1, …"""

    count: Annotated[int, Field(ge=1, le=1_000_000)] = 1
    first_seed: Union[Annotated[int, Field(ge=0, lt=2**63)], None] = None  # None: the mission's


class TeamSpec(_Strict):
    """How ``team_size`` = N builds a team from the base mission's aircraft.

    N ≤ the base count keeps the first N aircraft. Each extra aircraft k = 1, 2, … copies the
    last one with id + k, lateral_m + k·lateral_spacing_m, gamma0_m + k·gamma0_step_m (when the
    last one sets gamma0_m) and, with shift_start, its start moved k·lateral_spacing_m to the
    right of its start heading. A named topology (complete, ring, …) is rebuilt by the
    mission; explicit edges keep those between kept aircraft and join each extra aircraft to
    the one before it.
    """

    lateral_spacing_m: Finite
    gamma0_step_m: Finite = 0.0
    shift_start: bool = False


class Outputs(_Strict):
    """What each run folder keeps (summary.json, mission.yaml, events.csv always)."""

    timeseries: bool = True  # timeseries.csv (1-2 MB a run)
    plots: bool = False  # the per-run PNGs of `cpf report` (about 1 s of drawing a run)


class CampaignSpec(_Strict):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", max_length=100)]
    description: str = ""
    mission: str  # the base mission file, relative to the campaign file
    model: Union[Literal["unicycle", "jsbsim"], None] = None  # None: the mission's model.default
    duration_s: Union[Annotated[float, Field(gt=0, allow_inf_nan=False)], None] = None
    set: dict[str, Any] = {}  # fixed overrides of every run
    grid: dict[str, Union[Annotated[list[Any], Field(min_length=1)],
                          Annotated[dict[str, dict[str, Any]], Field(min_length=1)]]] = {}
    random: Union[RandomDraws, None] = None
    repetitions: Repetitions = Repetitions()
    team: Union[TeamSpec, None] = None
    outputs: Outputs = Outputs()
    code_tag: str = ""  # part of every run key: change it to re-run everything after a code change

    @field_validator("set", "grid", mode="before")
    @classmethod
    def _numbers(cls, v: Any) -> Any:
        return _number(v)

    @field_validator("repetitions", mode="before")
    @classmethod
    def _count_shorthand(cls, v: Any) -> Any:
        return {"count": v} if isinstance(v, int) and not isinstance(v, bool) else v

    # ------------------------------------------------------------------ derived
    def bundles(self) -> dict[str, dict[str, dict[str, Any]]]:
        """Grid entries whose values are labelled bundles of overrides."""
        return {k: v for k, v in self.grid.items() if isinstance(v, dict)}

    def varied(self) -> tuple[str, ...]:
        """The table columns that name what varies: grid and random keys, then ``rep``."""
        names = list(self.grid)
        if self.random is not None:
            names += list(self.random.parameters)
        if self.repetitions.count > 1:
            names.append("rep")
        return tuple(names)


@dataclass(frozen=True)
class CampaignFile:
    """A validated campaign and where it was read from."""

    spec: CampaignSpec
    path: Path

    @property
    def mission_path(self) -> Path:
        return (self.path.parent / self.spec.mission).resolve()


# --------------------------------------------------------------------------- validation
#: the mappings whose keys are mission paths or names, written in brackets in a field
_KEYED = ("set", "grid", "parameters")


def _problems_from(err: ValidationError, data: Any) -> list[Problem]:
    out: list[Problem] = []
    for sp in schema_problems(err, CampaignSpec, data, units_hint=False):
        msg = sp.reason
        if sp.kind == "string_pattern_mismatch" and sp.loc == ("name",):
            msg = "letters, digits and _ . - only, starting with a letter or digit"
        p = Problem(format_loc(sp.loc, _KEYED), msg)
        if p not in out:
            out.append(p)
    # a grid entry that is neither a list nor a mapping gives one problem per union member
    def wrong_type(p: Problem) -> bool:
        return "valid list" in p.reason or "valid dictionary" in p.reason

    specific = {p.field for p in out if p.field.startswith("grid[") and not wrong_type(p)}
    merged: list[Problem] = []
    for p in out:
        if p.field.startswith("grid[") and wrong_type(p):
            if p.field in specific:
                continue
            p = Problem(p.field, "a grid entry is a list of values, or a mapping of labels to "
                                 "bundles of overrides")
        elif p.field == "repetitions" and wrong_type(p):
            p = Problem(p.field, "a count (repetitions: 3) or a mapping "
                                 "{count: 3, first_seed: 100}")
        elif "at least 1 item" in p.reason:
            p = Problem(p.field, "needs at least one entry")
        if p not in merged:
            merged.append(p)
    return merged


def _semantic_problems(spec: CampaignSpec) -> list[Problem]:
    out: list[Problem] = []

    def check_path(field: str, path: str, allow_team: bool = True) -> bool:
        if path == TEAM_SIZE and allow_team:
            return True
        if not PATH_RE.match(path):
            out.append(Problem(field, f"{path!r} is not a mission field path (write it like "
                                      f"coordination.beta or aircraft[1].lateral_m)"))
            return False
        return True

    for k in spec.set:
        check_path(f"set[{k}]", k)
    random_keys = list(spec.random.parameters) if spec.random else []
    for k in random_keys:
        check_path(f"random.parameters[{k}]", k)
    paths_set_by: dict[str, str] = {k: f"set[{k}]" for k in spec.set}
    for k, v in spec.grid.items():
        if isinstance(v, dict):  # bundles: the key is a label; the inner keys are paths
            if k == TEAM_SIZE or not re.match(r"^[A-Za-z_]\w*$", k):
                out.append(Problem(f"grid[{k}]", "a grid entry whose values are a mapping of "
                                   "labels to bundles of overrides is named by a plain label "
                                   "(e.g. turbulence), not a mission path"))
                continue
            inner: set[str] = set()
            for label, bundle in v.items():
                for path in bundle:
                    if check_path(f"grid[{k}].{label}[{path}]", path):
                        inner.add(path)
            for path in sorted(inner):
                if path in paths_set_by:
                    out.append(Problem(f"grid[{k}]", f"{path} is already set by "
                                                     f"{paths_set_by[path]}"))
                else:
                    paths_set_by[path] = f"grid[{k}]"
        else:
            if check_path(f"grid[{k}]", k):
                if k in paths_set_by:
                    out.append(Problem(f"grid[{k}]", f"{k} is already set by {paths_set_by[k]}"))
                paths_set_by[k] = f"grid[{k}]"
    for k in random_keys:
        if k in paths_set_by:
            out.append(Problem(f"random.parameters[{k}]",
                               f"{k} is already set by {paths_set_by[k]}"))
        paths_set_by[k] = f"random.parameters[{k}]"
    if "rep" in spec.grid or "rep" in random_keys:
        out.append(Problem("grid[rep]" if "rep" in spec.grid else "random.parameters[rep]",
                           "'rep' is the repetition column; use repetitions: N"))
    if spec.repetitions.count > 1 and "seed" in paths_set_by:
        out.append(Problem("repetitions", f"repetitions set the mission seed, which "
                                          f"{paths_set_by['seed']} also sets; use one of them"))
    if spec.repetitions.first_seed is not None and "seed" in paths_set_by:
        out.append(Problem("repetitions.first_seed",
                           f"the seed is also set by {paths_set_by['seed']}"))
    if spec.duration_s is not None and "session.duration_s" in paths_set_by:
        out.append(Problem("duration_s", f"session.duration_s is also set by "
                                         f"{paths_set_by['session.duration_s']}"))
    if spec.model is not None and "model.default" in paths_set_by:
        out.append(Problem("model", f"model.default is also set by "
                                    f"{paths_set_by['model.default']}"))
    if TEAM_SIZE in paths_set_by and spec.team is None:
        out.append(Problem("team", f"{paths_set_by[TEAM_SIZE]} needs a team section saying how "
                                   f"to build a team of N (team: {{lateral_spacing_m: ...}})"))
    if any(p == "aircraft" for p in paths_set_by):
        out.append(Problem(paths_set_by["aircraft"], "replace the whole aircraft list in the "
                                                     "mission file, or vary team_size"))
    return out


def parse_campaign(data: Any, source: str = "campaign") -> CampaignSpec:
    """Validate a campaign given as plain data; raises :class:`CampaignError`."""
    if not isinstance(data, dict):
        raise CampaignError([Problem("(top level)", "a campaign must be a mapping of keys")],
                            source)
    try:
        spec = CampaignSpec.model_validate(data)
    except ValidationError as err:
        raise CampaignError(_problems_from(err, data), source) from None
    problems = _semantic_problems(spec)
    if problems:
        raise CampaignError(problems, source)
    return spec


def load_campaign(path: str | Path) -> CampaignFile:
    """Read and validate a campaign file (the runs are checked by ``plan_campaign``)."""
    p = Path(path)
    data = read_yaml_mapping(p, CampaignError)
    spec = parse_campaign(data, str(p))
    cf = CampaignFile(spec, p.resolve())
    if not cf.mission_path.is_file():
        raise CampaignError([Problem("mission", f"no mission file at {cf.mission_path} "
                                                f"(the path is relative to the campaign file)")],
                            str(p))
    return cf

