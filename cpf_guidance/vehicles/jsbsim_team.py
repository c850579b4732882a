"""JSBSim aircraft as the vehicles of a team run: ``cpf simulate --model jsbsim`` and the SITL.

:class:`JsbsimVehicle` wraps one :class:`~cpf_guidance.vehicles.jsbsim.JsbsimAircraft`
(trimmed at its mission start state, flown through the inner loops) with what a team run
needs from a vehicle (:class:`~cpf_guidance.vehicles.base.Vehicle`: ``truth_input`` for the
stand-in, ``estimate`` for the direct road, ``truth``, ``apply``, ``advance``, ``outcome``).
:func:`make_jsbsim_team` builds one per aircraft of a mission, :func:`make_jsbsim_vehicle`
one of them (what a SITL vehicle process flies).

Time. The vehicle's clock is an integer count of microseconds, ``t_us``, advanced by whole
guidance frames; JSBSim runs ``duration_us · rate_hz / 10⁶`` steps per ``advance`` (a whole
number: the mission checks that the JSBSim rate is a multiple of the guidance rate), so
guidance frame k is at k · frame_us exactly while JSBSim's own float clock is within
rounding of it.

Environment, from the mission (``environment``): the steady wind ramps in linearly over
``model.jsbsim.wind_ramp_s`` (JSBSim trims in still air, and a wind switched on at once
would change the airspeed by the wind speed in one step); turbulence (MIL-F-8785C Dryden,
``milspec`` or ``tustin``, with its severity); discrete gusts at their times, to the JSBSim
step (``step``: added to the wind for ``duration_s``; ``cosine``: JSBSim's one-minus-cosine
gust, rising over half the duration and falling over the other half). Every aircraft's
JSBSim randomness (turbulence) is seeded from
``int_seed(mission.seed, aircraft id, "jsbsim")``.

What the autopilot reports. ``truth_input`` is the true state as the autopilot's sensors
would report it without error (the stand-in adds the mission's estimation noise), except the
wind: an autopilot reports its wind *estimate* (ArduPlane's WIND message), so the vehicle
reports the true wind at the aircraft (steady + gust + turbulence) low-passed with
``model.jsbsim.wind_estimate_tau_s``, updated once per frame.

Frames and units: the mission's local frame (:mod:`cpf_guidance.core.geodesy`), SI, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cpf_guidance.core.types import AutopilotCommand, VehicleEstimate, seconds
from cpf_guidance.vehicles.estimation import Estimator, noise_from_mission
from cpf_guidance.core.geodesy import GeodeticOrigin, StartState
from cpf_guidance.wire.telemetry import TelemetryInput
from cpf_guidance.core.frozen import builder
from cpf_guidance.mission import Mission, airframe_spec
from cpf_guidance.seeding import int_seed, rng
from cpf_guidance.mission.airframes import AirframeSpec
from cpf_guidance.vehicles.base import VehicleOutcome
from cpf_guidance.vehicles.jsbsim import (
    AircraftState, EnvelopeViolation, FlightOutcome, JsbsimAircraft, TrimError,
)

__all__ = ["GustEvent", "JsbsimEnvironment", "JsbsimVehicle", "make_jsbsim_vehicle",
           "make_jsbsim_team", "RUN_OUTCOME_OF"]

#: FlightOutcome → the vehicle outcome (the run outcome's value) a team runner reports
RUN_OUTCOME_OF: dict[FlightOutcome, VehicleOutcome] = {
    FlightOutcome.CRASHED: VehicleOutcome.CRASH,
    FlightOutcome.STALLED: VehicleOutcome.STALL,
    FlightOutcome.LEFT_ENVELOPE: VehicleOutcome.LEFT_ENVELOPE,
    FlightOutcome.NON_FINITE: VehicleOutcome.NUMERICAL_FAILURE,
}


@dataclass(frozen=True, slots=True)
class GustEvent:
    """A discrete gust, in JSBSim steps since the start.

    Attributes
    ----------
    start_step, end_step : the gust acts on steps [start_step, end_step).
    north_mps, east_mps, down_mps : air-mass velocity of the gust (peak for ``cosine``), m/s,
        in the mission's axes.
    shape : ``"step"`` or ``"cosine"``.
    """

    start_step: int
    end_step: int
    north_mps: float
    east_mps: float
    down_mps: float
    shape: str = "step"


@dataclass(frozen=True, slots=True)
class JsbsimEnvironment:
    """What a JSBSim vehicle needs of the mission's environment (SI, mission axes).

    Attributes
    ----------
    wind_ned_mps : steady wind (air-mass velocity), m/s.
    wind_ramp_s : the steady wind ramps in from zero over this time, s.
    turbulence : ``"none"``, ``"milspec"`` or ``"tustin"``.
    severity : named intensity or MIL-F-8785C index 0-7.
    windspeed_20ft_mps : wind at 20 ft for the low-altitude intensity, m/s (None: the
        severity's).
    gusts : the discrete gusts.
    wind_estimate_tau_s : time constant of the reported wind estimate, s (0: instantaneous).
    """

    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_ramp_s: float = 0.0
    turbulence: str = "none"
    severity: str | int = "light"
    windspeed_20ft_mps: float | None = None
    gusts: tuple[GustEvent, ...] = ()
    wind_estimate_tau_s: float = 0.0

    @classmethod
    def from_mission(cls, mission: Mission) -> JsbsimEnvironment:
        env = mission.environment
        rate = mission.model.jsbsim.rate_hz
        gusts = tuple(
            GustEvent(round(g.t_s * rate), round((g.t_s + g.duration_s) * rate),
                      g.north_mps, g.east_mps, g.down_mps, g.shape)
            for g in sorted(env.gusts, key=lambda g: g.t_s))
        t = env.turbulence
        return cls(
            wind_ned_mps=(env.wind.north_mps, env.wind.east_mps, env.wind.down_mps),
            wind_ramp_s=mission.model.jsbsim.wind_ramp_s,
            turbulence=t.model, severity=t.severity, windspeed_20ft_mps=t.windspeed_20ft_mps,
            gusts=gusts, wind_estimate_tau_s=mission.model.jsbsim.wind_estimate_tau_s)


_new_input = builder(TelemetryInput)  # TelemetryInput(...) without the frozen __init__'s cost


class JsbsimVehicle:
    """One JSBSim aircraft of a team, stepped by guidance frames (see the module docstring).

    Parameters
    ----------
    aircraft_id : the mission's aircraft id.
    spec : the airframe (with the mission's overrides).
    start : trimmed start state in the mission frame.
    origin : the mission origin (the flat ground is at its height).
    rate_hz : JSBSim rate, Hz.
    seed : seed of this aircraft's JSBSim randomness.
    environment : wind, turbulence, gusts, wind estimate.
    estimator : estimation errors for the direct road's :meth:`estimate` (None: truth).

    Raises
    ------
    TrimError
        If the trim fails; the message names the aircraft and its airframe.
    """

    model_name = "jsbsim"

    def __init__(self, aircraft_id: int, spec: AirframeSpec, start: StartState,
                 origin: GeodeticOrigin, rate_hz: float = 120.0, seed: int = 0,
                 environment: JsbsimEnvironment | None = None,
                 estimator: Estimator | None = None) -> None:
        self.aircraft_id = aircraft_id
        try:
            self.aircraft = JsbsimAircraft(spec, start, origin, rate_hz=rate_hz, seed=seed)
        except TrimError as exc:
            raise exc.for_aircraft(aircraft_id) from None
        self.origin = origin
        self.rate_hz = float(rate_hz)
        self.env = environment or JsbsimEnvironment()
        self.estimator = estimator
        self.t_us = 0
        self.steps = 0
        self._violation: EnvelopeViolation | None = None
        self._last_cmd: AutopilotCommand | None = None
        e = self.env
        if e.turbulence != "none":
            self.aircraft.set_turbulence(e.turbulence, e.severity, e.windspeed_20ft_mps)
        self._ramp_steps = round(e.wind_ramp_s * self.rate_hz)
        self._wind_on = any(e.wind_ned_mps)
        self._set_steady_wind(0)
        # steps at which the wind or a gust changes: [(step, kind)], in order
        self._boundaries = self._schedule()
        self._state = self.aircraft.state()
        w = self._state
        self._wind_est = (w.wind_n_mps, w.wind_e_mps, w.wind_d_mps)

    # ------------------------------------------------------------------ environment
    def _schedule(self) -> list[int]:
        marks: set[int] = set()
        if self._wind_on and self._ramp_steps > 0:
            marks.update(range(1, self._ramp_steps + 1))
        for g in self.env.gusts:
            marks.add(g.start_step)
            if g.shape == "step":
                marks.add(g.end_step)
        return sorted(marks)

    def _set_steady_wind(self, step: int) -> None:
        if not self._wind_on:
            return
        f = 1.0 if step >= self._ramp_steps else step / self._ramp_steps
        n, e, d = self.env.wind_ned_mps
        self.aircraft.set_wind(f * n, f * e, f * d)

    def _apply_environment(self, step: int) -> None:
        """The wind and gusts that hold from JSBSim step ``step`` on."""
        if self._wind_on and step <= self._ramp_steps:
            self._set_steady_wind(step)
        gn = ge = gd = 0.0
        changed = False
        for g in self.env.gusts:
            if g.shape == "cosine":
                if g.start_step == step:
                    half = (g.end_step - g.start_step) / self.rate_hz / 2.0
                    mag = math.sqrt(g.north_mps ** 2 + g.east_mps ** 2 + g.down_mps ** 2)
                    if mag > 0.0:
                        self.aircraft.cosine_gust(mag, (g.north_mps, g.east_mps, g.down_mps),
                                                  half, 0.0, half)
                continue
            if g.start_step == step or g.end_step == step:
                changed = True
            if g.start_step <= step < g.end_step:
                gn, ge, gd = gn + g.north_mps, ge + g.east_mps, gd + g.down_mps
        if changed:
            self.aircraft.set_gust(gn, ge, gd)

    # ------------------------------------------------------------------ protocol
    def apply(self, cmd: AutopilotCommand) -> None:
        """Hand a command to the inner loops (bank rad, airspeed m/s, altitude above the
        origin m)."""
        self._last_cmd = cmd
        self.aircraft.set_commands(cmd.roll_rad, cmd.altitude_m, cmd.airspeed_mps)

    def advance(self, duration_us: int) -> None:
        """Fly ``duration_us`` (a whole number of JSBSim steps), then check the envelope.

        Once the flight is lost (:meth:`outcome` not None) the vehicle no longer moves.
        """
        if self._violation is not None:
            return
        n_exact = duration_us * self.rate_hz / 1_000_000
        n = round(n_exact)
        if n < 1 or abs(n - n_exact) > 1e-6:
            raise ValueError(f"aircraft {self.aircraft_id}: {duration_us} µs is not a whole "
                             f"number of JSBSim steps at {self.rate_hz:g} Hz")
        ac = self.aircraft
        start, end = self.steps, self.steps + n
        marks = self._boundaries
        if marks and marks[0] < end:
            k = start
            while marks and marks[0] < end:
                m = marks.pop(0)
                if m > k:
                    ac.step(m - k)
                    k = m
                self._apply_environment(m)
            ac.step(end - k)
        else:
            ac.step(n)
        self.steps = end
        self.t_us += duration_us
        self._violation = ac.check_envelope()
        self._state = s = ac.state()
        tau = self.env.wind_estimate_tau_s
        if tau > 0.0:
            a = 1.0 - math.exp(-seconds(duration_us) / tau)
            wn, we, wd = self._wind_est
            self._wind_est = (wn + a * (s.wind_n_mps - wn), we + a * (s.wind_e_mps - we),
                              wd + a * (s.wind_d_mps - wd))
        else:
            self._wind_est = (s.wind_n_mps, s.wind_e_mps, s.wind_d_mps)

    def outcome(self) -> VehicleOutcome | None:
        """None while the flight is fine, else how it was lost."""
        v = self._violation
        return None if v is None else RUN_OUTCOME_OF[v.outcome]

    @property
    def violation(self) -> EnvelopeViolation | None:
        """How the flight was lost (None while it is fine)."""
        return self._violation

    def outcome_detail(self) -> str:
        """A sentence on how the flight was lost ('' while it is fine)."""
        v = self._violation
        return "" if v is None else v.detail

    @property
    def state(self) -> AircraftState:
        """The truth state at :attr:`t_us` (read once per frame)."""
        return self._state

    def truth_input(self, origin_lat_deg: float, origin_lon_deg: float,
                    origin_alt_m: float) -> TelemetryInput:
        """The state as the autopilot's sensors report it, before estimation errors, at
        :attr:`t_us`; the wind is the autopilot's estimate (module docstring)."""
        s = self._state
        wn, we, wd = self._wind_est
        return _new_input(
            t_us=self.t_us, lat_deg=s.lat_deg, lon_deg=s.lon_deg,
            alt_msl_m=origin_alt_m + s.alt_m, rel_alt_m=s.alt_m,
            vn_mps=s.vn_mps, ve_mps=s.ve_mps, vd_mps=s.vd_mps,
            roll_rad=s.roll_rad, pitch_rad=s.pitch_rad, yaw_rad=s.yaw_rad,
            p_radps=s.p_rad_s, q_radps=s.q_rad_s, r_radps=s.r_rad_s,
            airspeed_mps=s.airspeed_mps, throttle_frac=s.throttle_norm,
            wind_n_mps=wn, wind_e_mps=we, wind_d_mps=wd,
            north_m=s.north_m, east_m=s.east_m, down_m=-s.alt_m)

    def truth(self) -> dict[str, float]:
        """Log columns: the team runner's truth columns plus the airframe's."""
        s = self._state
        c = self._last_cmd
        return {
            "north_m": s.north_m, "east_m": s.east_m, "alt_m": s.alt_m,
            "course_rad": s.course_rad, "groundspeed_mps": s.groundspeed_mps,
            "airspeed_mps": s.airspeed_mps, "roll_rad": s.roll_rad,
            "pitch_rad": s.pitch_rad, "yaw_rad": s.yaw_rad, "vd_mps": s.vd_mps,
            "alpha_rad": s.alpha_rad, "beta_rad": s.beta_rad,
            "throttle_norm": s.throttle_norm, "aileron_norm": s.aileron_norm,
            "elevator_norm": s.elevator_norm, "rudder_norm": s.rudder_norm,
            "wind_n_mps": s.wind_n_mps, "wind_e_mps": s.wind_e_mps, "wind_d_mps": s.wind_d_mps,
            "ap_roll_cmd_rad": math.nan if c is None else c.roll_rad,
            "ap_airspeed_cmd_mps": math.nan if c is None else c.airspeed_mps,
            "ap_altitude_cmd_m": math.nan if c is None else c.altitude_m,
        }

    def truth_estimate(self) -> VehicleEstimate:
        """The true state as the guidance's estimate type (no error)."""
        s = self._state
        wn, we, _ = self._wind_est
        return VehicleEstimate(seconds(self.t_us), s.north_m, s.east_m, s.alt_m, s.vn_mps,
                               s.ve_mps, s.airspeed_mps, s.roll_rad, s.yaw_rad, wn, we)

    def estimate(self) -> VehicleEstimate:
        """What the guidance sees on the direct road: the truth through the estimator."""
        est = self.truth_estimate()
        return est if self.estimator is None else self.estimator(est)


def _start_state(mission: Mission, aid: int, spec: AirframeSpec) -> StartState:
    a = mission.aircraft_by_id(aid)
    st = a.start
    alt = st.alt_m if st.alt_m is not None else a.altitude_m
    v = st.airspeed_mps if st.airspeed_mps is not None else spec.airspeed_cruise_mps
    return StartState(st.north_m, st.east_m, alt, math.radians(st.heading_deg), v)


def make_jsbsim_vehicle(mission: Mission, aid: int) -> JsbsimVehicle:
    """The JSBSim vehicle of aircraft ``aid``: its airframe with the mission's overrides,
    trimmed at its start state, in the mission's environment, seeded from the mission.

    Raises
    ------
    TrimError
        Naming the aircraft, when its trim fails.
    ValueError
        If the airframe has no JSBSim model, or the JSBSim rate is not a whole multiple of
        the guidance rate.
    """
    rate = mission.model.jsbsim.rate_hz
    ratio = rate / mission.guidance.rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(f"model.jsbsim.rate_hz ({rate:g}) must be a whole multiple of "
                         f"guidance.rate_hz ({mission.guidance.rate_hz:g})")
    spec = airframe_spec(mission, aid)
    if not spec.has_jsbsim:
        raise ValueError(f"aircraft {aid}: airframe '{spec.name}' has no JSBSim model")
    o = mission.origin
    noise = noise_from_mission(mission.environment.noise)
    estimator = None if noise.zero else Estimator(
        noise, rng(mission.seed, aid, "estimation"), 1.0 / mission.guidance.rate_hz)
    return JsbsimVehicle(aid, spec, _start_state(mission, aid, spec),
                         GeodeticOrigin(o.lat_deg, o.lon_deg, o.alt_m), rate_hz=rate,
                         seed=int_seed(mission.seed, aid, "jsbsim"),
                         environment=JsbsimEnvironment.from_mission(mission),
                         estimator=estimator)


def make_jsbsim_team(mission: Mission) -> dict[int, JsbsimVehicle]:
    """One :class:`JsbsimVehicle` per aircraft of the mission, by id (see
    :func:`make_jsbsim_vehicle`)."""
    return {a.id: make_jsbsim_vehicle(mission, a.id) for a in mission.aircraft}
