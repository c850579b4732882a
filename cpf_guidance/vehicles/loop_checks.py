"""Standard manoeuvres that measure the inner loops of a :class:`JsbsimAircraft`.

Each function flies one manoeuvre from the aircraft's current (trimmed, engaged) state and
returns a frozen result with the figures the inner loops' bounds are stated in (the table
of bounds per airframe opens tests/sim/test_inner_loops.py):

- :func:`bank_step`: bank 0 -> φ_step with altitude and airspeed held; rise time t63 (first
  time the bank reaches 63.2 % of the step), overshoot, and the largest altitude deviation
  while the bank is held.
- :func:`airspeed_step`: airspeed V -> V + ΔV in level flight; settling time into a band.
- :func:`turbulence_run`: a long hold in turbulence; whether the flight stayed in the
  envelope, and the spread of bank, altitude and airspeed.

Angles in radians, SI. The aircraft is sampled at every JSBSim step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cpf_guidance.vehicles.jsbsim import EnvelopeViolation, JsbsimAircraft

__all__ = [
    "BankStepResult",
    "AirspeedStepResult",
    "TurbulenceResult",
    "bank_step",
    "airspeed_step",
    "turbulence_run",
]


@dataclass(frozen=True, slots=True)
class BankStepResult:
    """Figures of a bank step.

    Attributes
    ----------
    step_rad : commanded bank, rad.
    t63_s : time from the command to 63.2 % of the step, s (inf if never reached).
    overshoot : (peak bank − step) / step, ≥ 0.
    alt_dev_max_m : largest |altitude − commanded altitude| over the hold, m.
    airspeed_dev_max_mps : largest |airspeed − commanded airspeed| over the hold, m/s.
    bank_error_end_rad : bank error at the end of the hold, rad.
    beta_max_rad : largest |sideslip| over the hold, rad.
    hold_s : duration of the hold, s.
    """

    step_rad: float
    t63_s: float
    overshoot: float
    alt_dev_max_m: float
    airspeed_dev_max_mps: float
    bank_error_end_rad: float
    beta_max_rad: float
    hold_s: float


@dataclass(frozen=True, slots=True)
class AirspeedStepResult:
    """Figures of an airspeed step.

    Attributes
    ----------
    step_mps : commanded change, m/s.
    settle_s : time after which the airspeed stays within ``band_mps`` of the command, s
        (inf if it is outside at the end of the window).
    band_mps : the settling band, m/s.
    overshoot_mps : largest excursion beyond the command in the step's direction, m/s.
    alt_dev_max_m : largest |altitude − commanded altitude|, m.
    """

    step_mps: float
    settle_s: float
    band_mps: float
    overshoot_mps: float
    alt_dev_max_m: float


@dataclass(frozen=True, slots=True)
class TurbulenceResult:
    """Figures of a hold in turbulence.

    Attributes
    ----------
    duration_s : simulated time flown, s.
    violation : the envelope violation that ended the run early, or None.
    finite : True when every sampled state was finite.
    roll_sd_rad : standard deviation of the bank angle, rad.
    alt_dev_max_m : largest |altitude − commanded altitude|, m.
    airspeed_sd_mps : standard deviation of the airspeed, m/s.
    """

    duration_s: float
    violation: EnvelopeViolation | None
    finite: bool
    roll_sd_rad: float
    alt_dev_max_m: float
    airspeed_sd_mps: float


def _steps(aircraft: JsbsimAircraft, seconds: float) -> int:
    return round(seconds / aircraft.dt_s)


def bank_step(aircraft: JsbsimAircraft, step_rad: float = math.radians(30.0),
              hold_s: float = 30.0) -> BankStepResult:
    """Command a bank of ``step_rad`` at the current altitude and airspeed, hold it.

    The aircraft should be wings-level; the commands are the current altitude and airspeed.
    """
    s0 = aircraft.state()
    alt_cmd, v_cmd = s0.alt_m, s0.airspeed_mps
    aircraft.set_commands(step_rad, alt_cmd, v_cmd)
    t0 = s0.t_s
    t63 = math.inf
    peak = 0.0
    alt_dev = v_dev = beta_max = 0.0
    s = s0
    for _ in range(_steps(aircraft, hold_s)):
        aircraft.step()
        s = aircraft.state()
        phi = s.roll_rad
        if math.isinf(t63) and phi * math.copysign(1.0, step_rad) >= 0.632 * abs(step_rad):
            t63 = s.t_s - t0
        peak = max(peak, phi * math.copysign(1.0, step_rad))
        alt_dev = max(alt_dev, abs(s.alt_m - alt_cmd))
        v_dev = max(v_dev, abs(s.airspeed_mps - v_cmd))
        beta_max = max(beta_max, abs(s.beta_rad))
    return BankStepResult(step_rad=step_rad, t63_s=t63,
                          overshoot=max(0.0, peak - abs(step_rad)) / abs(step_rad),
                          alt_dev_max_m=alt_dev, airspeed_dev_max_mps=v_dev,
                          bank_error_end_rad=step_rad - s.roll_rad, beta_max_rad=beta_max,
                          hold_s=hold_s)


def airspeed_step(aircraft: JsbsimAircraft, step_mps: float = 4.0, window_s: float = 20.0,
                  band_mps: float = 0.5) -> AirspeedStepResult:
    """Command the current airspeed + ``step_mps`` in wings-level flight at constant altitude."""
    s0 = aircraft.state()
    alt_cmd = s0.alt_m
    v_cmd = s0.airspeed_mps + step_mps
    aircraft.set_commands(0.0, alt_cmd, v_cmd)
    t0 = s0.t_s
    last_out = 0.0
    over = alt_dev = 0.0
    sign = math.copysign(1.0, step_mps)
    for _ in range(_steps(aircraft, window_s)):
        aircraft.step()
        s = aircraft.state()
        err = s.airspeed_mps - v_cmd
        if abs(err) > band_mps or not math.isfinite(err):
            last_out = s.t_s - t0
        over = max(over, sign * err)
        alt_dev = max(alt_dev, abs(s.alt_m - alt_cmd))
    settle = math.inf if last_out >= window_s - 2 * aircraft.dt_s else last_out
    return AirspeedStepResult(step_mps=step_mps, settle_s=settle, band_mps=band_mps,
                              overshoot_mps=over, alt_dev_max_m=alt_dev)


def turbulence_run(aircraft: JsbsimAircraft, duration_s: float,
                   check_every_s: float = 0.1) -> TurbulenceResult:
    """Hold the current bank (wings level), altitude and airspeed for ``duration_s``.

    Set the turbulence on the aircraft first. The envelope is checked every
    ``check_every_s``; the run stops at the first violation.
    """
    s0 = aircraft.state()
    alt_cmd, v_cmd = s0.alt_m, s0.airspeed_mps
    aircraft.set_commands(0.0, alt_cmd, v_cmd)
    every = max(1, _steps(aircraft, check_every_s))
    n = sum_phi = sum_phi2 = sum_v = sum_v2 = 0.0
    alt_dev = 0.0
    finite = True
    violation = None
    t0 = s0.t_s
    s = s0
    for _ in range(_steps(aircraft, duration_s) // every):
        aircraft.step(every)
        s = aircraft.state()
        vals = (s.roll_rad, s.alt_m, s.airspeed_mps, s.north_m, s.east_m)
        if not all(math.isfinite(v) for v in vals):
            finite = False
        violation = aircraft.check_envelope()
        if violation is not None or not finite:
            break
        n += 1
        sum_phi += s.roll_rad
        sum_phi2 += s.roll_rad ** 2
        sum_v += s.airspeed_mps
        sum_v2 += s.airspeed_mps ** 2
        alt_dev = max(alt_dev, abs(s.alt_m - alt_cmd))

    def sd(total: float, total2: float) -> float:
        if n < 2:
            return math.nan
        return math.sqrt(max(0.0, total2 / n - (total / n) ** 2))

    return TurbulenceResult(duration_s=s.t_s - t0, violation=violation, finite=finite,
                            roll_sd_rad=sd(sum_phi, sum_phi2), alt_dev_max_m=alt_dev,
                            airspeed_sd_mps=sd(sum_v, sum_v2))
