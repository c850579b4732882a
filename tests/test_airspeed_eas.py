"""Equivalent vs true airspeed: the stand-in speaks EAS as ArduPlane does, the companion
converts, and a companion that took EAS for TAS is caught by the simulation."""

import math

import pytest

import cpf_guidance.companion.core as companion_core
from cpf_guidance.core.agent import Agent
from cpf_guidance.core.atmosphere import eas2tas_isa
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import guided_change_speed
from cpf_guidance.companion.core import CompanionConfig, CompanionCore
from cpf_guidance.mission import build_agent_params, load_mission
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team
from cpf_guidance.standin.aircraft import build_standin

HIGH = ["origin.alt_m=3000.0"]  # the default mission 3.1 km AMSL: TAS/EAS = 1.166


def test_the_standin_reports_and_obeys_equivalent_airspeed():
    """At 3.1 km AMSL VFR_HUD says TAS/eas2tas, and GUIDED_CHANGE_SPEED 17 (EAS) makes the
    vehicle fly 17·eas2tas true airspeed."""
    m = load_mission("mission_configs/default.yaml", HIGH + ["environment.noise.airspeed_mps=0"])
    vehicle = make_unicycle_team(m)[1]
    standin = build_standin(m, 1, vehicle)
    r = eas2tas_isa(3000.0 + m.aircraft_by_id(1).altitude_m)
    assert r == pytest.approx(1.166, abs=1e-3)
    tas = vehicle.truth_input(m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m).airspeed_mps
    hud = [x for x in standin.telemetry(0) if x.get_type() == "VFR_HUD"]
    assert hud and hud[0].airspeed == pytest.approx(tas / r, abs=1e-5)  # float32
    # the stand-in's cruise is the start's true airspeed, held as EAS
    assert standin.endpoint.params.airspeed_cruise_mps == pytest.approx(tas / r, rel=1e-9)
    cmd = guided_change_speed(17.0, 1, 1)
    cmd.pack(cpfmav.MAVLink(None, srcSystem=1, srcComponent=191))  # header: the companion
    acks = standin.command(0, [cmd])
    assert [a.result for a in acks if a.get_type() == "COMMAND_ACK"] == [0]
    assert standin.last_command.airspeed_mps == pytest.approx(17.0 * r, rel=1e-12)


def test_the_companion_converts_and_prefers_the_autopilots_eas2tas():
    m = load_mission("mission_configs/default.yaml", HIGH)
    o = m.origin
    core = CompanionCore(Agent(build_agent_params(m, 1)),
                         CompanionConfig(1, 20.0, o.lat_deg, o.lon_deg, o.alt_m))
    assert core.eas2tas == 1.0  # nothing known yet
    gpi = cpfmav.MAVLink_global_position_int_message(1000, 0, 0, 3_100_000, 100_000, 0, 0, 0, 0)
    core.on_autopilot(gpi)
    assert core.eas2tas == pytest.approx(eas2tas_isa(3100.0), rel=1e-12)
    autocal = cpfmav.MAVLink_airspeed_autocal_message(0, 0, 0, 0, 1.2, 1, 0, 0, 0, 0, 0, 0)
    core.on_autopilot(autocal)
    assert core.eas2tas == pytest.approx(1.2, rel=1e-6)
    bad = cpfmav.MAVLink_airspeed_autocal_message(0, 0, 0, 0, math.nan, 1, 0, 0, 0, 0, 0, 0)
    core.on_autopilot(bad)
    assert core.counters.eas2tas_refused == 1 and core.eas2tas == pytest.approx(1.2, rel=1e-6)
    # not reported for more than 5 s of the autopilot's time: back to ISA
    core.on_autopilot(cpfmav.MAVLink_global_position_int_message(
        7000, 0, 0, 3_100_000, 100_000, 0, 0, 0, 0))
    assert core.eas2tas == pytest.approx(eas2tas_isa(3100.0), rel=1e-12)


def _along_track_lag(monkeypatch, convert: bool):
    """The default mission at 3.1 km AMSL on the autopilot road (unicycles behind the
    ArduPlane-like stand-in): mean e1 (m; 0 when the aircraft rides ε1 behind its virtual
    target, positive when it is ahead of that place) and ground speed (m/s) of each aircraft
    from 60 s on."""
    if not convert:  # a companion that takes VFR_HUD and GUIDED_CHANGE_SPEED for TAS
        monkeypatch.setattr(companion_core, "eas2tas_isa", lambda alt_m: 1.0)
    m = load_mission("mission_configs/default.yaml", HIGH + ["session.duration_s=90"])
    s, log = run_inprocess(m, "unicycle", plots=False, road="autopilot")
    assert s["outcome"] == "completed"
    out = {}
    for aid in log.rows:
        t = log.column(aid, "t_s")
        k = t >= 60.0
        out[aid] = (float(log.column(aid, "e1_m")[k].mean()),
                    float(log.column(aid, "groundspeed_mps")[k].mean()))
    return out


def test_with_the_conversion_the_aircraft_fly_their_targets(monkeypatch):
    """Converted: each aircraft in its place (|mean e1| < 0.05 m) at the 20 m/s ground
    speed. Not converted, each is given EAS = the TAS it wanted, 16.6 % too fast, and settles
    where its along-track correction cancels the excess: about 7 m ahead of its place
    (measured 7.1-7.2 m; its lag behind the virtual target 7.8 m instead of ε1 = 15 m). The
    SITL's stand-in catches the mistake."""
    good = _along_track_lag(monkeypatch, convert=True)
    for aid, (e1, gs) in good.items():
        assert abs(e1) < 0.05, (aid, e1)
        assert gs == pytest.approx(20.0, abs=0.01), (aid, gs)
    bad = _along_track_lag(monkeypatch, convert=False)
    for aid, (e1, _gs) in bad.items():
        assert 5.0 < e1 < 10.0, (aid, e1)
