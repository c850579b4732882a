"""Mission files: YAML → validated, frozen mission objects → the agents' frozen parameters.

A mission names the team (aircraft, airframes, formation offsets, start states), the reference
path, the speed assignment, the guidance gains and limits, the coordination (mode, β, μ,
lower bound, refresh, topology), the environment (wind, turbulence, noise, seed), the network
(loss, delay) and the session (duration, rates). Units are part of every key name
(``heading_deg``, ``vd_mps``); radians and SI are what the rest of the code sees.

Validation reports every problem it finds at once, each as (field path, reason):
unknown keys (with the nearest known key, since a wrong unit is usually a wrong suffix), wrong
types, values out of range, a disconnected topology, a formation offset inside a turn radius,
rates that do not divide the clock. :class:`MissionError` carries the list; ``cpf check``
prints it.
"""

from __future__ import annotations

import copy
import difflib
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from cpf_guidance.core import paths as P
from cpf_guidance.core.agent import AgentParams, Limits
from cpf_guidance.core.coordination import CoordinationParams, Mode, ProtocolKind
from cpf_guidance.core.following import Feedforward, FollowingGains
from cpf_guidance.core.graph import Graph, GraphError, chain, complete, ring, star
from cpf_guidance.core.guard import GuardLimits, limits_for
from cpf_guidance.core.trigger import lower_bound
from cpf_guidance.companion.clock import TEAM_EPOCH_UNIX_US

__all__ = [
    "Mission",
    "MissionError",
    "Problem",
    "load_mission",
    "parse_mission",
    "apply_overrides",
    "set_path",
    "build_agent_params",
    "reference_path",
    "aircraft_path",
    "mission_graph",
    "default_mission_path",
    "airframe_limits",
    "airframe_spec",
    "standin_boot_us",
    "standin_unix_epoch_us",
]


# --------------------------------------------------------------------------- errors
@dataclass(frozen=True)
class Problem:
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


class MissionError(ConfigError):
    """A mission that cannot fly."""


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
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(file)"
        raise error([Problem(where, f"not valid YAML: {getattr(exc, 'problem', exc)}")],
                    str(p)) from None
    if data is None:
        raise error([Problem("(file)", "the file is empty")], str(p))
    return data


# --------------------------------------------------------------------------- schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0, le=1)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NE = tuple[FiniteFloat, FiniteFloat]


class Origin(_Strict):
    """Geodetic origin of the local NED frame (WGS-84)."""

    lat_deg: Annotated[float, Field(ge=-90, le=90)] = 38.7
    lon_deg: Annotated[float, Field(ge=-180, le=180)] = -9.14
    alt_m: FiniteFloat = 0.0


class LinePath(_Strict):
    type: Literal["line"]
    start_ne_m: NE = (0.0, 0.0)
    heading_deg: FiniteFloat = 0.0


class CirclePath(_Strict):
    type: Literal["circle"]
    center_ne_m: NE = (0.0, 0.0)
    radius_m: PositiveFloat
    clockwise: bool = True
    start_bearing_deg: FiniteFloat = 180.0


class RacetrackPath(_Strict):
    type: Literal["racetrack"]
    center_ne_m: NE = (0.0, 0.0)
    heading_deg: FiniteFloat = 0.0
    straight_m: PositiveFloat
    radius_m: PositiveFloat
    clockwise: bool = True


class LawnmowerPath(_Strict):
    type: Literal["lawnmower"]
    start_ne_m: NE = (0.0, 0.0)
    heading_deg: FiniteFloat = 0.0
    leg_m: PositiveFloat
    spacing_m: PositiveFloat
    legs: Annotated[int, Field(ge=1, le=1000)]
    first_turn_right: bool = True


class LineSegment(_Strict):
    line_m: PositiveFloat


class ArcSegment(_Strict):
    arc_radius_m: PositiveFloat
    turn_deg: FiniteFloat  # positive right, negative left


class CompositeSpec(_Strict):
    type: Literal["composite"]
    start_ne_m: NE = (0.0, 0.0)
    heading_deg: FiniteFloat = 0.0
    segments: list[Union[LineSegment, ArcSegment]] = Field(min_length=1)


PathSpec = Annotated[
    Union[LinePath, CirclePath, RacetrackPath, LawnmowerPath, CompositeSpec],
    Field(discriminator="type"),
]


class Speed(_Strict):
    vd_mps: PositiveFloat  # reference speed along the reference path (γ per second)


