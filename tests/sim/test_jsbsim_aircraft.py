"""JsbsimAircraft: loading, trimmed start, frames, seeds, environment, envelope."""

from __future__ import annotations

import hashlib
import math
import re
import tempfile
from pathlib import Path

import jsbsim
import pytest

from cpf_guidance.resources import aircraft_root
from cpf_guidance.mission.airframes import load_airframe
from cpf_guidance.core.geodesy import LocalTangentPlane, StartState
from cpf_guidance.vehicles.jsbsim import (
    FlightOutcome,
    JsbsimAircraft,
    TrimError,
    inner_loop_properties,
    jsbsim_seeds,
)

AIRFRAMES = ["cpfuav", "c172p"]


@pytest.mark.parametrize("name", AIRFRAMES)
def test_trimmed_start_matches_start_state(make_aircraft, origin, name: str) -> None:
    """Start state reproduced: position 1 mm, altitude 1 cm, heading 0.01°, airspeed 1 cm/s."""
    spec = load_airframe(name)
    ac = make_aircraft(name, north_m=1500.0, east_m=-800.0, heading_rad=math.radians(-120))
    s = ac.state()
    assert s.t_s == 0.0
    assert s.north_m == pytest.approx(1500.0, abs=1e-3)
    assert s.east_m == pytest.approx(-800.0, abs=1e-3)
    assert s.alt_m == pytest.approx(ac.fdm["position/geod-alt-ft"] * 0.3048 - origin.alt_m)
    assert s.alt_m == pytest.approx(100.0 if name == "cpfuav" else 300.0, abs=0.01)
    assert math.degrees(s.yaw_rad) == pytest.approx(-120.0, abs=0.01)
    assert s.airspeed_mps == pytest.approx(spec.airspeed_cruise_mps, abs=0.01)
    assert s.course_rad == pytest.approx(s.yaw_rad, abs=1e-3)  # no wind, no sideslip
    assert abs(s.roll_rad) < math.radians(0.5) and abs(s.vd_mps) < 0.01
    assert ac.engaged


@pytest.mark.parametrize("name", AIRFRAMES)
def test_level_hold_is_bumpless(make_aircraft, name: str) -> None:
    """20 s after the engaged start: altitude within 0.1 m, airspeed 0.05 m/s, bank 0.5°."""
    ac = make_aircraft(name)
    s0 = ac.state()
    worst_alt = worst_v = worst_phi = 0.0
    for _ in range(20 * 12):
        ac.step(10)
        s = ac.state()
        worst_alt = max(worst_alt, abs(s.alt_m - s0.alt_m))
        worst_v = max(worst_v, abs(s.airspeed_mps - s0.airspeed_mps))
        worst_phi = max(worst_phi, abs(s.roll_rad))
    assert worst_alt < 0.1 and worst_v < 0.05 and math.degrees(worst_phi) < 0.5
    # kinematics: the local-frame velocity is the rate of the local-frame position
    n0, e0 = s.north_m, s.east_m
    ac.step(12)
    s1 = ac.state()
    assert (s1.north_m - n0) / (12 * ac.dt_s) == pytest.approx(0.5 * (s.vn_mps + s1.vn_mps),
                                                               abs=0.01)
    assert (s1.east_m - e0) / (12 * ac.dt_s) == pytest.approx(0.5 * (s.ve_mps + s1.ve_mps),
                                                              abs=0.01)
    assert ac.t_s == pytest.approx(20.1, abs=1e-9)


def test_re_engage_is_bumpless(make_aircraft) -> None:
    """Disengage in a 30° turn, engage again: aileron/elevator/throttle jump < 0.02 (norm)."""
    ac = make_aircraft("cpfuav")
    s = ac.state()
    ac.set_commands(math.radians(30.0), s.alt_m, s.airspeed_mps)
    ac.step(120 * 10)
    ac.disengage()
    assert not ac.engaged
    ac.step(12)
    before = ac.state()
    ac.engage()
    ac.step(1)
    after = ac.state()
    assert abs(after.aileron_norm - before.aileron_norm) < 0.02
    assert abs(after.elevator_norm - before.elevator_norm) < 0.02
    assert abs(after.throttle_norm - before.throttle_norm) < 0.02
    assert ac.fdm["ap/roll-cmd-rad"] == pytest.approx(before.roll_rad, abs=0.01)


def test_trim_failure_names_the_airframe(origin) -> None:
    spec = load_airframe("cpfuav")
    start = StartState(0.0, 0.0, 100.0, 0.0, 0.5 * spec.stall_speed_mps)
    with pytest.raises(TrimError, match="airframe 'cpfuav'") as info:
        JsbsimAircraft(spec, start, origin)
    assert info.value.airframe == "cpfuav"
    spec = load_airframe("c172p")
    with pytest.raises(TrimError, match="airframe 'c172p'"):
        JsbsimAircraft(spec, StartState(0.0, 0.0, 300.0, 0.0, 12.0), origin)


