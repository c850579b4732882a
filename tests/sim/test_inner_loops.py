"""Inner loops (aircraft/systems/cpf_inner_loops.xml) on both airframes, at 120 Hz.

Bounds (cpfuav: the project's acceptance bounds; c172p's own, chosen for a 1000 kg
aircraft at 50 m/s with a piston engine whose RPM lags the throttle by about 1.5 s):

==========================================  ===========  ===========
check                                        cpfuav       c172p
==========================================  ===========  ===========
bank step 0 -> ±30° at cruise: t63           <= 1.0 s     <= 1.5 s
bank step: overshoot                         <= 15 %      <= 15 %
30° bank held 30 s: altitude deviation       <= 2 m       <= 3 m
airspeed +4 m/s: settles within 0.5 m/s in   <= 8 s       <= 12 s
light turbulence (Tustin): no crash, no NaN  60 s (600 s with CPF_LONG_TESTS=1), both
==========================================  ===========  ===========

The figures measured by these manoeuvres are in aircraft/cpfuav/README.md.
"""

from __future__ import annotations

import math

import pytest

from cpf_guidance.vehicles.loop_checks import airspeed_step, bank_step, turbulence_run

BOUNDS = {
    "cpfuav": {"t63_s": 1.0, "overshoot": 0.15, "alt_dev_m": 2.0, "settle_s": 8.0},
    "c172p": {"t63_s": 1.5, "overshoot": 0.15, "alt_dev_m": 3.0, "settle_s": 12.0},
}
AIRFRAMES = sorted(BOUNDS)


@pytest.mark.parametrize("name", AIRFRAMES)
@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["right", "left"])
def test_bank_step_and_hold(make_aircraft, name: str, sign: float) -> None:
    """Bank 0 -> ±30° held 30 s at constant commanded altitude and airspeed."""
    b = BOUNDS[name]
    ac = make_aircraft(name)
    r = bank_step(ac, sign * math.radians(30.0), hold_s=30.0)
    assert r.t63_s <= b["t63_s"], r
    assert r.overshoot <= b["overshoot"], r
    assert r.alt_dev_max_m <= b["alt_dev_m"], r
    assert abs(math.degrees(r.bank_error_end_rad)) < 0.5, r  # holds the bank within 0.5°
    assert ac.check_envelope() is None


@pytest.mark.parametrize("name", AIRFRAMES)
def test_airspeed_step(make_aircraft, name: str) -> None:
    """Airspeed +4 m/s in level flight settles within ±0.5 m/s in the bound."""
    ac = make_aircraft(name)
    r = airspeed_step(ac, 4.0, window_s=20.0, band_mps=0.5)
    assert r.settle_s <= BOUNDS[name]["settle_s"], r
    assert r.alt_dev_max_m < 2.0, r  # altitude held while the throttle works


@pytest.mark.slow
@pytest.mark.parametrize("name", AIRFRAMES)
def test_light_turbulence(make_aircraft, sim_duration, name: str) -> None:
    """Light Tustin turbulence: the whole run stays in the envelope with a finite state."""
    seconds = sim_duration(60.0, 600.0)
    ac = make_aircraft(name, seed=11)
    ac.set_turbulence("tustin", "light")
    r = turbulence_run(ac, seconds)
    assert r.violation is None, r.violation
    assert r.finite
    assert r.duration_s == pytest.approx(seconds, abs=0.2)
    # loose sanity bounds on the spread, so a loop that "survives" by luck is caught
    assert math.degrees(r.roll_sd_rad) < 3.0, r
    assert r.alt_dev_max_m < 10.0, r


def test_bank_command_clipped_to_bank_limit(make_aircraft) -> None:
    """A 70° command flies the airframe's 45° limit (within 1°), altitude within 3 m."""
    ac = make_aircraft("cpfuav")
    r = bank_step(ac, math.radians(70.0), hold_s=20.0)
    bank = math.radians(70.0) - r.bank_error_end_rad
    assert math.degrees(bank) == pytest.approx(45.0, abs=1.0)
    assert r.alt_dev_max_m < 3.0


def test_climb_is_rate_limited(make_aircraft) -> None:
    """A 30 m climb command: climb rate never above the airframe's limit + 0.3 m/s."""
    ac = make_aircraft("cpfuav")
    s0 = ac.state()
    ac.set_commands(0.0, s0.alt_m + 30.0, s0.airspeed_mps)
    fastest = 0.0
    for _ in range(25 * 12):
        ac.step(10)
        fastest = max(fastest, -ac.state().vd_mps)
    s = ac.state()
    assert fastest <= ac.spec.climb_rate_max_mps + 0.3
    assert s.alt_m - s0.alt_m == pytest.approx(30.0, abs=0.5)
    assert s.airspeed_mps == pytest.approx(s0.airspeed_mps, abs=0.5)
