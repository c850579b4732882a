"""Airframe metadata: the limits the guidance may command, and the inner-loop gains.

One YAML file per airframe, ``aircraft/<name>/airframe.yaml`` (found through
:func:`cpf_guidance.resources.aircraft_root`), loaded into a frozen :class:`AirframeSpec`.
The file is in degrees where a human writes angles (``bank_limit_deg``, ``pitch_max_deg``),
the spec in SI and radians (``bank_limit_rad``); gains are per radian in both.

File layout (every key of every section is required unless marked optional)::

    name: cpfuav
    jsbsim:                     # optional: absent for kinematic-only airframes (unicycle)
      model: cpfuav             # JSBSim model name
      source: project           # project: aircraft/<model>/<model>.xml;
                                # jsbsim: the JSBSim package's own model, with the inner
                                # loops inserted at load time
    limits:                     # what the guidance may command
      bank_limit_deg, airspeed_min_mps, airspeed_cruise_mps, airspeed_max_mps,
      stall_speed_mps, climb_rate_max_mps, sink_rate_max_mps
    envelope:                   # optional: when a 6-DOF run is declared lost
      alpha_stall_deg, stall_time_s, roll_max_deg, pitch_max_deg, airspeed_never_exceed_mps,
      altitude_max_m            # (optional) highest altitude MSL at which the airspeed
                                # envelope trims (tools/airframe_envelope.py --ceiling)
    gains:                      # optional: the inner loops (aircraft/systems/cpf_inner_loops.xml)
      roll_kp, roll_rate_kp, ... (see InnerLoopGains)

:meth:`AirframeSpec.with_overrides` takes the same keys, either nested by section
(``{"gains": {"roll_kp": 3.0}}``) or flat (``{"roll_kp": 3.0, "bank_limit_deg": 30}``):
a mission file may override any limit or gain; an unknown key is a ``ValueError`` that
names it.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, create_model

from cpf_guidance.problems import SchemaProblem, format_loc, schema_problems
from cpf_guidance.resources import aircraft_root

__all__ = [
    "ModelSource",
    "UnknownAirframeError",
    "InnerLoopGains",
    "EnvelopeLimits",
    "AirframeSpec",
    "load_airframe",
    "airframe_from_mapping",
    "available_airframes",
]


class UnknownAirframeError(ValueError, KeyError):
    """No airframe of that name under the aircraft folder.

    A ``ValueError`` like every other airframe error, and also a ``KeyError`` so that code
    looking an airframe up by name can treat it as a missing key.
    """

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ModelSource(enum.Enum):
    """Where the JSBSim model of an airframe comes from."""

    PROJECT = "project"  # aircraft/<model>/<model>.xml, includes the inner loops itself
    JSBSIM = "jsbsim"  # the JSBSim package's model; the inner loops are inserted at load


@dataclass(frozen=True, slots=True)
class InnerLoopGains:
    """Gains and internal limits of the inner loops (``ap/gains/*``, ``ap/limits/*``).

    The equations are at the top of ``aircraft/systems/cpf_inner_loops.xml``. Units: per
    radian and SI; normalized surface and throttle units ("norm") are JSBSim's [-1, 1]
    (throttle [0, 1]).

    Attributes
    ----------
    roll_kp : 1/s, roll-rate command per bank error.
    roll_rate_kp, roll_rate_ki, roll_rate_kd : aileron PID on roll-rate error (s/rad, 1/rad,
        s²/rad).
    roll_rate_max_rad_s : roll-rate command limit, rad/s.
    alt_kp : 1/s, climb-rate command per altitude error.
    climb_kp, climb_ki : pitch command per climb-rate error (rad s/m, rad/m).
    pitch_kp : 1/s, pitch-rate command per pitch error.
    pitch_rate_kp, pitch_rate_ki : elevator PID on pitch-rate error (s/rad, 1/rad).
    pitch_rate_max_rad_s : pitch-rate command limit, rad/s.
    pitch_min_rad, pitch_max_rad : pitch command limits, rad.
    elevator_bank_ff : elevator (norm) per unit of (1/cos φ − 1), nose-up positive.
    speed_kp, speed_ki : throttle PI on airspeed error (s/m, 1/m).
    throttle_climb_ff : throttle per commanded climb rate, s/m.
    throttle_min, throttle_max : throttle clip, [0, 1].
    yaw_rate_kr : rudder (norm) per washed-out yaw rate, s/rad.
    yaw_washout_tau_s : washout time constant, s (the corner frequency is 1/tau).
    yaw_beta_k : rudder (norm) per sideslip, 1/rad.
    aileron_max, elevator_max, rudder_max : surface command clips (norm).
    """

    roll_kp: float
    roll_rate_kp: float
    roll_rate_ki: float
    roll_rate_kd: float
    roll_rate_max_rad_s: float
    alt_kp: float
    climb_kp: float
    climb_ki: float
    pitch_kp: float
    pitch_rate_kp: float
    pitch_rate_ki: float
    pitch_rate_max_rad_s: float
    pitch_min_rad: float
    pitch_max_rad: float
    elevator_bank_ff: float
    speed_kp: float
    speed_ki: float
    throttle_climb_ff: float
    throttle_min: float
    throttle_max: float
    yaw_rate_kr: float
    yaw_washout_tau_s: float
    yaw_beta_k: float
    aileron_max: float
    elevator_max: float
    rudder_max: float

    def __post_init__(self) -> None:
        if not self.pitch_min_rad < 0.0 < self.pitch_max_rad:
            raise ValueError("gains: need pitch_min_deg < 0 < pitch_max_deg")
        if not 0.0 <= self.throttle_min < self.throttle_max <= 1.0:
            raise ValueError("gains: need 0 <= throttle_min < throttle_max <= 1")


@dataclass(frozen=True, slots=True)
class EnvelopeLimits:
    """When a 6-DOF run counts as lost (see ``JsbsimAircraft.check_envelope``).

    Attributes
    ----------
    alpha_stall_rad : angle of attack beyond which the wing is stalled, rad.
    stall_time_s : how long airspeed below stall or alpha beyond stall may last, s.
    roll_max_rad, pitch_max_rad : attitude beyond which the aircraft is out of control, rad.
    airspeed_never_exceed_mps : true airspeed beyond which the airframe is lost, m/s.
    altitude_max_m : highest altitude above mean sea level (ISA) at which the airspeeds the
        guidance may command (min, cruise, max) still trim in level flight, m; None: not
        measured. ``cpf check`` refuses a start or commanded altitude above it.
    """

    alpha_stall_rad: float
    stall_time_s: float
    roll_max_rad: float
    pitch_max_rad: float
    airspeed_never_exceed_mps: float
    altitude_max_m: float | None = None


@dataclass(frozen=True, slots=True)
class AirframeSpec:
    """One airframe's metadata, SI units and radians.

    Attributes
    ----------
    name : airframe name (its folder under ``aircraft/``).
    jsbsim_model : JSBSim model name, or None for a kinematic-only airframe.
    jsbsim_source : where that model comes from (:class:`ModelSource`), None with no model.
    bank_limit_rad : largest bank the guidance may command, rad.
    airspeed_min_mps, airspeed_cruise_mps, airspeed_max_mps : airspeeds the guidance may
        command (true airspeed), m/s; cruise is the nominal one.
    stall_speed_mps : level-flight stall speed (1 g), m/s.
    climb_rate_max_mps, sink_rate_max_mps : vertical-speed limits of the altitude loop,
        m/s, both positive.
    envelope : :class:`EnvelopeLimits`, or None.
    gains : :class:`InnerLoopGains`, or None (kinematic-only airframes).
    """

    name: str
    jsbsim_model: str | None
    jsbsim_source: ModelSource | None
    bank_limit_rad: float
    airspeed_min_mps: float
    airspeed_cruise_mps: float
    airspeed_max_mps: float
    stall_speed_mps: float
    climb_rate_max_mps: float
    sink_rate_max_mps: float
    envelope: EnvelopeLimits | None = None
    gains: InnerLoopGains | None = None

    def __post_init__(self) -> None:
        where = f"airframe '{self.name}'"
        if (self.jsbsim_model is None) != (self.jsbsim_source is None):
            raise ValueError(f"{where}: jsbsim model and source go together")
        if self.jsbsim_model is not None and (self.gains is None or self.envelope is None):
            raise ValueError(f"{where}: a JSBSim airframe needs 'gains' and 'envelope'")
        if not (self.airspeed_min_mps <= self.airspeed_cruise_mps <= self.airspeed_max_mps):
            raise ValueError(f"{where}: need airspeed_min <= airspeed_cruise <= airspeed_max")
        if self.stall_speed_mps > self.airspeed_min_mps:
            raise ValueError(f"{where}: stall_speed_mps above airspeed_min_mps")
        if self.envelope is not None and self.envelope.roll_max_rad <= self.bank_limit_rad:
            raise ValueError(f"{where}: envelope roll_max_deg must exceed bank_limit_deg")

    @property
    def has_jsbsim(self) -> bool:
        """True when the airframe has a JSBSim model (and so gains and an envelope)."""
        return self.jsbsim_model is not None

    def with_overrides(self, overrides: Mapping[str, Any]) -> AirframeSpec:
        """A copy with some limits or gains replaced (YAML keys and units, e.g. degrees).

        Parameters
        ----------
        overrides : mapping, either by section (``{"limits": {...}, "gains": {...},
            "envelope": {...}}``) or flat (``{"bank_limit_deg": 30, "roll_kp": 3.0}``),
            or a mix.

        Raises
        ------
        ValueError
            On an unknown key (named in the message), a value the file could not hold, or
            values that break the spec's consistency checks.
        """
        flat: dict[str, Any] = {}
        for key, value in overrides.items():
            if key in _SECTIONS:
                if not isinstance(value, Mapping):
                    raise ValueError(f"airframe override '{key}' must be a mapping")
                for sub, v in value.items():
                    if sub not in _SECTIONS[key].model_fields:
                        raise ValueError(
                            f"unknown airframe override '{key}.{sub}' for airframe "
                            f"'{self.name}'; known {key} keys: "
                            f"{sorted(_SECTIONS[key].model_fields)}")
                    flat[sub] = v
            elif key in _KEY_SECTION:
                flat[key] = value
            else:
                raise ValueError(
                    f"unknown airframe override '{key}' for airframe '{self.name}'; known "
                    f"keys: {sorted(_KEY_SECTION)} (or the sections {sorted(_SECTIONS)})")
        top: dict[str, Any] = {}
        sub_changes: dict[str, dict[str, Any]] = {"gains": {}, "envelope": {}}
        for key, value in flat.items():
            section = _KEY_SECTION[key]
            if section != "limits" and getattr(self, section) is None:
                raise ValueError(
                    f"airframe override '{key}': airframe '{self.name}' has no {section}")
            try:
                number = _FIELD_ADAPTERS[key].validate_python(value)
            except ValidationError as exc:
                raise ValueError(f"airframe override '{key}': "
                                 f"{exc.errors()[0]['msg']}, got {value!r}") from None
            if section == "limits":
                top[_attr(key)] = _si(key, number)
            else:
                sub_changes[section][_attr(key)] = _si(key, number)
        for section, changes in sub_changes.items():
            if changes:
                top[section] = dataclasses.replace(getattr(self, section), **changes)
        return dataclasses.replace(self, **top)


# ------------------------------------------------------------------------- the file's schema
def _key(attr: str) -> str:
    """The file's key of a spec attribute: radians become degrees (``pitch_max_rad`` →
    ``pitch_max_deg``, ``roll_rate_max_rad_s`` → ``roll_rate_max_deg_s``)."""
    for si, file in (("_rad_s", "_deg_s"), ("_rad", "_deg")):
        if attr.endswith(si):
            return attr[: -len(si)] + file
    return attr


def _attr(key: str) -> str:
    """The spec attribute of a file key (the inverse of :func:`_key`)."""
    for file, si in (("_deg_s", "_rad_s"), ("_deg", "_rad")):
        if key.endswith(file):
            return key[: -len(file)] + si
    return key


def _si(key: str, value: float | None) -> float | None:
    """A file value in the spec's units: degrees to radians, the rest as it is."""
    if value is not None and key.endswith(("_deg", "_deg_s")):
        return math.radians(value)
    return float(value) if value is not None else None


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


#: a number as the file writes it (an int or a float, never a bool or a string)
_Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
_Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
#: the inner-loop gains and limits that must be positive (the rest: any finite number)
_POSITIVE_GAINS = frozenset({"roll_rate_max_rad_s", "pitch_rate_max_rad_s",
                             "yaw_washout_tau_s", "aileron_max", "elevator_max", "rudder_max"})
_LIMIT_ATTRS = ("bank_limit_rad", "airspeed_min_mps", "airspeed_cruise_mps",
                "airspeed_max_mps", "stall_speed_mps", "climb_rate_max_mps",
                "sink_rate_max_mps")


def _section_model(name: str, fields: dict[str, Any]) -> type[_File]:
    return create_model(name, __base__=_File, **fields)


LimitsFile = _section_model("LimitsFile", {
    _key(a): (Annotated[float, Field(strict=True, gt=0, lt=85, allow_inf_nan=False)]
              if a == "bank_limit_rad" else _Positive, ...)
    for a in _LIMIT_ATTRS})
EnvelopeFile = _section_model("EnvelopeFile", {
    _key(f.name): ((_Positive | None, None) if f.name == "altitude_max_m" else (_Positive, ...))
    for f in dataclasses.fields(EnvelopeLimits)})
GainsFile = _section_model("GainsFile", {
    _key(f.name): (_Positive if f.name in _POSITIVE_GAINS else _Finite, ...)
    for f in dataclasses.fields(InnerLoopGains)})


class JsbsimFile(_File):
    """Where the airframe's JSBSim model comes from."""

    model: Annotated[str, Field(min_length=1)]
    source: ModelSource


class AirframeFile(_File):
    """``aircraft/<name>/airframe.yaml`` as written (the layout of the module docstring)."""

    name: str
    jsbsim: JsbsimFile | None = None
    limits: LimitsFile  # type: ignore[valid-type]
    envelope: EnvelopeFile | None = None  # type: ignore[valid-type]
    gains: GainsFile | None = None  # type: ignore[valid-type]


_SECTIONS: dict[str, type[_File]] = {"limits": LimitsFile, "envelope": EnvelopeFile,
                                     "gains": GainsFile}
_KEY_SECTION: dict[str, str] = {k: s for s, m in _SECTIONS.items() for k in m.model_fields}
_FIELD_ADAPTERS: dict[str, TypeAdapter] = {
    k: TypeAdapter(Annotated[info.annotation, info])
    for m in _SECTIONS.values() for k, info in m.model_fields.items()}


def _section_values(section: BaseModel) -> dict[str, Any]:
    return {_attr(k): _si(k, v) for k, v in section.model_dump().items()}


def airframe_from_mapping(data: Mapping[str, Any]) -> AirframeSpec:
    """Build an :class:`AirframeSpec` from the parsed YAML layout of the module docstring.

    Raises
    ------
    ValueError
        Naming the airframe and the offending key.
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("name"), str):
        raise ValueError("airframe file: top level must be a mapping with a 'name' string")
    name = data["name"]
    try:
        f = AirframeFile.model_validate(data)
    except ValidationError as err:
        raise ValueError(f"airframe '{name}': " + "; ".join(
            _reason(p) for p in schema_problems(err, AirframeFile, data))) from None
    return AirframeSpec(
        name=name, jsbsim_model=f.jsbsim.model if f.jsbsim else None,
        jsbsim_source=f.jsbsim.source if f.jsbsim else None,
        envelope=EnvelopeLimits(**_section_values(f.envelope)) if f.envelope else None,
        gains=InnerLoopGains(**_section_values(f.gains)) if f.gains else None,
        **_section_values(f.limits))


def _reason(p: SchemaProblem) -> str:
    field = format_loc(p.loc)
    if p.kind == "missing":
        return f"missing key '{field}'"
    if p.kind == "extra_forbidden":
        return f"unknown key '{field}'" + p.reason.removeprefix(f"unknown key {p.loc[-1]!r}")
    return f"{field}: {p.reason}"


def load_airframe(name: str, root: Path | None = None) -> AirframeSpec:
    """Load ``<root>/<name>/airframe.yaml`` (root defaults to the project's aircraft/).

    Raises
    ------
    UnknownAirframeError
        If there is no such airframe (a ValueError and a KeyError).
    ValueError
        If the name or the file is invalid (the message names the key).
    """
    base = aircraft_root() if root is None else Path(root)
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise ValueError(f"invalid airframe name {name!r}")
    path = base / name / "airframe.yaml"
    if not path.is_file():
        raise UnknownAirframeError(f"unknown airframe '{name}' (no {path}); known: "
                                   f"{available_airframes(base)}")
    st = path.stat()
    key = (os.path.abspath(path), st.st_ino, st.st_mtime_ns, st.st_size)
    spec = _LOADED.get(key)
    if spec is None:
        with path.open(encoding="utf-8") as fh:
            data = yaml.load(fh, Loader=_YAML_LOADER)
        spec = airframe_from_mapping(data)
        if spec.name != name:
            raise ValueError(f"{path}: name '{spec.name}' does not match its folder '{name}'")
        _LOADED[key] = spec
    return spec


#: libyaml's safe loader when PyYAML has it (the same documents, parsed in C)
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: airframes parsed so far, by (file, its inode, mtime_ns and size): a mission names one per
#: aircraft and is checked and built several times, each asking for them again; the spec is
#: frozen, and a file that changes is parsed again
_LOADED: dict[tuple[str, int, int, int], AirframeSpec] = {}


def available_airframes(root: Path | None = None) -> list[str]:
    """Names of the airframes that have an ``airframe.yaml`` under ``root``."""
    base = aircraft_root() if root is None else Path(root)
    return sorted(p.parent.name for p in base.glob("*/airframe.yaml"))