class Guidance(_Strict):
    rate_hz: PositiveFloat = 50.0
    epsilon_m: tuple[FiniteFloat, FiniteFloat] = (20.0, 0.0)
    kp_per_s: tuple[PositiveFloat, PositiveFloat] = (0.5, 0.5)
    feedforward: Literal["paper", "full"] = "full"
    use_wind: bool = True

    @field_validator("epsilon_m")
    @classmethod
    def _eps1_nonzero(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[0] == 0.0:
            raise ValueError("epsilon_m[0] (ε1) must be non-zero (Remark 3)")
        return v


class Topology(_Strict):
    edges: list[tuple[int, int]]


class Coordination(_Strict):
    mode: Literal["periodic", "event", "self"] = "self"
    protocol: Literal["broadcast", "query"] = "broadcast"
    beta: float = 0.3
    mu_m: NonNegFloat = 0.0
    lower_bound_s: Union[Literal["auto"], NonNegFloat] = "auto"
    refresh_s: Union[PositiveFloat, None] = None
    gain_per_s: PositiveFloat = 1.0
    vr_max_mps: Union[PositiveFloat, None] = None
    silence_timeout_s: Union[PositiveFloat, None] = None
    query_timeout_s: PositiveFloat = 1.0
    topology: Union[Literal["complete", "ring", "chain", "star"], Topology] = "complete"

    @field_validator("beta")
    @classmethod
    def _beta_open_unit(cls, v: float) -> float:
        if not 0.0 < v < 1.0:
            raise ValueError(f"beta must lie strictly between 0 and 1, got {v}")
        return v


class Start(_Strict):
    north_m: FiniteFloat = 0.0
    east_m: FiniteFloat = 0.0
    alt_m: Union[FiniteFloat, None] = None  # default: the aircraft's formation altitude
    heading_deg: FiniteFloat = 0.0
    airspeed_mps: Union[PositiveFloat, None] = None  # default: the airframe's cruise / v_d


class LimitsSpec(_Strict):
    bank_limit_deg: Union[Annotated[float, Field(gt=0, lt=90)], None] = None
    airspeed_min_mps: Union[PositiveFloat, None] = None
    airspeed_max_mps: Union[PositiveFloat, None] = None


AirframeOverrides = dict[str, Union[FiniteFloat, dict[str, FiniteFloat]]]


Port = Annotated[int, Field(ge=1, le=65535)]


class LinkSpec(_Strict):
    """Where an aircraft's MAVLink links live (the SITL session and the drop-in companion).

    ``autopilot_port``: UDP port of the aircraft's autopilot stand-in (``cpf vehicle``
    listens on it, the companion sends to it). ``coordination_host``/``coordination_port``:
    the address this aircraft's companion listens on for its neighbours, and the address its
    neighbours send to. ``null`` ports: ``cpf sitl`` finds free ones (``cpf companion``
    needs them set).
    """

    autopilot_port: Union[Port, None] = None
    coordination_host: Annotated[str, Field(min_length=1)] = "127.0.0.1"
    coordination_port: Union[Port, None] = None


class StandInSpec(_Strict):
    """The autopilot stand-in's clock (``cpf sitl``, ``cpf vehicle``, the in-process
    autopilot road; a real autopilot has its own).

    ``boot_s``: the stand-in's time_boot_ms at simulated t = 0, in seconds (its autopilot
    booted that long before the session started; whole milliseconds). 0, the default, is
    one clock for the whole team; different values give each aircraft its own boot clock,
    as on real aircraft (see ``session.clock``).
    """

    boot_s: Annotated[float, Field(ge=0, le=1_000_000, allow_inf_nan=False)] = 0.0


class AircraftSpec(_Strict):
    id: Annotated[int, Field(ge=1, le=255)]  # the MAVLink system id
    airframe: str = "unicycle"
    # limits, envelope or inner-loop gains of this aircraft's airframe replaced, with the keys
    # and units of aircraft/<name>/airframe.yaml, flat ({roll_kp: 3.0}) or by section
    # ({gains: {roll_kp: 3.0}}); see AirframeSpec.with_overrides
    airframe_overrides: AirframeOverrides = {}
    lateral_m: FiniteFloat = 0.0  # d_i, positive to the right of the reference path
    along_m: FiniteFloat = 0.0  # s_i
    altitude_m: FiniteFloat = 100.0  # h_i above the origin
    gamma0_m: Union[FiniteFloat, None] = None  # None: nearest path point at engagement
    start: Start = Start()
    limits: LimitsSpec = LimitsSpec()
    link: LinkSpec = LinkSpec()
    standin: StandInSpec = StandInSpec()


class UnicycleModel(_Strict):
    lambda_v: PositiveFloat = 15.0
    lambda_phi: PositiveFloat = 15.0
    dt_s: PositiveFloat = 0.01


class JsbsimModel(_Strict):
    rate_hz: PositiveFloat = 120.0
    # the wind an autopilot reports (WIND) is its estimate, not the gusts: the true wind at
    # the aircraft low-passed with this time constant (0: the instantaneous total wind)
    wind_estimate_tau_s: NonNegFloat = 3.0
    # the aircraft are trimmed in still air; the steady wind then ramps in over this time
    wind_ramp_s: NonNegFloat = 5.0


class Model(_Strict):
    default: Literal["unicycle", "jsbsim"] = "unicycle"
    unicycle: UnicycleModel = UnicycleModel()
    jsbsim: JsbsimModel = JsbsimModel()


class Wind(_Strict):
    north_mps: FiniteFloat = 0.0
    east_mps: FiniteFloat = 0.0
    down_mps: FiniteFloat = 0.0


class Turbulence(_Strict):
    model: Literal["none", "milspec", "tustin"] = "none"
    severity: Union[Literal["light", "moderate", "severe"], Annotated[int, Field(ge=0, le=7)]] = "light"
    windspeed_20ft_mps: Union[NonNegFloat, None] = None


class Gust(_Strict):
    t_s: NonNegFloat
    duration_s: PositiveFloat
    # step: the vector is added to the wind on [t_s, t_s + duration_s); cosine: one minus
    # cosine up to the vector's magnitude at mid-duration and back (JSBSim's cosine gust)
    shape: Literal["step", "cosine"] = "step"
    north_mps: FiniteFloat = 0.0
    east_mps: FiniteFloat = 0.0
    down_mps: FiniteFloat = 0.0


class Noise(_Strict):
    """Estimation noise (standard deviations) on what the guidance sees."""

    position_m: NonNegFloat = 0.0
    velocity_mps: NonNegFloat = 0.0
    attitude_deg: NonNegFloat = 0.0
    airspeed_mps: NonNegFloat = 0.0
    position_bias_m: tuple[FiniteFloat, FiniteFloat] = (0.0, 0.0)
    delay_s: NonNegFloat = 0.0


class Environment(_Strict):
    wind: Wind = Wind()
    turbulence: Turbulence = Turbulence()
    gusts: list[Gust] = []
    noise: Noise = Noise()


class LinkFaultSpec(_Strict):
    """Faults of coordination datagrams (seeded from the mission)."""

    loss: Fraction = 0.0
    delay_s: NonNegFloat = 0.0
    jitter_s: NonNegFloat = 0.0
    duplicate: Fraction = 0.0
    reorder: Fraction = 0.0


class DirectedLink(LinkFaultSpec):
    """Faults of the datagrams from one aircraft to another (``from`` → ``to``)."""

    from_id: Annotated[int, Field(ge=1, le=255, alias="from")]
    to_id: Annotated[int, Field(ge=1, le=255, alias="to")]
    both_ways: bool = False


class Network(LinkFaultSpec):
    """Coordination link faults for every link, with per-link overrides in ``links``."""

    links: list[DirectedLink] = []


class FaultEvent(_Strict):
    """One event of the mission's fault timeline.

    kind: ``kill_companion`` (the companion of ``aircraft`` dies at t_s), ``autopilot_link_cut``
    (its autopilot link carries nothing for ``duration_s``), ``leave_guided`` (a pilot takes
    the aircraft out of GUIDED for ``duration_s``, into ``mode``), ``silence`` (its coordination
    messages are lost for ``duration_s``).
    """

    t_s: NonNegFloat
    kind: Literal["kill_companion", "autopilot_link_cut", "leave_guided", "silence"]
    aircraft: Annotated[int, Field(ge=1, le=255)]
    duration_s: Union[PositiveFloat, None] = None
    mode: Literal["FBWA", "MANUAL", "STABILIZE", "LOITER", "RTL", "CIRCLE"] = "FBWA"


class Security(_Strict):
    """MAVLink 2 signing of the mission's links (:mod:`cpf_guidance.wire.signing`).

    ``key_file``: the file holding the mission's 32-byte secret (64 hex digits, mode 0600);
    a relative path is relative to the mission file. ``null``: ``cpf sitl`` generates a key
    per session; a ``cpf companion`` without one runs unsigned. When a key is known the
    coordination links are signed, and unsigned, wrongly signed or replayed coordination
    messages are rejected. ``sign_autopilot_link``: sign the companion ↔ autopilot link as
    well (the autopilot must hold the same key). ``signing_epoch_unix_s``: UNIX time of the
    session's t = 0 for the signing time stamps (``null``: ``cpf sitl`` takes the wall clock
    at the start; a drop-in companion follows the wall clock).
    """

    key_file: Union[Annotated[str, Field(min_length=1)], None] = None
    sign_autopilot_link: bool = False
    signing_epoch_unix_s: Union[Annotated[int, Field(ge=1_420_070_400, lt=2**40)], None] = None


#: The team epoch of the unix clock (2020-01-01T00:00:00Z), in whole seconds
_TEAM_EPOCH_UNIX_S = TEAM_EPOCH_UNIX_US // 1_000_000


class Session(_Strict):
    """The session: its length, lockstep, and its clocks.

    ``clock``: the companions' time base (:mod:`cpf_guidance.companion.clock`):
    ``autopilot`` (time_boot_ms; right when every autopilot shares one clock, as the SITL's
    stand-ins do by default) or ``unix`` (UNIX time from the autopilot's SYSTEM_TIME, i.e.
    its GPS time: what a real team flies on). ``cpf companion --clock`` overrides it.
    ``standin_unix_time_s``: the UNIX time at simulated t = 0 that the stand-ins report in
    SYSTEM_TIME (their GPS time, the same for every aircraft: one simulated clock), whole
    seconds, not before the team epoch 2020-01-01 (1577836800); ``null``: the stand-ins
    have no GPS time and send time_unix_usec = 0, as ArduPilot does without it.
    """

    duration_s: PositiveFloat = 60.0
    lockstep: bool = True
    clock: Literal["autopilot", "unix"] = "autopilot"
    standin_unix_time_s: Union[Annotated[int, Field(ge=_TEAM_EPOCH_UNIX_S, lt=2**40)],
                               None] = None


class Evaluation(_Strict):
    """The bands of the run's verdict (runfolder.summarize): the formation settled when the
    aircraft's spread (and, for the virtual targets' figure, θ's) stays inside
    ``settle_band_m``; an aircraft settled when its |cross-track| stays inside
    ``cross_track_band_m``; the run converged when both hold."""

    settle_band_m: PositiveFloat = 1.0
    cross_track_band_m: PositiveFloat = 2.0


class Mission(_Strict):
    name: str = "mission"
    description: str = ""
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    origin: Origin = Origin()
    path: PathSpec
    speed: Speed
    guidance: Guidance = Guidance()
    coordination: Coordination = Coordination()
    aircraft: list[AircraftSpec] = Field(min_length=1)
    model: Model = Model()
    environment: Environment = Environment()
    network: Network = Network()
    faults: list[FaultEvent] = []
    security: Security = Security()
    session: Session = Session()
    evaluation: Evaluation = Evaluation()

    # ------------------------------------------------------------------ derived
    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(a.id for a in self.aircraft)

    def aircraft_by_id(self, aid: int) -> AircraftSpec:
        for a in self.aircraft:
            if a.id == aid:
                return a
        raise KeyError(f"no aircraft with id {aid} in mission {self.name!r}")

    def aircraft_field(self, aid: int, name: str) -> str:
        """The mission field ``name`` of aircraft ``aid`` as a path (``aircraft[0].link``),
        to name it in a message."""
        k = [a.id for a in self.aircraft].index(aid)
        return f"aircraft[{k}].{name}"

    @property
    def frame_us(self) -> int:
        """The guidance period in integer microseconds."""
        return int(round(1_000_000 / self.guidance.rate_hz))

    def with_overrides(self, **sections: Any) -> "Mission":
        data = self.model_dump(mode="python", by_alias=True)
        data.update(sections)
        return parse_mission(data)


# --------------------------------------------------------------------------- building
def reference_path(spec: Any) -> P.Path:
    """The reference path p_ref(γ) of a path spec."""
    rad = math.radians
    if isinstance(spec, LinePath):
        return P.Line(spec.start_ne_m[0], spec.start_ne_m[1], rad(spec.heading_deg))
    if isinstance(spec, CirclePath):
        return P.circle(spec.center_ne_m[0], spec.center_ne_m[1], spec.radius_m,
                        rad(spec.start_bearing_deg), spec.clockwise)
    if isinstance(spec, RacetrackPath):
        return P.racetrack(spec.center_ne_m[0], spec.center_ne_m[1], rad(spec.heading_deg),
                           spec.straight_m, spec.radius_m, spec.clockwise)
    if isinstance(spec, LawnmowerPath):
        return P.lawnmower(spec.start_ne_m[0], spec.start_ne_m[1], rad(spec.heading_deg),
                           spec.leg_m, spec.spacing_m, spec.legs, spec.first_turn_right)
    if isinstance(spec, CompositeSpec):
        segs: list[P.Segment] = []
        n, e, h = spec.start_ne_m[0], spec.start_ne_m[1], rad(spec.heading_deg)
        for s in spec.segments:
            if isinstance(s, LineSegment):
                seg: P.Segment = P.Line(n, e, h, s.line_m)
            else:
                if s.turn_deg == 0.0:
                    raise P.PathError("an arc segment needs a non-zero turn_deg")
                sgn = 1.0 if s.turn_deg > 0 else -1.0
                r = s.arc_radius_m
                cn, ce = n + sgn * r * -math.sin(h), e + sgn * r * math.cos(h)
                seg = P.Arc(cn, ce, r, math.atan2(e - ce, n - cn), rad(s.turn_deg))
            segs.append(seg)
            n, e = seg.position(seg.length_m)
            h = seg.heading(seg.length_m)
        return P.CompositePath(tuple(segs), tolerance_m=1e-6)
    raise TypeError(f"unknown path spec {type(spec).__name__}")


def aircraft_path(mission: Mission, aid: int) -> P.OffsetPath:
    return P.OffsetPath(reference_path(mission.path), mission.aircraft_by_id(aid).lateral_m)


def mission_graph(mission: Mission) -> Graph:
    ids = mission.ids
    topo = mission.coordination.topology
    if isinstance(topo, Topology):
        return Graph(ids, tuple(tuple(e) for e in topo.edges))
    return {"complete": complete, "ring": ring, "chain": chain, "star": star}[topo](ids)


_UNICYCLE_LIMITS = {"bank_limit_deg": 60.0, "airspeed_min_mps": 1.0, "airspeed_max_mps": 30.0}


def airframe_spec(mission: Mission, aid: int):
    """The :class:`~cpf_guidance.vehicles.airframes.AirframeSpec` of aircraft ``aid``, with the
    mission's ``airframe_overrides`` applied (ValueError names a bad override)."""
    from cpf_guidance.vehicles.airframes import load_airframe

    a = mission.aircraft_by_id(aid)
    spec = load_airframe(a.airframe)
    return spec.with_overrides(a.airframe_overrides) if a.airframe_overrides else spec


def airframe_limits(mission: Mission, aid: int) -> Limits:
    """The guidance limits of one aircraft: its airframe's (with the mission's
    ``airframe_overrides``), overridden by its ``limits``."""
    a = mission.aircraft_by_id(aid)
    base = _airframe_defaults(a.airframe, a.airframe_overrides)
    over = {k: v for k, v in a.limits.model_dump().items() if v is not None}
    vals = {**base, **over}
    return Limits(math.radians(vals["bank_limit_deg"]), vals["airspeed_min_mps"],
                  vals["airspeed_max_mps"])


def _airframe_defaults(name: str, overrides: dict | None = None) -> dict[str, float]:
    try:
        from cpf_guidance.vehicles.airframes import load_airframe  # JSBSim side, optional here
    except ImportError:
        load_airframe = None
    if load_airframe is not None:
        try:
            spec = load_airframe(name)
        except (FileNotFoundError, KeyError):
            spec = None
        if spec is not None:
            if overrides:
                spec = spec.with_overrides(overrides)
            return {"bank_limit_deg": math.degrees(spec.bank_limit_rad),
                    "airspeed_min_mps": spec.airspeed_min_mps,
                    "airspeed_max_mps": spec.airspeed_max_mps}
    if name == "unicycle":
        return dict(_UNICYCLE_LIMITS)
    raise KeyError(f"unknown airframe {name!r}")


def known_airframe(name: str) -> bool:
    try:
        _airframe_defaults(name)
        return True
    except KeyError:
        return False


def build_agent_params(mission: Mission, aid: int) -> AgentParams:
    """The frozen parameters of aircraft ``aid``'s agent."""
    a = mission.aircraft_by_id(aid)
    g, c = mission.guidance, mission.coordination
    graph = mission_graph(mission)
    n = len(mission.aircraft)
    lb = lower_bound(c.beta, n) if c.lower_bound_s == "auto" else float(c.lower_bound_s)
    coord = CoordinationParams(
        agent_id=aid, neighbours=graph.neighbours(aid), n_agents=n,
        vd_mps=mission.speed.vd_mps, along_m=a.along_m, mode=Mode(c.mode),
        protocol=ProtocolKind(c.protocol), beta=c.beta, mu_m=c.mu_m, lower_bound_s=lb,
        refresh_s=c.refresh_s if c.refresh_s is not None else math.inf,
        gain=c.gain_per_s, vr_max_mps=c.vr_max_mps if c.vr_max_mps is not None else math.inf,
        silence_timeout_s=(c.silence_timeout_s if c.silence_timeout_s is not None
                           else math.inf),
        query_timeout_s=c.query_timeout_s,
    )
    gains = FollowingGains(g.epsilon_m[0], g.epsilon_m[1], g.kp_per_s[0], g.kp_per_s[1],
                           Feedforward(g.feedforward))
    priors: tuple[tuple[int, float], ...] = ()
    if all(b.gamma0_m is not None for b in mission.aircraft):
        priors = tuple((b.id, b.gamma0_m - b.along_m) for b in mission.aircraft
                       if b.id in coord.neighbours)
    limits = airframe_limits(mission, aid)
    return AgentParams(
        agent_id=aid, path=aircraft_path(mission, aid), altitude_m=a.altitude_m,
        gains=gains, limits=limits, coordination=coord,
        gamma0_m=a.gamma0_m, priors=priors, use_wind=g.use_wind,
        roster=mission.ids, guard=guard_limits(mission),
    )


def guard_limits(mission: Mission) -> GuardLimits:
    """What a genuine coordination message of this mission can say: bounds from the start
    spread, v_d and the saturation of v_r (never from ``session.duration_s``)."""
    starts = [math.hypot(a.start.north_m, a.start.east_m) for a in mission.aircraft]
    gammas = [abs(a.gamma0_m) for a in mission.aircraft if a.gamma0_m is not None]
    c = mission.coordination
    ref = reference_path(mission.path)
    return limits_for(mission.ids, mission.speed.vd_mps,
                      c.vr_max_mps if c.vr_max_mps is not None else math.inf, c.gain_per_s,
                      max(starts + gammas), ref.length_m if ref.closed else math.inf)


# --------------------------------------------------------------------------- loading
def _suggest(key: str, allowed: list[str]) -> str:
    near = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
    stem = re.sub(r"_(deg|rad|m|mps|s|ms|hz|per_s|fps|kts|ft|km|kmh)$", "", key)
    near += [k for k in allowed if stem and k.startswith(stem + "_") and k not in near]
    if near:
        return f"; did you mean {near[0]!r}? (units are part of the key name)"
    return f"; known keys: {', '.join(sorted(allowed))}" if allowed else ""


def standin_boot_us(mission: Mission, aid: int) -> int:
    """The stand-in's time_boot at simulated t = 0, µs (``aircraft[].standin.boot_s``):
    autopilot time minus session time of aircraft ``aid``."""
    return int(round(mission.aircraft_by_id(aid).standin.boot_s * 1_000_000))


def standin_unix_epoch_us(mission: Mission, aid: int) -> int | None:
    """The UNIX time (µs) of the stand-in's boot, for its SYSTEM_TIME
    (``session.standin_unix_time_s`` minus its boot time), None without GPS time."""
    u = mission.session.standin_unix_time_s
    return None if u is None else u * 1_000_000 - standin_boot_us(mission, aid)


def _model_at(loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The schema class at a location, to list the keys allowed there."""
    model: Any = Mission
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        if part not in model.model_fields:
            # a discriminated union tag (e.g. 'line') names the member
            return _union_member(model, part)
        ann = model.model_fields[part].annotation
        model = _first_model(ann)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _first_model(ann: Any) -> Any:
    import typing
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for arg in typing.get_args(ann):
        m = _first_model(arg)
        if m is not None:
            return m
    return None


def _union_member(model: Any, tag: str) -> Any:
    for cls in (LinePath, CirclePath, RacetrackPath, LawnmowerPath, CompositeSpec,
                LineSegment, ArcSegment, Topology):
        fld = cls.model_fields.get("type")
        if fld is not None and tag in str(fld.annotation):
            return cls
        if cls.__name__.lower().startswith(tag):
            return cls
    return None


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _data_loc(loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """A pydantic error location as a path into the data: pydantic's union member tags
    ('line', 'function-after', ...) dropped."""
    return tuple(p for p in loc if isinstance(p, int) or not (
        p in ("line", "circle", "racetrack", "lawnmower", "composite", "LineSegment",
              "ArcSegment", "Topology", "constrained-float", "literal['auto']",
              "literal['complete','ring','chain','star']")
        or str(p).startswith(("function-", "literal[", "union[", "tagged-union["))))


_UNIT_STRING = re.compile(r"^\s*[-+0-9.eE]+\s*[A-Za-z/°%]+\s*$")


def _problems_from(err: ValidationError) -> list[Problem]:
    out: list[Problem] = []
    for e in err.errors():
        loc = tuple(e["loc"])
        clean = _data_loc(loc)
        typ = e["type"]
        msg = e["msg"]
        bad = _non_finite(e.get("input"))
        if bad is not None:
            msg = bad
        elif typ == "extra_forbidden":
            key = str(clean[-1])
            model = _model_at(loc[:-1])
            allowed = list(model.model_fields) if model else []
            msg = f"unknown key {key!r}{_suggest(key, allowed)}"
        elif typ in ("float_parsing", "int_parsing", "float_type", "int_type") and \
                isinstance(e.get("input"), str) and _UNIT_STRING.match(e["input"]):
            msg = (f"expected a plain number, got {e['input']!r}: units are fixed by the key "
                   f"name (e.g. _m, _mps, _deg, _s), not written in the value")
        elif typ == "missing":
            msg = "required field is missing"
        elif typ == "value_error":
            msg = msg.removeprefix("Value error, ")
        problem = Problem(_format_loc(clean), msg)
        if problem not in out:
            out.append(problem)
    return out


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
        errors = err.errors()
        if any(e["type"] == "missing" for e in errors):
            return None
        locs = {_data_loc(tuple(e["loc"])) for e in errors}
        if not any([_without(data, loc) for loc in sorted(locs, key=len, reverse=True) if loc]):
            return None
        try:
            return Mission.model_validate(data)
        except ValidationError as again:
            err = again
    return None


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
        problems = _problems_from(err)
        partial = _salvage(data, err)
        if partial is not None:
            named = {p.field for p in problems}
            problems += [p for p in _semantic_problems(partial) if p.field not in named]
        raise MissionError(problems, source) from None
    problems = _semantic_problems(mission)
    if problems:
        raise MissionError(problems, source)
    return mission


def _semantic_problems(m: Mission) -> list[Problem]:
    """Checks that span fields: ids, topology, geometry, rates, airframes."""
    out: list[Problem] = []
    ids = [a.id for a in m.aircraft]
    for k, aid in enumerate(ids):
        if ids.index(aid) != k:
            out.append(Problem(f"aircraft[{k}].id", f"id {aid} is used twice"))
    unique_ids = not out  # the checks below that go by id need every id once
    try:
        ref = reference_path(m.path)
    except P.PathError as exc:
        ref = None
        out.append(Problem("path", str(exc)))
    for k, a in enumerate(m.aircraft):
        margin = P.offset_margin(ref, a.lateral_m) if ref is not None else math.inf
        if not margin > 1e-3:
            out.append(Problem(f"aircraft[{k}].lateral_m",
                               f"offset {a.lateral_m:g} m lies inside a turn of the path "
                               f"(1 − κ·d = {margin:.3g}; the turn radius must exceed it)"))
        if not known_airframe(a.airframe):
            out.append(Problem(f"aircraft[{k}].airframe", f"unknown airframe {a.airframe!r}"))
        else:
            if a.airframe_overrides:
                try:
                    _airframe_defaults(a.airframe, a.airframe_overrides)
                except ValueError as exc:
                    out.append(Problem(f"aircraft[{k}].airframe_overrides", str(exc)))
                    continue
            try:
                airframe_limits(m, a.id)
            except ValueError as exc:
                out.append(Problem(f"aircraft[{k}].limits", str(exc)))
    try:
        if unique_ids:
            graph = mission_graph(m)
            if len(ids) > 1:
                graph.check_connected()
    except GraphError as exc:
        out.append(Problem("coordination.topology", str(exc)))
    period_us = 1_000_000 / m.guidance.rate_hz
    if abs(period_us / 1000 - round(period_us / 1000)) > 1e-9:
        out.append(Problem("guidance.rate_hz",
                           f"{m.guidance.rate_hz:g} Hz gives a period of {period_us:g} µs; it "
                           f"must be a whole number of milliseconds (MAVLink's time_boot_ms)"))
    else:
        dt_ratio = (1.0 / m.guidance.rate_hz) / m.model.unicycle.dt_s
        if abs(dt_ratio - round(dt_ratio)) > 1e-9 or round(dt_ratio) < 1:
            out.append(Problem("model.unicycle.dt_s",
                               "the guidance period must be a whole number of unicycle steps"))
        ratio = m.model.jsbsim.rate_hz / m.guidance.rate_hz
        if m.model.default == "jsbsim" and (abs(ratio - round(ratio)) > 1e-9
                                            or round(ratio) < 1):
            out.append(Problem("model.jsbsim.rate_hz",
                               f"must be a whole multiple of guidance.rate_hz "
                               f"({m.model.jsbsim.rate_hz:g} / {m.guidance.rate_hz:g} = "
                               f"{ratio:.4g})"))
    ids_set = set(ids)
    for k, link in enumerate(m.network.links):
        for name, v in (("from", link.from_id), ("to", link.to_id)):
            if v not in ids_set:
                out.append(Problem(f"network.links[{k}].{name}", f"no aircraft with id {v}"))
        if link.from_id == link.to_id:
            out.append(Problem(f"network.links[{k}]", "a link joins two different aircraft"))
    for k, f in enumerate(m.faults):
        if f.aircraft not in ids_set:
            out.append(Problem(f"faults[{k}].aircraft", f"no aircraft with id {f.aircraft}"))
        if f.kind != "kill_companion" and f.duration_s is None:
            out.append(Problem(f"faults[{k}].duration_s", f"a {f.kind} needs a duration"))
        if f.t_s >= m.session.duration_s:
            out.append(Problem(f"faults[{k}].t_s", "the fault would come after the end"))
    cosine = sorted((g.t_s, g.t_s + g.duration_s) for g in m.environment.gusts
                    if g.shape == "cosine")
    for (_, end), (start, _) in itertools.pairwise(cosine):
        if start < end:
            out.append(Problem("environment.gusts",
                               f"cosine gusts overlap (one at {start:g} s starts before the "
                               f"previous one ends at {end:g} s); JSBSim flies one at a time"))
    c = m.coordination
    if c.silence_timeout_s is not None and c.mode != "periodic":
        if c.refresh_s is None or c.refresh_s >= c.silence_timeout_s:
            out.append(Problem("coordination.silence_timeout_s",
                               "a silence timeout needs a refresh_s shorter than it, or quiet "
                               "neighbours are dropped"))
    if c.vr_max_mps is not None and c.vr_max_mps >= m.speed.vd_mps:
        out.append(Problem("coordination.vr_max_mps",
                           "must be below speed.vd_mps (the virtual target would stop)"))
    out += _link_problems(m)
    out += _lookahead_problems(m)
    out += _airspeed_envelope_problems(m, ref)
    out += _start_problems(m)
    for k, a in enumerate(m.aircraft):
        b_ms = a.standin.boot_s * 1000.0
        if abs(b_ms - round(b_ms)) > 1e-6:
            out.append(Problem(f"aircraft[{k}].standin.boot_s",
                               f"{a.standin.boot_s:g} s is not a whole number of milliseconds "
                               f"(MAVLink's time_boot_ms)"))
    if m.security.key_file is not None:
        from cpf_guidance.wire.signing import KeyFileError, read_key
        try:
            read_key(m.security.key_file)
        except KeyFileError as exc:
            out.append(Problem("security.key_file", str(exc)))
    return out


def _lookahead_problems(m: Mission) -> list[Problem]:
    """ε1, the look-ahead distance of the path-following law, must be positive."""
    eps1 = m.guidance.epsilon_m[0]
    if eps1 < 0.0:
        return [Problem("guidance.epsilon_m[0]",
                        f"ε1 (the look-ahead distance) must be > 0, got {eps1:g} m")]
    return []


def _checked_limits(m: Mission, aid: int) -> Limits | None:
    """An aircraft's guidance limits, or None when its airframe is already reported bad."""
    try:
        return airframe_limits(m, aid)
    except (KeyError, ValueError):
        return None


def _path_samples(ref: P.Path, n: int = 1441) -> tuple[Any, Any]:
    """(heading_rad, curvature_per_m) of the reference path at ``n`` points over one length
    (one point for an unbounded line), as numpy arrays."""
    import numpy as np

    length = ref.length_m
    gammas = np.linspace(0.0, length, n) if math.isfinite(length) else np.zeros(1)
    heading = np.array([ref.heading(float(g)) for g in gammas])
    curvature = np.array([ref.curvature(float(g)) for g in gammas])
    return heading, curvature


def _airspeed_envelope_problems(m: Mission, ref: P.Path) -> list[Problem]:
    """The speed assignment against every aircraft's airspeed envelope, in the mission's wind.

    Aircraft i's ground speed along its path is (v_d + v_r)(1 − κ d_i) (γ is the reference
    path's parameter, |∂p_d,i/∂γ| = 1 − κ d_i). Over the ground along the path heading h
    with a steady wind w, the airspeed that gives a ground speed g is
    |g t(h) − w| = √((g − w·t)² + (w × t)²). ``speed.vd_mps`` (v_r = 0) must need an airspeed
    inside [airspeed_min, airspeed_max] at every heading of the path; with
    ``coordination.vr_max_mps`` set, so must every v_d + v_r for |v_r| ≤ v_r,max (the
    airspeed is convex in g: its extremes are at the ends, or the wind's along-track part).
    """
    import numpy as np

    heading, curvature = _path_samples(ref)
    wn, we = m.environment.wind.north_mps, m.environment.wind.east_mps
    w_par = wn * np.cos(heading) + we * np.sin(heading)
    w_perp = -wn * np.sin(heading) + we * np.cos(heading)
    windy = f" in the mission's wind ({wn:g}, {we:g}) m/s N/E" if wn or we else ""
    vd, vr = m.speed.vd_mps, m.coordination.vr_max_mps
    out: list[Problem] = []

    def needed(lo: float, hi: float, factor: Any) -> tuple[float, float]:
        g_lo, g_hi = lo * factor, hi * factor
        worst = np.maximum(np.hypot(g_lo - w_par, w_perp), np.hypot(g_hi - w_par, w_perp))
        least = np.hypot(np.clip(w_par, g_lo, g_hi) - w_par, w_perp)
        return float(least.min()), float(worst.max())

    def span(lo: float, hi: float) -> str:
        return f"an airspeed of {lo:.1f} m/s" if abs(hi - lo) < 0.05 else (
            f"airspeeds of {lo:.1f}-{hi:.1f} m/s")

    by_text: dict[tuple[str, str], list[int]] = {}
    for a in m.aircraft:
        lim = _checked_limits(m, a.id)
        if lim is None:
            continue
        factor = 1.0 - curvature * a.lateral_m
        vmin, vmax = lim.airspeed_min_mps, lim.airspeed_max_mps
        envelope = f"{a.airframe}'s airspeed envelope {vmin:g}-{vmax:g} m/s"
        least, worst = needed(vd, vd, factor)
        if least < vmin or worst > vmax:
            text = (f"{vd:g} m/s along the path needs {span(least, worst)}{windy}, outside "
                    f"{envelope}")
            by_text.setdefault(("speed.vd_mps", text), []).append(a.id)
            continue
        if vr is not None:
            least, worst = needed(vd - vr, vd + vr, factor)
            if least < vmin or worst > vmax:
                text = (f"v_d ± v_r,max = {vd - vr:g}-{vd + vr:g} m/s along the path needs "
                        f"{span(least, worst)}{windy}, outside {envelope} (the aircraft "
                        f"could not keep up with its virtual target)")
                by_text.setdefault(("coordination.vr_max_mps", text), []).append(a.id)
    for (field, text), ids in by_text.items():
        who = "aircraft " + ", ".join(map(str, ids))
        out.append(Problem(field, f"{text} ({who})"))
    return out


def _ceiling_msl_m(m: Mission, aid: int) -> float | None:
    """The airframe's ``envelope.altitude_max_m`` (MSL), None when unknown or not stated."""
    try:
        env = airframe_spec(m, aid).envelope
    except (ImportError, KeyError, ValueError):
        return None
    return env.altitude_max_m if env is not None else None


def _start_problems(m: Mission) -> list[Problem]:
    """Start airspeed inside the airspeed envelope (an airframe is trimmed there at the
    start; the envelope lies inside its trimmable range), formation and start altitudes above
    the ground (the origin's height), and below the airframe's ceiling
    (``envelope.altitude_max_m``, above sea level) when it states one."""
    out: list[Problem] = []
    for k, a in enumerate(m.aircraft):
        if a.altitude_m <= 0.0:
            out.append(Problem(f"aircraft[{k}].altitude_m",
                               f"the commanded altitude must be above the ground (the "
                               f"origin's height), got {a.altitude_m:g} m"))
        if a.start.alt_m is not None and a.start.alt_m <= 0.0:
            out.append(Problem(f"aircraft[{k}].start.alt_m",
                               f"the aircraft must start above the ground (the origin's "
                               f"height), got {a.start.alt_m:g} m"))
        ceiling = _ceiling_msl_m(m, a.id)
        if ceiling is not None:
            starts = a.start.alt_m if a.start.alt_m is not None else a.altitude_m
            for name, alt in (("altitude_m", a.altitude_m), ("start.alt_m", starts)):
                msl = m.origin.alt_m + alt
                if msl > ceiling:
                    out.append(Problem(
                        f"aircraft[{k}].{name}",
                        f"{alt:g} m above an origin at {m.origin.alt_m:g} m is {msl:g} m above "
                        f"sea level, above {a.airframe}'s ceiling of {ceiling:g} m (its "
                        f"airspeed envelope no longer trims there)"))
                    break
        lim = _checked_limits(m, a.id)
        v0 = a.start.airspeed_mps
        if lim is not None and v0 is not None and not (
                lim.airspeed_min_mps <= v0 <= lim.airspeed_max_mps):
            out.append(Problem(f"aircraft[{k}].start.airspeed_mps",
                               f"{v0:g} m/s is outside {a.airframe}'s airspeed envelope "
                               f"{lim.airspeed_min_mps:g}-{lim.airspeed_max_mps:g} m/s (the "
                               f"aircraft starts trimmed at this airspeed)"))
    return out


def _link_problems(m: Mission) -> list[Problem]:
    """Two aircraft's links on one port, or a coordination port that is a stand-in's."""
    out: list[Problem] = []
    seen_ap: dict[int, int] = {}
    seen_coord: dict[tuple[str, int], int] = {}
    for k, a in enumerate(m.aircraft):
        ln = a.link
        if ln.autopilot_port is not None:
            if ln.autopilot_port in seen_ap:
                out.append(Problem(f"aircraft[{k}].link.autopilot_port",
                                   f"port {ln.autopilot_port} is also aircraft "
                                   f"{seen_ap[ln.autopilot_port]}'s"))
            seen_ap.setdefault(ln.autopilot_port, a.id)
        if ln.coordination_port is not None:
            key = (ln.coordination_host, ln.coordination_port)
            if key in seen_coord:
                out.append(Problem(f"aircraft[{k}].link.coordination_port",
                                   f"{key[0]}:{key[1]} is also aircraft {seen_coord[key]}'s"))
            seen_coord.setdefault(key, a.id)
    for k, a in enumerate(m.aircraft):
        p = a.link.coordination_port
        if p is not None and p in seen_ap and a.link.coordination_host in (
                "127.0.0.1", "localhost", "0.0.0.0"):
            out.append(Problem(f"aircraft[{k}].link.coordination_port",
                               f"port {p} is aircraft {seen_ap[p]}'s autopilot port"))
    return out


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


def read_mission_data(path: str | FsPath) -> dict:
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
    from cpf_guidance.resources import mission_configs_root
    return mission_configs_root() / "default.yaml"
