"""The mission file's schema: pydantic models, frozen, that reject unknown keys.

Units are part of every key name (``heading_deg``, ``vd_mps``); the models hold the values
as the file states them, and :mod:`cpf_guidance.mission.build` turns them into radians and
SI for the rest of the code. The checks that span fields (ids, topology, envelope) are in
:mod:`cpf_guidance.mission.checks`; reading and overriding a file in
:mod:`cpf_guidance.mission.load`.
"""

from __future__ import annotations

import enum
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator

from cpf_guidance.core.types import TEAM_EPOCH_UNIX_US

__all__ = [
    "Origin", "LinePath", "CirclePath", "RacetrackPath", "LawnmowerPath", "LineSegment",
    "ArcSegment", "CompositeSpec", "PathSpec", "Speed", "Guidance", "Topology",
    "Coordination", "Start", "LimitsSpec", "LinkSpec", "StandInSpec", "AircraftSpec",
    "UnicycleModel", "JsbsimModel", "Model", "Wind", "Turbulence", "Gust", "Noise",
    "Environment", "LinkFaultSpec", "DirectedLink", "Network", "FaultKind", "FaultEvent",
    "Security",
    "Session", "Evaluation", "Mission",
]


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


class FaultKind(enum.StrEnum):
    """What a fault event does to ``aircraft`` (``faults[].kind``)."""

    KILL_COMPANION = "kill_companion"  # its companion dies at t_s (for good)
    AUTOPILOT_LINK_CUT = "autopilot_link_cut"  # its autopilot link carries nothing
    LEAVE_GUIDED = "leave_guided"  # a pilot takes it out of GUIDED, into ``mode``
    SILENCE = "silence"  # its coordination messages are lost


class FaultEvent(_Strict):
    """One event of the mission's fault timeline: ``kind`` (:class:`FaultKind`) at ``t_s``,
    for ``duration_s`` (every kind but ``kill_companion`` needs one)."""

    t_s: NonNegFloat
    kind: FaultKind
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
