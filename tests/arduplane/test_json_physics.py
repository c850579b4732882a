"""The JSBSim physics for ArduPilot's JSON backend, without ArduPlane (these run in CI).

The packet formats are ArduPilot's (libraries/SITL/SIM_JSON.{h,cpp}, Plane 4.6.2): the
reply is checked against a transcription of ArduPilot's own parser (``strstr`` on the key,
the value two characters after it), not only against a JSON parser; the process is a real
one, spoken to over UDP."""

from __future__ import annotations

import json
import math
import re
import socket
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given, strategies as st

from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, set_attitude_target_roll
from cpf_guidance.wire.lockstep import lockstep_ack, lockstep_sent
from cpf_guidance.mission import load_mission
from cpf_guidance.session.json_physics import (
    CompanionRelay,
    autopilot_armed,
    gpi_times_ms,
    json_mission,
    split_frames,
)
from cpf_guidance.vehicles.jsbsim_team import make_jsbsim_vehicle
from cpf_guidance.records import read_json
from cpf_guidance.vehicles.ardupilot_json import (
    SERVO_MAGIC_16,
    SERVO_MAGIC_32,
    SensorReply,
    ServoMap,
    ServoPacket,
    ServoReject,
    json_port,
    parse_servo_packet,
    sensor_json,
)
from cpf_guidance.vehicles.json_aircraft import ServoFlownAircraft

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "mission_configs" / "default.yaml"
G = 9.80665


def servo_bytes(pwm: list[int], magic: int = SERVO_MAGIC_16, rate: int = 200,
                count: int = 7) -> bytes:
    return struct.pack(f"<HHI{len(pwm)}H", magic, rate, count, *pwm)


# --------------------------------------------------------------------------- servo packets
def test_servo_packet_16_and_32_channels() -> None:
    pwm = [1500 + i for i in range(16)]
    p = parse_servo_packet(servo_bytes(pwm))
    assert p == ServoPacket(200, 7, tuple(pwm))
    assert len(servo_bytes(pwm)) == 40
    pwm32 = [1000 + 3 * i for i in range(32)]
    p = parse_servo_packet(servo_bytes(pwm32, SERVO_MAGIC_32, 400, 9))
    assert isinstance(p, ServoPacket) and p.pwm_us == tuple(pwm32) and p.frame_rate_hz == 400


@pytest.mark.parametrize("data, why", [
    (b"", ServoReject.SHORT),
    (b"\x1a\x48", ServoReject.SHORT),
    (servo_bytes([1500] * 16)[:39], ServoReject.SHORT),
    (servo_bytes([1500] * 16, magic=1234), ServoReject.BAD_MAGIC),
    (servo_bytes([1500] * 16) + b"\0", ServoReject.LENGTH),
    (servo_bytes([1500] * 32, SERVO_MAGIC_32)[:60], ServoReject.SHORT),
])
def test_servo_packet_rejects(data: bytes, why: ServoReject) -> None:
    assert parse_servo_packet(data) is why


@given(st.binary(max_size=100))
def test_servo_packet_never_raises(data: bytes) -> None:
    p = parse_servo_packet(data)
    assert isinstance(p, (ServoPacket, ServoReject))
    if isinstance(p, ServoPacket):
        assert len(data) in (40, 72)


# --------------------------------------------------------------------------- servo mapping
def test_servo_map_signs_and_ranges() -> None:
    m = ServoMap()

    def s(ail=1500, ele=1500, thr=1000, rud=1500):
        return m.surfaces(ServoPacket(200, 0, (ail, ele, thr, rud) + (0,) * 12))

    assert s() == s(1500, 1500, 1000, 1500)
    c = s()
    assert (c.aileron_norm, c.elevator_norm, c.throttle_norm, c.rudder_norm) == (0, 0, 0, 0)
    hi = s(2000, 2000, 2000, 2000)
    # ArduPlane: more PWM rolls right, pitches up, yaws right; JSBSim: + aileron rolls
    # right, + elevator pitches down, + rudder yaws left
    assert (hi.aileron_norm, hi.elevator_norm, hi.throttle_norm, hi.rudder_norm) == \
        (1.0, -1.0, 1.0, -1.0)
    assert s(1750, 1250, 1500, 1600).aileron_norm == pytest.approx(0.5)
    assert s(1750, 1250, 1500, 1600).elevator_norm == pytest.approx(0.5)
    assert s(1750, 1250, 1500, 1600).throttle_norm == pytest.approx(0.5)
    assert s(1750, 1250, 1500, 1600).rudder_norm == pytest.approx(-0.2)
    lo = s(900, 2200, 800, 0)  # beyond the range: clipped; 0 µs (no output): centred
    assert (lo.aileron_norm, lo.elevator_norm, lo.throttle_norm, lo.rudder_norm) == \
        (-1.0, -1.0, 0.0, 0.0)