def test_bad_arguments(origin) -> None:
    with pytest.raises(ValueError, match="no JSBSim model"):
        JsbsimAircraft(load_airframe("unicycle"), StartState(0, 0, 100, 0, 5), origin)
    with pytest.raises(ValueError, match="below the ground"):
        JsbsimAircraft(load_airframe("cpfuav"), StartState(0, 0, -5, 0, 20), origin)


def test_non_finite_command_refused(make_aircraft) -> None:
    ac = make_aircraft("cpfuav")
    with pytest.raises(ValueError, match="non-finite"):
        ac.set_commands(math.nan, 100.0, 20.0)


def test_c172p_uses_the_installed_model_untouched(origin, tmp_path, monkeypatch) -> None:
    """The wheel's c172p.xml is read, not modified; no temporary folder or output remains
    (in a temporary folder of this test's own: other processes, another test worker say,
    may be loading a model in the machine's /tmp at the same moment)."""
    src = Path(jsbsim.get_default_root_dir()) / "aircraft" / "c172p" / "c172p.xml"
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    ac = JsbsimAircraft(load_airframe("c172p"), StartState(0, 0, 300, 0, 50), origin)
    assert list(tmp.iterdir()) == []
    assert hashlib.sha256(src.read_bytes()).hexdigest() == digest
    assert ac.fdm.get_output_filename(0) == ""  # no output channel configured
    assert ac.fdm["ap/gains/roll-kp"] == load_airframe("c172p").gains.roll_kp


def test_gains_written_to_properties(make_aircraft) -> None:
    ac = make_aircraft("cpfuav")
    props = inner_loop_properties(ac.spec)
    for path, value in props.items():
        assert ac.fdm[path] == pytest.approx(value), path
    assert ac.fdm["ap/limits/bank-max-rad"] == pytest.approx(math.radians(45.0))


def test_system_file_documents_its_properties() -> None:
    """Every property the system file declares is documented in its header comment."""
    text = (aircraft_root() / "systems" / "cpf_inner_loops.xml").read_text()
    header = text.split("-->", 1)[0]
    declared = re.findall(r"<property value=\"[^\"]*\">([^<]+)</property>", text)
    assert len(declared) > 30
    for prop in declared:
        assert prop.strip() in header, prop
    # and the wrapper writes only properties the file declares
    assert set(inner_loop_properties(load_airframe("cpfuav"))) <= {p.strip() for p in declared}


def test_wind_and_gusts(make_aircraft) -> None:
    """Wind set in the origin's axes reads back within 1e-9 m/s; a gust adds to it.

    (JSBSim keeps the wind in the local-level axes, which turn by the meridian convergence
    as the aircraft moves: 1e-6 m/s of change over one step here.)
    """
    ac = make_aircraft("cpfuav", north_m=10_000.0, east_m=15_000.0)
    ac.set_wind(3.0, -4.0, 0.5)
    ac.step(1)
    s = ac.state()
    assert (s.wind_n_mps, s.wind_e_mps, s.wind_d_mps) == pytest.approx((3.0, -4.0, 0.5),
                                                                       abs=1e-6)
    ac.set_gust(1.0, 0.0, 0.0)
    ac.step(1)
    assert ac.state().wind_n_mps == pytest.approx(4.0, abs=1e-6)
    ac.set_gust(0.0, 0.0, 0.0)
    ac.cosine_gust(5.0, (0.0, 1.0, 0.0), rise_s=1.0, hold_s=1.0, fall_s=1.0)
    peak = 0.0
    for _ in range(4 * 12):
        ac.step(10)
        peak = max(peak, ac.state().wind_e_mps + 4.0)
    assert peak == pytest.approx(5.0, abs=0.2)  # the gust is added to the steady wind
    assert ac.check_envelope() is None


def test_turbulence_api_validates(make_aircraft) -> None:
    ac = make_aircraft("cpfuav")
    with pytest.raises(ValueError, match="turbulence kind"):
        ac.set_turbulence("dryden")
    with pytest.raises(ValueError, match="severity"):
        ac.set_turbulence("tustin", "extreme")
    with pytest.raises(ValueError, match="0-7"):
        ac.set_turbulence("tustin", 9)
    ac.set_turbulence("milspec", 4, windspeed_20ft_mps=10.0)
    assert ac.fdm["atmosphere/turb-type"] == 3
    assert ac.fdm["atmosphere/turbulence/milspec/severity"] == 4
    ac.set_turbulence("none")
    assert ac.fdm["atmosphere/turb-type"] == 0


