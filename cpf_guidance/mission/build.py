"""From a validated mission to what the code flies: the reference path, the topology, each
aircraft's airframe and limits, its agent's frozen parameters, its stand-in's clocks.

Degrees and the file's units stop here: everything these functions return is in radians
and SI (``Limits.bank_limit_rad``, ``AgentParams``).
"""

from __future__ import annotations

import math

from cpf_guidance.core import paths as P
from cpf_guidance.core.agent import AgentParams, Limits
from cpf_guidance.core.coordination import CoordinationParams, Mode, ProtocolKind
from cpf_guidance.core.following import Feedforward, FollowingGains
from cpf_guidance.core.graph import Graph, chain, complete, ring, star
from cpf_guidance.core.guard import GuardLimits, limits_for
from cpf_guidance.core.trigger import lower_bound
from cpf_guidance.mission.schema import (
    CirclePath, CompositeSpec, LawnmowerPath, LinePath, LineSegment, Mission, RacetrackPath,
    PathSpec, Topology,
)
from cpf_guidance.mission.airframes import AirframeSpec, load_airframe

__all__ = [
    "reference_path", "aircraft_path", "mission_graph", "airframe_spec", "airframe_limits",
    "airframe_defaults", "known_airframe", "build_agent_params", "guard_limits",
    "standin_boot_us", "standin_unix_epoch_us",
]


def reference_path(spec: PathSpec) -> P.Path:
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
    """Aircraft ``aid``'s own path: the reference path offset by its ``lateral_m``."""
    return P.OffsetPath(reference_path(mission.path), mission.aircraft_by_id(aid).lateral_m)


def mission_graph(mission: Mission) -> Graph:
    """The coordination topology over the mission's ids (named, or explicit edges)."""
    ids = mission.ids
    topo = mission.coordination.topology
    if isinstance(topo, Topology):
        return Graph(ids, tuple(tuple(e) for e in topo.edges))
    return {"complete": complete, "ring": ring, "chain": chain, "star": star}[topo](ids)


_UNICYCLE_LIMITS = {"bank_limit_deg": 60.0, "airspeed_min_mps": 1.0, "airspeed_max_mps": 30.0}


def airframe_spec(mission: Mission, aid: int) -> AirframeSpec:
    """The :class:`~cpf_guidance.mission.airframes.AirframeSpec` of aircraft ``aid``, with the
    mission's ``airframe_overrides`` applied (ValueError names a bad override)."""
    a = mission.aircraft_by_id(aid)
    spec = load_airframe(a.airframe)
    return spec.with_overrides(a.airframe_overrides) if a.airframe_overrides else spec


def airframe_limits(mission: Mission, aid: int) -> Limits:
    """The guidance limits of one aircraft: its airframe's (with the mission's
    ``airframe_overrides``), overridden by its ``limits``."""
    a = mission.aircraft_by_id(aid)
    base = airframe_defaults(a.airframe, a.airframe_overrides)
    over = {k: v for k, v in a.limits.model_dump().items() if v is not None}
    vals = {**base, **over}
    return Limits(math.radians(vals["bank_limit_deg"]), vals["airspeed_min_mps"],
                  vals["airspeed_max_mps"])


def airframe_defaults(name: str, overrides: dict | None = None) -> dict[str, float]:
    """The guidance limits of airframe ``name`` (with ``overrides`` applied) in the file's
    units: ``bank_limit_deg``, ``airspeed_min_mps``, ``airspeed_max_mps``. KeyError for an
    unknown airframe, ValueError for a bad override."""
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
    """Whether an airframe of that name exists."""
    try:
        airframe_defaults(name)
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


def standin_boot_us(mission: Mission, aid: int) -> int:
    """The stand-in's time_boot at simulated t = 0, µs (``aircraft[].standin.boot_s``):
    autopilot time minus session time of aircraft ``aid``."""
    return int(round(mission.aircraft_by_id(aid).standin.boot_s * 1_000_000))


def standin_unix_epoch_us(mission: Mission, aid: int) -> int | None:
    """The UNIX time (µs) of the stand-in's boot, for its SYSTEM_TIME
    (``session.standin_unix_time_s`` minus its boot time), None without GPS time."""
    u = mission.session.standin_unix_time_s
    return None if u is None else u * 1_000_000 - standin_boot_us(mission, aid)