# --------------------------------------------------------------------------- the reply
def ardupilot_parse(text: str) -> dict[str, list[float]]:
    """SIM_JSON.cpp's parse_sensors, transcribed: for each key, ``strstr`` in its section
    (the whole text for top-level keys), the value two characters after the key's end,
    ``atof`` or ``sscanf("[%f, %f, %f]")``."""
    out = {}
    keys = [("", "timestamp", 1), ("imu", "gyro", 3), ("imu", "accel_body", 3),
            ("", "position", 3), ("", "attitude", 3), ("", "velocity", 3),
            ("", "airspeed", 1)]
    for section, key, n in keys:
        p = text.find(section) if section else 0
        assert p >= 0, section
        p += len(section) + 1
        k = text.find(key, p)
        assert k >= 0, key
        v = text[k + len(key) + 2:]
        if n == 1:
            out[key] = [float(re.match(r"[-+0-9.eE]+", v).group())]
        else:
            num = r"\s*([-+0-9.eE]+)\s*"
            m = re.match(r"\[" + r",".join([num] * n) + r"\]", v)
            assert m, (key, v[:40])
            out[key] = [float(x) for x in m.groups()]
    return out


def test_sensor_reply_reads_back_through_ardupilots_parser() -> None:
    r = SensorReply(12.345, (0.1, -0.2, 0.3), (0.5, -0.01, -9.79), (100.25, -40.5, -110.0),
                    (0.01, 0.02, -3.1), (19.5, -1.25, 0.5), 20.125)
    raw = sensor_json(r)
    assert raw.endswith(b"\n") and raw.count(b"\n") == 1
    text = raw.decode()
    assert json.loads(text)["imu"]["gyro"] == [0.1, -0.2, 0.3]
    assert ": " not in text  # ArduPilot reads the value two characters after the key
    got = ardupilot_parse(text)
    assert got == {"timestamp": [12.345], "gyro": [0.1, -0.2, 0.3],
                   "accel_body": [0.5, -0.01, -9.79], "position": [100.25, -40.5, -110.0],
                   "attitude": [0.01, 0.02, -3.1], "velocity": [19.5, -1.25, 0.5],
                   "airspeed": [20.125]}


def test_sensor_reply_refuses_non_finite() -> None:
    r = SensorReply(1.0, (0.0, 0.0, math.nan), (0.0, 0.0, -G), (0, 0, -100), (0, 0, 0),
                    (20, 0, 0), 20.0)
    with pytest.raises(ValueError, match="non-finite"):
        sensor_json(r)


# --------------------------------------------------------------------------- the aircraft
@pytest.fixture(scope="module")
def mission():
    return json_mission(load_mission(DEFAULT), 200.0)


def servo(ail=1500, ele=1500, thr=1000, rud=1500) -> ServoPacket:
    return ServoPacket(200, 0, (ail, ele, thr, rud) + (1500,) * 12)


def test_held_aircraft_reports_trimmed_level_flight(mission) -> None:
    """Held, ArduPlane's outputs are ignored and the reply is that of trimmed straight
    and level flight: specific force (g sin θ, 0, −g cos θ), rates ~0, the start's speed."""
    ac = ServoFlownAircraft(make_jsbsim_vehicle(mission, 2), 5000)
    for _ in range(400):  # 2 s, with full aileron that must be ignored
        ac.step(servo(ail=2000, thr=1000))
    r = ac.reply()
    assert r.timestamp_s == pytest.approx(2.0)
    roll, pitch, _ = r.attitude_rad
    assert abs(roll) < math.radians(0.5)
    fx, fy, fz = r.accel_body_mps2
    assert fx == pytest.approx(G * math.sin(pitch), abs=0.05)
    assert abs(fy) < 0.05 and fz == pytest.approx(-G * math.cos(pitch), abs=0.05)
    assert max(abs(x) for x in r.gyro_rad_s) < 0.01
    assert math.hypot(*r.velocity_ned_mps[:2]) == pytest.approx(r.airspeed_tas_mps, abs=0.05)
    st_ = ac.vehicle.state
    assert r.position_ned_m == (st_.north_m, st_.east_m, -st_.alt_m)