def test_seeds_determine_turbulence(make_aircraft) -> None:
    """Equal seeds: bit-identical tracks; different seeds: different turbulence.

    The three aircraft are stepped interleaved in one process, so no hidden shared state
    (JSBSim's default generator, a global) can make them agree or differ by accident.
    """
    fleet = [make_aircraft("cpfuav", seed=s) for s in (7, 7, 8)]
    for ac in fleet:
        ac.set_turbulence("tustin", "light")
    tracks: list[list[tuple[float, ...]]] = [[], [], []]
    for _ in range(20 * 10):  # 20 s, sampled at 10 Hz
        for ac, track in zip(fleet, tracks, strict=True):
            ac.step(12)
            s = ac.state()
            track.append((s.north_m, s.east_m, s.alt_m, s.wind_n_mps, s.wind_d_mps))
    assert tracks[0] == tracks[1]
    diff = max(abs(a[4] - b[4]) for a, b in zip(tracks[0], tracks[2], strict=True))
    assert diff > 0.5  # vertical gusts differ by more than 0.5 m/s somewhere
    assert jsbsim_seeds(7) != jsbsim_seeds(8)
    assert all(0 <= x < 2**31 for x in jsbsim_seeds(7))


def test_crash_detected(make_aircraft) -> None:
    """Commanding an altitude below the ground ends in CRASHED, not in a NaN run."""
    ac = make_aircraft("cpfuav")
    ac.set_commands(0.0, -50.0, 20.0)
    outcome = None
    for _ in range(120 * 10):
        ac.step(12)
        v = ac.check_envelope()
        if v is not None:
            outcome = v
            break
    assert outcome is not None and outcome.outcome is FlightOutcome.CRASHED
    assert "ground" in outcome.detail


def test_stall_detected(make_aircraft) -> None:
    """Commanding 6 m/s (stall 9.6 m/s) at constant altitude ends in STALLED or CRASHED."""
    ac = make_aircraft("cpfuav")
    ac.set_commands(0.0, 100.0, 6.0)
    violation = None
    for _ in range(120 * 10):
        ac.step(12)
        violation = ac.check_envelope()
        if violation is not None:
            break
    assert violation is not None
    assert violation.outcome is FlightOutcome.STALLED
    assert "stall" in violation.detail


def test_attitude_envelope(make_aircraft) -> None:
    ac = make_aircraft("cpfuav")
    ac.disengage()
    ac.fdm["fcs/aileron-cmd-norm"] = 1.0  # full aileron, no loops: rolls over
    violation = None
    for _ in range(120 * 5):
        ac.step(6)
        violation = ac.check_envelope()
        if violation is not None:
            break
    assert violation is not None and violation.outcome is FlightOutcome.LEFT_ENVELOPE
    assert "bank" in violation.detail


def test_rate_is_set_before_load(make_aircraft) -> None:
    """At 240 Hz the inner loops still hold level flight (their dt is the load-time dt)."""
    ac = make_aircraft("cpfuav", rate_hz=240.0)
    assert ac.dt_s == pytest.approx(1 / 240)
    assert ac.fdm.get_delta_t() == pytest.approx(1 / 240)
    s0 = ac.state()
    ac.set_commands(math.radians(30.0), s0.alt_m, s0.airspeed_mps)
    ac.step(240 * 5)
    s = ac.state()
    assert math.degrees(s.roll_rad) == pytest.approx(30.0, abs=1.0)
    assert abs(s.alt_m - s0.alt_m) < 1.0


def test_local_frame_consistent_far_from_origin(make_aircraft, origin) -> None:
    """20 km from the origin, heading and position still agree with the local frame."""
    ac = make_aircraft("cpfuav", north_m=0.0, east_m=20_000.0, heading_rad=0.0)
    s = ac.state()
    ltp = LocalTangentPlane(origin)
    n, e, _ = ltp.geodetic_to_local(s.lat_deg, s.lon_deg, s.alt_m + origin.alt_m)
    assert (n, e) == pytest.approx((s.north_m, s.east_m), abs=1e-6)
    assert s.east_m == pytest.approx(20_000.0, abs=1e-3)
    assert math.degrees(s.yaw_rad) == pytest.approx(0.0, abs=0.01)
    assert math.degrees(math.atan2(s.ve_mps, s.vn_mps)) == pytest.approx(0.0, abs=0.01)
    # JSBSim's own heading there differs by the meridian convergence, ~ Δλ sin(lat): east
    # of the origin the local North leans west, so flying the origin's North is +0.19°
    dlon = math.radians(s.lon_deg - origin.lon_deg)
    conv = math.degrees(dlon * math.sin(math.radians(origin.lat_deg)))
    assert conv == pytest.approx(0.19, abs=0.01)
    assert ac.fdm["attitude/psi-deg"] % 360 == pytest.approx(conv, abs=0.005)
