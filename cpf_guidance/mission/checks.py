"""The checks of a mission that span fields, beside the schema's: ids used once, the path
buildable and every formation offset outside its turns, airframes known and their overrides
valid, a connected topology, rates that divide the clock, links and faults that name real
aircraft, and the speed assignment inside every aircraft's airspeed envelope in the
mission's wind. Each finding is a :class:`~cpf_guidance.problems.Problem` naming
the field.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from cpf_guidance.core import paths as P
from cpf_guidance.core.agent import Limits
from cpf_guidance.core.graph import GraphError
from cpf_guidance.mission.build import (
    airframe_defaults, airframe_limits, airframe_spec, known_airframe, mission_graph,
    reference_path,
)
from cpf_guidance.problems import Problem
from cpf_guidance.mission.schema import FaultKind, Mission
from cpf_guidance.wire.signing import KeyFileError, read_key

__all__ = ["semantic_problems"]


def semantic_problems(m: Mission) -> list[Problem]:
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
                    airframe_defaults(a.airframe, a.airframe_overrides)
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
        if f.kind is not FaultKind.KILL_COMPANION and f.duration_s is None:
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


def _path_samples(ref: P.Path, n: int = 1441) -> tuple[np.ndarray, np.ndarray]:
    """(heading_rad, curvature_per_m) of the reference path at ``n`` points over one length
    (one point for an unbounded line), as numpy arrays."""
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
    heading, curvature = _path_samples(ref)
    wn, we = m.environment.wind.north_mps, m.environment.wind.east_mps
    w_par = wn * np.cos(heading) + we * np.sin(heading)
    w_perp = -wn * np.sin(heading) + we * np.cos(heading)
    windy = f" in the mission's wind ({wn:g}, {we:g}) m/s N/E" if wn or we else ""
    vd, vr = m.speed.vd_mps, m.coordination.vr_max_mps
    out: list[Problem] = []

    def needed(lo: float, hi: float, factor: np.ndarray) -> tuple[float, float]:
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
    except (KeyError, ValueError):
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