def test_released_aircraft_follows_the_servos(mission) -> None:
    """Released: ArduPlane's outputs are JSBSim's commands. Right aileron (more PWM) rolls
    right, up elevator (more PWM) pitches up, no throttle slows down."""
    def fly(**pwm) -> ServoFlownAircraft:
        ac = ServoFlownAircraft(make_jsbsim_vehicle(mission, 2), 5000)
        ac.step(servo())
        ac.release()
        for _ in range(100):  # 0.5 s
            ac.step(servo(**pwm))
        return ac

    trim = fly(thr=1630)
    right = fly(ail=1600, thr=1630)
    up = fly(ele=1600, thr=1630)
    idle = fly(thr=1000)
    assert right.released_t_us == 5000
    assert right.reply().attitude_rad[0] > trim.reply().attitude_rad[0] + math.radians(3)
    assert up.reply().attitude_rad[1] > trim.reply().attitude_rad[1] + math.radians(1)
    assert idle.reply().airspeed_tas_mps < trim.reply().airspeed_tas_mps - 0.2
    assert trim.last_surfaces is not None and trim.last_surfaces.throttle_norm == \
        pytest.approx(0.63)


# --------------------------------------------------------------------------- the relay
def frames(*msgs, system: int = 1, component: int = 1) -> bytes:
    codec = LinkCodec(system, component)
    return b"".join(codec.encode(m) for m in msgs)


def gpi(t_ms: int):
    return cpfmav.MAVLink_global_position_int_message(t_ms, 473977420, 85455940, 588000,
                                                      100000, 1900, 0, 0, 9000)


def heartbeat(armed: bool):
    base = cpfmav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        cpfmav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return cpfmav.MAVLink_heartbeat_message(cpfmav.MAV_TYPE_FIXED_WING,
                                            cpfmav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 15, 4, 3)


def test_frames_split_and_read() -> None:
    data = frames(gpi(1234), heartbeat(True), gpi(0), gpi(99999))
    parts = split_frames(b"xx" + data + b"\xfd\x10")
    assert b"".join(p for _, p in parts) == b"xx" + data + b"\xfd\x10"
    assert [mid for mid, _ in parts] == [None, 33, 0, 33, 33, None]
    assert gpi_times_ms(data) == [1234, 0, 99999]  # 0: MAVLink 2 cut its zero bytes
    assert autopilot_armed(frames(heartbeat(False), heartbeat(True))) is True
    assert autopilot_armed(frames(heartbeat(True), heartbeat(False))) is False
    assert autopilot_armed(frames(heartbeat(True), component=191)) is None  # not the autopilot
    assert autopilot_armed(frames(gpi(5))) is None


@given(st.binary(max_size=300))
def test_frames_never_raise(data: bytes) -> None:
    parts = split_frames(data)
    assert b"".join(p for _, p in parts) == data
    gpi_times_ms(data)
    autopilot_armed(data)


