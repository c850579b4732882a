"""ArduPlaneEndpoint against a fake vehicle: streams, commands, GUIDED rules, lapse, loiter."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from link_fakes import HOME, FakePlane

from cpf_guidance.wire import cpfmav
from cpf_guidance.standin.endpoint import (
    ArduPlaneEndpoint,
    DemandSource,
    Home,
    LapseLoiter,
    MavResult,
    PlaneMode,
    PlaneParams,
    base_mode,
    loiter_roll_rad,
)
from cpf_guidance.wire.codec import (
    LinkCodec,
    guided_change_altitude,
    guided_change_speed,
    set_attitude_target_roll,
    set_message_interval,
    set_mode,
)
from cpf_guidance.core.geodesy import tangent_plane

SYS, COMP = 1, 1
COMPANION = 191
DT = 20_000  # 50 Hz frames


def params(**kw) -> PlaneParams:
    base = dict(
        system_id=SYS,
        companion_system_ids=frozenset({COMPANION}),
        home=Home(*HOME),
        airspeed_min_mps=14.0,
        airspeed_max_mps=28.0,
        airspeed_cruise_mps=20.0,
        roll_limit_rad=math.radians(40.0),
        loiter_radius_m=150.0,
    )
    base.update(kw)
    return PlaneParams(**base)


class Rig:
    """Companion codec → bytes → autopilot codec → endpoint → fake plane, in lockstep."""

    def __init__(self, **kw):
        self.plane = FakePlane(north_m=300.0, east_m=-200.0, yaw_rad=0.5)
        self.ep = ArduPlaneEndpoint(params(**kw), self.plane.state())
        self.companion = LinkCodec(COMPANION, 191)
        self.autopilot = LinkCodec(SYS, COMP)
        self.inbox: list[bytes] = []
        self.wire: list[bytes] = []  # everything the autopilot sent, as bytes

    def send(self, *msgs):
        for m in msgs:
            self.inbox.append(self.companion.encode(m))

    def step(self):
        inbound = [m for d in self.inbox for m in self.autopilot.decode_datagram(d).messages]
        self.inbox.clear()
        out = self.ep.step(self.plane.t_us, self.plane.state(), inbound)
        self.wire.extend(self.autopilot.encode(m) for m in out.messages)
        self.plane.fly(out.demand, DT)
        return out

    def run(self, seconds: float):
        msgs = []
        for _ in range(round(seconds * 1e6 / DT)):
            msgs.extend(self.step().messages)
        return msgs

    def command(self, msg):
        """Send one command, step once, return (ACK, other replies)."""
        self.send(msg)
        out = self.step().messages
        acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, out
        return acks[0], [m for m in out if m.get_type() != "COMMAND_ACK"]


def types(msgs):
    return [m.get_type() for m in msgs]


def command_long(cmd, *p, target=SYS):
    p = list(p) + [0.0] * (7 - len(p))
    return cpfmav.MAVLink_command_long_message(target, COMP, cmd, 0, *p)


# -- identity and streams ----------------------------------------------------------------------
def test_heartbeat_looks_like_arduplane_in_guided():
    rig = Rig()
    hb = next(m for m in rig.step().messages if m.get_type() == "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.base_mode, hb.system_status) == (
        cpfmav.MAV_TYPE_FIXED_WING,
        cpfmav.MAV_AUTOPILOT_ARDUPILOTMEGA,
        15,
        217,
        cpfmav.MAV_STATE_ACTIVE,
    )
    assert base_mode(PlaneMode.MANUAL, armed=False, stick_mixing=False) == 1 | 64
    assert base_mode(PlaneMode.FBWA, armed=True) == 1 | 16 | 64 | 128


def test_default_streams_and_rates():
    rig = Rig()
    counts = {
        t: types(rig.run(2.0)).count(t)
        for t in (
            "HEARTBEAT",
            "GLOBAL_POSITION_INT",
            "ATTITUDE",
            "VFR_HUD",
            "LOCAL_POSITION_NED",
            "SYSTEM_TIME",
            "WIND",
        )
    }
    assert counts == {
        "HEARTBEAT": 2,
        "GLOBAL_POSITION_INT": 8,
        "ATTITUDE": 8,
        "VFR_HUD": 8,
        "LOCAL_POSITION_NED": 8,
        "SYSTEM_TIME": 2,
        "WIND": 2,
    }


def test_set_message_interval_like_arduplane():
    rig = Rig()
    gpi = cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    ack, _ = rig.command(set_message_interval(gpi, 20_000, SYS))
    assert (ack.command, ack.result) == (cpfmav.MAV_CMD_SET_MESSAGE_INTERVAL, MavResult.ACCEPTED)
    assert (ack.target_system, ack.target_component) == (COMPANION, 191)
    assert types(rig.run(1.0)).count("GLOBAL_POSITION_INT") == 50
    rig.command(set_message_interval(gpi, -1, SYS))
    assert "GLOBAL_POSITION_INT" not in types(rig.run(1.0))
    rig.command(set_message_interval(gpi, 0, SYS))  # back to the default
    assert rig.ep.interval_us(gpi) == 250_000
    rig.command(set_message_interval(gpi, 1500, SYS))  # whole ms, as ArduPilot
    assert rig.ep.interval_us(gpi) == 1000
    assert rig.ep.next_telemetry_due_us() == rig.plane.t_us - DT + 1000  # 1 ms after the step
    ack, _ = rig.command(set_message_interval(cpfmav.MAVLINK_MSG_ID_RAW_IMU, 20_000, SYS))
    assert ack.result == MavResult.FAILED


def test_get_and_request_message():
    rig = Rig()
    ack, other = rig.command(
        command_long(cpfmav.MAV_CMD_GET_MESSAGE_INTERVAL, float(cpfmav.MAVLINK_MSG_ID_ATTITUDE))
    )
    (mi,) = [m for m in other if m.get_type() == "MESSAGE_INTERVAL"]
    assert ack.result == MavResult.ACCEPTED and (mi.message_id, mi.interval_us) == (30, 250_000)
    rig.run(0.1)  # off the stream's schedule
    rig.send(command_long(cpfmav.MAV_CMD_REQUEST_MESSAGE, float(cpfmav.MAVLINK_MSG_ID_WIND)))
    out = rig.step().messages
    assert types(out)[:2] == ["COMMAND_ACK", "WIND"]


# -- GUIDED roll ----------------------------------------------------------------------------
def test_roll_only_attitude_target_leaves_altitude_and_airspeed():
    rig = Rig()
    before = rig.step().demand
    rig.send(set_attitude_target_roll(math.radians(25.0), 0, SYS))
    d = rig.step().demand
    assert d.source == DemandSource.COMPANION and d.loiter is None
    assert math.degrees(d.roll_rad) == pytest.approx(25.0, abs=0.01)  # integer centidegrees
    assert (d.airspeed_mps, d.altitude_msl_m) == (before.airspeed_mps, before.altitude_msl_m)
    assert d.pitch_rad is None and d.throttle_frac is None
    rig.send(set_attitude_target_roll(math.radians(-70.0), 0, SYS))
    assert rig.step().demand.roll_rad == pytest.approx(math.radians(-40.0))  # roll limit


def test_type_mask_semantics():
    rig = Rig()
    q = [math.cos(0.1), math.sin(0.1), 0.0, 0.0]
    all_angles = cpfmav.MAVLink_set_attitude_target_message(
        0, SYS, COMP, 0b01111110, q, 0, 0, 0, 0.7
    )
    rig.send(all_angles)
    d = rig.step().demand
    assert d.roll_rad == pytest.approx(0.2, abs=2e-4)  # whole centidegrees, truncated
    assert d.pitch_rad == pytest.approx(0.0)
    assert d.throttle_frac is None  # bit 6 set: thrust ignored
    thrust = cpfmav.MAVLink_set_attitude_target_message(0, SYS, COMP, 0b10000110, q, 0, 0, 0, 0.7)
    rig.send(thrust)
    assert rig.step().demand.throttle_frac == pytest.approx(0.7)
    none = cpfmav.MAVLink_set_attitude_target_message(0, SYS, COMP, 0xFF, q, 0, 0, 0, 0.0)
    fresh = ArduPlaneEndpoint(params(), rig.plane.state())
    assert (
        fresh.step(rig.plane.t_us, rig.plane.state(), [none]).demand.source == DemandSource.LOITER
    )


def test_roll_lapses_after_three_seconds_to_the_guided_point():
    rig = Rig()
    start = rig.plane.state()
    rig.run(1.0)  # fly away from where GUIDED was entered
    rig.send(set_attitude_target_roll(0.3, 0, SYS))
    for _ in range(3_000_000 // DT):  # steps at t_cmd + 0 .. 2.98 s
        assert rig.step().demand.source == DemandSource.COMPANION
    d = rig.step().demand  # exactly 3 s after the command
    assert d.source == DemandSource.LOITER
    assert (d.loiter.lat_deg, d.loiter.lon_deg, d.loiter.radius_m, d.loiter.clockwise) == (
        start.lat_deg,
        start.lon_deg,
        150.0,
        True,
    )
    assert d.altitude_msl_m == start.alt_msl_m


def test_lapse_variant_loiters_where_the_aircraft_is():
    rig = Rig(lapse_loiter=LapseLoiter.CURRENT_POSITION)
    rig.send(set_attitude_target_roll(0.3, 0, SYS))
    rig.run(3.0)
    here = rig.plane.state()
    d = rig.step().demand
    assert d.source == DemandSource.LOITER
    assert (
        math.hypot(
            *tangent_plane(here.lat_deg, here.lon_deg).geodetic_to_local(
                d.loiter.lat_deg, d.loiter.lon_deg, 0.0)[:2]
        )
        < 1.0
    )


def test_fake_plane_captures_the_guided_loiter_circle():
    rig = Rig()
    rig.plane.north_m, rig.plane.east_m = 1500.0, 800.0  # far from the guided point
    rig.run(150.0)
    d = rig.ep.demand
    centre = tangent_plane(HOME[0], HOME[1]).geodetic_to_local(d.loiter.lat_deg, d.loiter.lon_deg,
                                                               0.0)
    dist = math.hypot(rig.plane.north_m - centre[0], rig.plane.east_m - centre[1])
    assert abs(dist - 150.0) < 5.0


@pytest.mark.parametrize("clockwise", [True, False])
@pytest.mark.parametrize("start", [(0.0, 20.0), (600.0, 0.0)])
def test_loiter_law_converges_from_inside_and_outside(clockwise, start):
    n, e = start
    yaw, v, roll, dt = 0.3, 20.0, 0.0, 0.02
    limit = math.radians(40.0)
    turn = []
    for k in range(int(120 / dt)):
        vn, ve = v * math.cos(yaw), v * math.sin(yaw)
        cmd = loiter_roll_rad(n, e, vn, ve, 150.0, clockwise, limit)
        roll += (cmd - roll) * dt / 0.5
        yaw += 9.80665 * math.tan(roll) / v * dt
        n, e = n + vn * dt, e + ve * dt
        if k * dt > 100:
            turn.append(roll)
    assert abs(math.hypot(n, e) - 150.0) < 3.0
    expected = math.atan(v * v / (9.80665 * 150.0))
    assert sum(turn) / len(turn) == pytest.approx(expected if clockwise else -expected, rel=0.05)


# -- speed and altitude ---------------------------------------------------------------------
def test_guided_change_speed():
    rig = Rig()
    ack, _ = rig.command(guided_change_speed(24.0, SYS))
    assert ack.result == MavResult.ACCEPTED and rig.ep.demand.airspeed_mps == 24.0
    assert rig.command(guided_change_speed(40.0, SYS))[0].result == MavResult.FAILED
    assert rig.ep.demand.airspeed_mps == 24.0
    bad_type = cpfmav.MAVLink_command_int_message(
        SYS, COMP, 0, cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 1.0, 20.0, 0, 0, 0, 0, 0
    )
    assert rig.command(bad_type)[0].result == MavResult.DENIED
    ack, _ = rig.command(guided_change_speed(20.0, SYS, accel_mps2=1.0))  # slewed from now
    assert rig.ep.demand.airspeed_mps == 24.0
    rig.run(1.0)
    assert rig.ep.demand.airspeed_mps == pytest.approx(23.0, abs=1e-9)
    rig.run(5.0)
    assert rig.ep.demand.airspeed_mps == 20.0
    # COMMAND_LONG is converted to COMMAND_INT and works too
    ack, _ = rig.command(command_long(cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED, 0.0, 16.0))
    assert ack.result == MavResult.ACCEPTED and rig.ep.demand.airspeed_mps == 16.0


def test_do_change_speed_sends_statustext():
    rig = Rig()
    ack, other = rig.command(command_long(cpfmav.MAV_CMD_DO_CHANGE_SPEED, 0.0, 15.7, -1.0))
    assert ack.result == MavResult.ACCEPTED
    assert [(m.get_type(), m.text) for m in other if m.get_type() == "STATUSTEXT"] == [
        ("STATUSTEXT", "Set airspeed 15 m/s")
    ]
    assert rig.ep.demand.airspeed_mps == 15.69  # float32 15.7 -> int32 cm, as ArduPlane
    ack, other = rig.command(command_long(cpfmav.MAV_CMD_DO_CHANGE_SPEED, 0.0, 99.0, -1.0))
    assert ack.result == MavResult.FAILED and "STATUSTEXT" not in types(other)
    rig.command(command_long(cpfmav.MAV_CMD_DO_CHANGE_SPEED, 0.0, -2.0, -1.0))
    assert rig.ep.demand.airspeed_mps == 20.0  # back to cruise


def test_guided_change_altitude():
    rig = Rig()
    ack, _ = rig.command(guided_change_altitude(150.0, SYS, climb_rate_mps=2.0))
    assert ack.result == MavResult.ACCEPTED
    d = rig.ep.demand
    assert (d.altitude_msl_m, d.climb_rate_mps) == (HOME[2] + 150.0, 2.0)
    amsl = guided_change_altitude(700.5, SYS, frame=cpfmav.MAV_FRAME_GLOBAL_INT)
    assert rig.command(amsl)[0].result == MavResult.ACCEPTED
    assert rig.ep.demand.altitude_msl_m == 700.5 and rig.ep.demand.climb_rate_mps is None
    assert rig.command(guided_change_altitude(0.0, SYS))[0].result == MavResult.DENIED
    terrain = guided_change_altitude(80.0, SYS, frame=cpfmav.MAV_FRAME_GLOBAL_TERRAIN_ALT)
    assert rig.command(terrain)[0].result == MavResult.DENIED


# -- modes ----------------------------------------------------------------------------------
def test_outside_guided_commands_are_refused_as_arduplane_does():
    rig = Rig()
    rig.send(set_attitude_target_roll(0.3, 0, SYS))
    rig.step()
    ack, _ = rig.command(set_mode(PlaneMode.LOITER, SYS))
    assert (ack.command, ack.result) == (cpfmav.MAVLINK_MSG_ID_SET_MODE, MavResult.ACCEPTED)
    assert rig.ep.mode == PlaneMode.LOITER
    assert rig.ep.demand.source == DemandSource.LOITER  # forced roll cleared by the mode change
    rig.send(set_attitude_target_roll(0.3, 0, SYS))
    assert "COMMAND_ACK" not in types(rig.step().messages)  # no reply, as ArduPlane
    assert rig.ep.counters.ignored_outside_guided == 1
    assert rig.ep.demand.source == DemandSource.LOITER
    assert rig.command(guided_change_speed(22.0, SYS))[0].result == MavResult.FAILED
    assert rig.command(guided_change_altitude(120.0, SYS))[0].result == MavResult.FAILED
    ack, other = rig.command(command_long(cpfmav.MAV_CMD_DO_CHANGE_SPEED, 0.0, 22.0, -1.0))
    assert ack.result == MavResult.FAILED and not other
    ack, _ = rig.command(command_long(cpfmav.MAV_CMD_DO_SET_MODE, 1.0, 15.0))
    assert ack.result == MavResult.ACCEPTED and rig.ep.mode == PlaneMode.GUIDED
    rig.send(set_attitude_target_roll(0.3, 0, SYS))
    assert rig.step().demand.source == DemandSource.COMPANION


def test_set_mode_results():
    rig = Rig()
    no_custom = cpfmav.MAVLink_set_mode_message(SYS, 0, 12)
    assert rig.command(no_custom)[0].result == MavResult.UNSUPPORTED
    assert rig.command(set_mode(PlaneMode.QHOVER, SYS))[0].result == MavResult.FAILED
    assert rig.command(set_mode(99, SYS))[0].result == MavResult.FAILED
    assert rig.command(set_mode(PlaneMode.FBWA, SYS))[0].result == MavResult.ACCEPTED
    assert rig.ep.demand.source == DemandSource.WINGS_LEVEL and rig.ep.demand.roll_rad == 0.0
    hb = [m for m in rig.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == PlaneMode.FBWA
    rig.command(set_mode(PlaneMode.RTL, SYS))
    d = rig.ep.demand
    assert (d.loiter.lat_deg, d.loiter.lon_deg, d.altitude_msl_m) == (
        HOME[0],
        HOME[1],
        HOME[2] + 100.0,
    )


def test_reentering_guided_keeps_targets_and_leaving_clears_them():
    rig = Rig()
    rig.command(guided_change_speed(25.0, SYS))
    rig.command(set_mode(PlaneMode.GUIDED, SYS))  # already GUIDED: nothing changes
    assert rig.ep.demand.airspeed_mps == 25.0
    rig.command(set_mode(PlaneMode.LOITER, SYS))
    rig.command(set_mode(PlaneMode.GUIDED, SYS))
    assert rig.ep.demand.airspeed_mps == 20.0  # Mode::enter cleared the guided airspeed


def test_scripted_pilot_mode_change():
    rig = Rig()
    rig.run(0.5)
    assert rig.ep.set_mode(PlaneMode.MANUAL)
    assert rig.step().demand.source == DemandSource.WINGS_LEVEL
    assert not rig.ep.set_mode(PlaneMode.QLAND)


def test_reposition_moves_the_guided_point():
    rig = Rig()
    lat, lon = 47.40, 8.55
    cmd = cpfmav.MAVLink_command_int_message(
        SYS,
        COMP,
        cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        cpfmav.MAV_CMD_DO_REPOSITION,
        0,
        0,
        -1.0,
        0.0,
        300.0,
        1.0,
        int(lat * 1e7),
        int(lon * 1e7),
        120.0,
    )
    assert rig.command(cmd)[0].result == MavResult.ACCEPTED
    d = rig.ep.demand
    assert d.loiter.lat_deg == pytest.approx(lat) and d.loiter.radius_m == 300.0
    assert not d.loiter.clockwise and d.altitude_msl_m == HOME[2] + 120.0


def test_arm_disarm():
    rig = Rig()
    assert (
        rig.command(command_long(cpfmav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0))[0].result
        == MavResult.FAILED
    )  # in flight
    assert (
        rig.command(command_long(cpfmav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0))[0].result
        == MavResult.ACCEPTED
    )
    assert not rig.ep.armed


# -- who is obeyed ---------------------------------------------------------------------------
def test_only_the_companion_is_obeyed():
    rig = Rig()
    gcs = LinkCodec(255, 190)
    rig.inbox.append(gcs.encode(set_attitude_target_roll(0.4, 0, SYS)))
    rig.inbox.append(gcs.encode(guided_change_speed(25.0, SYS)))
    out = rig.step()
    assert "COMMAND_ACK" not in types(out.messages) and out.demand.source == DemandSource.LOITER
    assert sum(rig.ep.counters.ignored_sender.values()) == 2
    rig.send(set_attitude_target_roll(0.4, 0, 7))  # addressed to another aircraft
    assert rig.step().demand.source == DemandSource.LOITER
    assert rig.ep.counters.not_for_us["SET_ATTITUDE_TARGET"] == 1
    rig.send(set_attitude_target_roll(0.4, 0, 0))  # broadcast
    assert rig.step().demand.source == DemandSource.COMPANION


def test_unknown_command_is_unsupported():
    rig = Rig()
    assert (
        rig.command(command_long(cpfmav.MAV_CMD_GUIDED_CHANGE_HEADING, 1.0, 90.0))[0].result
        == MavResult.UNSUPPORTED
    )
    assert rig.command(command_long(31337))[0].result == MavResult.UNSUPPORTED


@settings(max_examples=150, deadline=None)
@given(
    st.integers(0, 65535),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=7, max_size=7),
    st.integers(-(2**31), 2**31 - 1),
    st.integers(-(2**31), 2**31 - 1),
    st.integers(0, 255),
    st.booleans(),
)
def test_every_command_gets_exactly_one_ack(cmd, p, x, y, frame, as_int):
    rig = Rig()
    if as_int:
        msg = cpfmav.MAVLink_command_int_message(SYS, COMP, frame, cmd, 0, 0, *p[:4], x, y, p[6])
    else:
        msg = command_long(cmd, *p)
    ack, _ = rig.command(msg)  # asserts exactly one ACK, never raises
    assert ack.command == cmd and ack.result in set(MavResult)


# -- lockstep ------------------------------------------------------------------------------------
def scripted_run():
    rig = Rig()
    for k in range(400):  # 8 s
        if k % 5 == 0 and k < 250:
            rig.send(set_attitude_target_roll(0.3 * math.sin(k / 40), k * 20, SYS))
        if k == 10:
            rig.send(set_message_interval(cpfmav.MAVLINK_MSG_ID_ATTITUDE, 20_000, SYS))
        if k == 50:
            rig.send(guided_change_speed(23.0, SYS, accel_mps2=0.5))
        rig.step()
    return rig.wire, rig.plane


def test_lockstep_runs_are_identical():
    wire_a, plane_a = scripted_run()
    wire_b, plane_b = scripted_run()
    assert wire_a == wire_b
    assert (plane_a.north_m, plane_a.east_m, plane_a.yaw_rad) == (
        plane_b.north_m,
        plane_b.east_m,
        plane_b.yaw_rad,
    )


def test_time_must_not_go_backwards():
    rig = Rig()
    rig.run(0.1)
    with pytest.raises(ValueError):
        rig.ep.step(0, rig.plane.state())
