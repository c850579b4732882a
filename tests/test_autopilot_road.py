"""The in-process autopilot road: companion core ⇄ MAVLink messages ⇄ ArduPlane-like stand-in."""

import math

import pytest

from cpf_guidance.core.agent import Agent
from cpf_guidance.core.types import MessageKind
from cpf_guidance.wire import cpfmav
from cpf_guidance.standin.endpoint import PlaneMode
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.companion.core import (
    ONBOARD_COMPONENT_ID, CompanionConfig, CompanionCore, EngageState,
)
from cpf_guidance.mission import build_agent_params, load_mission
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team
from cpf_guidance.standin.aircraft import build_standin


def test_autopilot_road_flies_the_paper_mission_like_the_direct_road():
    """Same mission, both roads: consensus, same event counts within 10 %, cross-track RMS
    within 0.05 m of each other (the autopilot road rounds roll to centidegrees, airspeed to
    0.1 m/s steps and positions to 1e-7 deg)."""
    m = load_mission("mission_configs/paper_fig3.yaml", ["coordination.mu_m=0.01",
                                                         "session.duration_s=10"])
    d, _ = run_inprocess(m, plots=False, road="direct")
    a, _ = run_inprocess(m, plots=False, road="autopilot")
    assert a["road"] == "autopilot" and a["outcome"] == "completed"
    assert a["formation"]["theta_spread_m"] < 0.05
    for x, y in zip(d["aircraft"], a["aircraft"]):
        assert abs(x["events"] - y["events"]) <= max(2, 0.1 * x["events"])
        assert y["cross_track_rms_m"] == pytest.approx(x["cross_track_rms_m"], abs=0.05)


def make_pair(mission, aid):
    vehicle = make_unicycle_team(mission)[aid]
    standin = build_standin(mission, aid, vehicle)
    o = mission.origin
    core = CompanionCore(Agent(build_agent_params(mission, aid)),
                         CompanionConfig(aid, mission.guidance.rate_hz, o.lat_deg, o.lon_deg,
                                         o.alt_m))
    up, down = LinkCodec(aid, ONBOARD_COMPONENT_ID), LinkCodec(aid, 1)

    def send(t_us, msgs):
        decoded = [m for x in msgs for m in down.decode_datagram(up.encode(x)).messages]
        for r in standin.command(t_us, decoded):
            core.on_autopilot(r)
        return decoded

    return vehicle, standin, core, send


def test_companion_stops_outside_guided_and_resumes():
    """A pilot switches the stand-in to FBWA at 2 s and back to GUIDED at 4 s: the companion
    sends no command in between, announces LEAVING once, then REJOIN and commands again."""
    m = load_mission("mission_configs/paper_fig3.yaml", ["session.duration_s=6"])
    vehicle, standin, core, send = make_pair(m, 1)
    acks = send(0, core.startup_messages())
    assert len(acks) == 6
    frame = m.frame_us
    sent_per_frame, kinds = [], []
    for k in range(600):
        t_us = k * frame
        if t_us == 2_000_000:
            assert standin.set_mode(PlaneMode.FBWA, t_us)
        if t_us == 4_000_000:
            assert standin.set_mode(PlaneMode.GUIDED, t_us)
        for msg in standin.telemetry(t_us):
            core.on_autopilot(msg)
        step = core.poll([])
        assert step is not None
        sent_per_frame.append((t_us, len(step.to_autopilot), step.state))
        kinds += [o.message.kind for o in step.to_neighbours]
        send(t_us, step.to_autopilot)
        vehicle.advance(frame)
    # the HEARTBEAT (1 Hz) tells the companion of the change at the next whole second at most
    off = [t for t, n, s in sent_per_frame if n == 0]
    assert off and min(off) >= 2_000_000 and max(off) < 5_000_000
    assert all(s is EngageState.DISENGAGED for t, n, s in sent_per_frame if n == 0)
    assert all(n >= 1 for t, n, s in sent_per_frame if t < 2_000_000 or t >= 5_000_000)
    assert sum(1 for k in kinds if k & MessageKind.LEAVING) == 2  # to each of 2 neighbours
    assert sum(1 for k in kinds if k & MessageKind.REJOIN) == 2
    assert core.counters.acks[(cpfmav.MAV_CMD_SET_MESSAGE_INTERVAL, 0)] == 6


def test_commands_lapse_to_loiter_after_three_seconds():
    """No roll command for 3 s: the stand-in loiters on its own (the demand's source changes)."""
    m = load_mission("mission_configs/paper_fig3.yaml")
    vehicle, standin, core, send = make_pair(m, 1)
    send(0, core.startup_messages())
    frame = m.frame_us
    for k in range(400):
        t_us = k * frame
        for msg in standin.telemetry(t_us):
            core.on_autopilot(msg)
        step = core.poll([])
        if k < 100:
            send(t_us, step.to_autopilot)  # commands stop after 1 s
        else:
            send(t_us, [])
        vehicle.advance(frame)
    assert standin.endpoint.demand.source.value == "loiter"
    assert math.isfinite(standin.last_command.roll_rad)


def test_a_standin_boot_clock_and_gps_time():
    """aircraft[].standin.boot_s shifts every time_boot_ms of the stand-in's telemetry, and
    session.standin_unix_time_s makes its SYSTEM_TIME report UNIX(t) = U0 + t (one
    simulated UNIX clock for every aircraft); nothing else in the telemetry changes."""
    u0 = 1_750_000_000
    plain = load_mission("mission_configs/paper_fig3.yaml")
    timed = load_mission("mission_configs/paper_fig3.yaml", [
        "aircraft[0].standin.boot_s=6.5", f"session.standin_unix_time_s={u0}"])
    frame = plain.frame_us
    runs = []
    for m in (plain, timed):
        vehicle = make_unicycle_team(m)[1]
        standin = build_standin(m, 1, vehicle)
        assert standin.autopilot_us(0) == (6_500_000 if m is timed else 0)
        msgs = []
        for k in range(201):
            msgs.append(standin.telemetry(k * frame))
            standin.command(k * frame, [])
            vehicle.advance(frame)
        runs.append(msgs)
    for k, (a, b) in enumerate(zip(*runs)):
        assert [m.get_type() for m in a] == [m.get_type() for m in b]
        for x, y in zip(a, b):
            dx, dy = x.to_dict(), y.to_dict()
            if "time_boot_ms" in dx:
                assert dy["time_boot_ms"] == dx["time_boot_ms"] + 6500
                dx.pop("time_boot_ms"), dy.pop("time_boot_ms")
            if x.get_type() == "SYSTEM_TIME":
                assert dx.pop("time_unix_usec") == 0  # no GPS time by default
                assert dy.pop("time_unix_usec") == u0 * 1_000_000 + k * frame
            assert dx == dy
    assert any(m.get_type() == "SYSTEM_TIME" for ms in runs[1] for m in ms)