def test_relay_strips_acks_and_holds_until_acknowledged() -> None:
    """The relay passes ArduPlane's datagrams to the companion unchanged and the
    companion's to ArduPlane without its lockstep messages (those before the gate opens
    at the gate); once the companion has acknowledged a frame, each GLOBAL_POSITION_INT it
    is handed is owed an ack."""
    companion = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    companion.bind(("127.0.0.1", 0))
    companion.settimeout(5.0)
    autopilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    autopilot.bind(("127.0.0.1", 0))
    autopilot.settimeout(5.0)
    relay = CompanionRelay(1, "127.0.0.1", companion.getsockname()[1], lockstep=True)
    try:
        tele = frames(heartbeat(True), gpi(1000))
        assert relay.from_autopilot(tele, autopilot.getsockname(), 0.0) == [1000]
        assert companion.recv(65536) == tele
        assert relay.owed_us is None and relay.armed  # not in lockstep yet: owes nothing
        roll = set_attitude_target_roll(0.1, 1000, 1)
        start = lockstep_ack(0, 1, start=True)
        relay.from_companion(frames(roll, start, system=1, component=191))
        assert relay.started and not relay.in_lockstep  # START is no frame
        assert relay.held == [frames(roll, system=1, component=191)]  # until the gate
        relay.open()
        assert autopilot.recv(65536) == frames(roll, system=1, component=191)
        assert relay.held is None and relay.counts["held_at_gate"] == 1
        relay.from_companion(frames(roll, lockstep_sent(1, 2, 3, 1),
                                    lockstep_ack(1_000_000, 1), system=1, component=191))
        assert autopilot.recv(65536) == frames(roll, system=1, component=191)
        assert relay.in_lockstep and relay.owed_us is None
        relay.from_autopilot(frames(gpi(1050)), autopilot.getsockname(), 1.0)
        assert relay.owed_us == 1_050_000 and relay.owed_since == 1.0
        relay.from_companion(frames(lockstep_ack(1_000_000, 1), system=1, component=191))
        assert relay.owed_us == 1_050_000  # an older frame's ack
        relay.from_companion(frames(lockstep_ack(1_050_000, 1), system=1, component=191))
        assert relay.owed_us is None
        relay.from_autopilot(frames(gpi(1050)), autopilot.getsockname(), 1.5)
        assert relay.owed_us is None  # the same frame again: acknowledged already
        assert relay.counts["acks"] == 4
        relay.from_autopilot(frames(gpi(1100)), autopilot.getsockname(), 2.0)
        relay.give_up()
        assert relay.owed_us is None and not relay.in_lockstep
        assert relay.counts["ack_timeouts"] == 1
    finally:
        relay.close()
        companion.close()
        autopilot.close()


# --------------------------------------------------------------------------- the process
def _free_instance() -> int:
    for n in range(40, 100):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", json_port(n)))
            except OSError:
                continue
        return n
    raise RuntimeError("no free JSON port")


def test_physics_process_answers_servo_packets_and_survives_garbage(tmp_path) -> None:
    """The process answers each servo packet with one JSON line at the next physics time,
    counts and ignores datagrams that are no servo packet, and writes its result when
    stopped (SIGTERM)."""
    n = _free_instance()
    logs = tmp_path / "logs"
    logs.mkdir()
    mpath = tmp_path / "one.yaml"
    m = yaml.safe_load(DEFAULT.read_text())
    m["aircraft"] = m["aircraft"][:1]
    m["coordination"]["topology"]["edges"] = []
    mpath.write_text(yaml.safe_dump(m, sort_keys=False))
    proc = subprocess.Popen([sys.executable, "-m", "cpf_guidance.session.json_physics",
                             str(mpath), "--aircraft", f"1:{n}", "--log-dir", str(logs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.bind(("127.0.0.1", 0))
    ap.settimeout(60.0)
    try:
        ready = json.loads(proc.stdout.readline())["ready"]
        assert ready["servo_ports"] == {"1": json_port(n)} and ready["dt_us"] == 5000
        dest = ("127.0.0.1", json_port(n))
        for junk in (b"", b"\x1a\x48\x00", servo_bytes([1500] * 16)[:30],
                     servo_bytes([1500] * 16, magic=7), servo_bytes([1500] * 16) + b"\0"):
            ap.sendto(junk, dest)
        replies = []
        for k in range(3):
            ap.sendto(servo_bytes([1500, 1500, 1000, 1500] + [0] * 12, count=k), dest)
            replies.append(ap.recv(65536))
        got = [json.loads(r) for r in replies]
        assert [g["timestamp"] for g in got] == pytest.approx([0.005, 0.010, 0.015])
        assert all(r.endswith(b"\n") for r in replies)
        assert got[0]["position"][2] == pytest.approx(-100.0, abs=0.1)  # 100 m up, NED
    finally:
        proc.terminate()
        proc.wait(60)
        ap.close()
    assert proc.returncode == 0, proc.stderr.read()
    res = read_json(logs / "physics.json")
    a = res["aircraft"]["1"]
    assert a["packets"] == 3
    assert a["rejects"] == {"short": 3, "bad_magic": 1, "length": 1}
    assert a["released_t_us"] is None  # no relay, no HEARTBEAT: held all along
    assert res["t_us"] == 15000
