"""Well-formed but hostile: frames with a correct CRC and any field values, of every message
type of the dialect, fed where the network's messages go. Nothing raises.

The codec's own fuzz tests (test_link_fuzz.py) cover bytes that are not valid frames; here
every frame decodes, and what it says is arbitrary: NaN and infinite floats, absurd times,
modes, intervals, targets and sequence numbers, claimed to come from the companion (at the
stand-in), from the autopilot (at the companion core), or from a neighbour (at the agent).
"""

from __future__ import annotations

import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from cpf_guidance.core.agent import Agent
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, RejectReason, coord_from_mavlink, is_coordination
from cpf_guidance.companion.core import CompanionConfig, CompanionCore
from cpf_guidance.mission import build_agent_params, load_mission
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team
from cpf_guidance.standin.aircraft import build_standin

MISSION = load_mission("mission_configs/paper_fig3.yaml")
IDS = sorted(cpfmav.mavlink_map)
#: the messages something acts on: telemetry (companion), commands (stand-in), coordination
ACTED_ON = [cpfmav.MAVLINK_MSG_ID_HEARTBEAT, cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            cpfmav.MAVLINK_MSG_ID_ATTITUDE, cpfmav.MAVLINK_MSG_ID_VFR_HUD,
            cpfmav.MAVLINK_MSG_ID_WIND, cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            cpfmav.MAVLINK_MSG_ID_COMMAND_LONG, cpfmav.MAVLINK_MSG_ID_COMMAND_INT,
            cpfmav.MAVLINK_MSG_ID_COMMAND_ACK, cpfmav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
            cpfmav.MAVLINK_MSG_ID_SET_MODE, cpfmav.MAVLINK_MSG_ID_CPF_EVENT,
            cpfmav.MAVLINK_MSG_ID_CPF_QUERY, cpfmav.MAVLINK_MSG_ID_CPF_REPLY,
            cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_ACK, cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_TICK,
            cpfmav.MAVLINK_MSG_ID_CPF_COORD_SEQ, cpfmav.MAVLINK_MSG_ID_CPF_COORD_RESEND,
            cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_SENT]


def frame(msgid: int, payload: bytes, sysid: int, compid: int) -> bytes:
    cls = cpfmav.mavlink_map[msgid]
    payload = payload[: cls.unpacker.size].ljust(cls.unpacker.size, b"\0")
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, sysid, compid,
                      msgid & 0xFFFF, msgid >> 16)
    crc = cpfmav.x25crc(hdr[1:] + payload)
    crc.accumulate(struct.pack("B", cls.crc_extra))
    return hdr + payload + struct.pack("<H", crc.crc)


def floats_payload():
    """Payload bytes biased towards special floats (NaN, inf, huge) and extreme integers."""
    special = st.sampled_from([struct.pack("<f", x) for x in (float("nan"), float("inf"),
                                                              -float("inf"), 3e38, -1e-45)]
                              + [struct.pack("<d", float("nan"))[:4], b"\xff\xff\xff\xff",
                                 b"\0\0\0\0", b"\x7f\xff\xff\xff"])
    return st.lists(st.one_of(special, st.binary(min_size=4, max_size=4)), max_size=70).map(
        b"".join)


def via_link(msgs):
    """Messages as the stand-in receives them from the companion (through bytes)."""
    up, down = LinkCodec(1, 191), LinkCodec(1, 1)
    return [m for x in msgs for m in down.decode_datagram(up.encode(x)).messages]


def fresh():
    vehicles = make_unicycle_team(MISSION)
    standin = build_standin(MISSION, 1, vehicles[1])
    o = MISSION.origin
    core = CompanionCore(Agent(build_agent_params(MISSION, 1)),
                         CompanionConfig(1, MISSION.guidance.rate_hz, o.lat_deg, o.lon_deg,
                                         o.alt_m))
    for m in standin.command(0, via_link(core.startup_messages())):  # replies, telemetry
        core.on_autopilot(m)
    assert core.poll([]) is not None  # engaged, flying
    return standin, core


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.sampled_from(ACTED_ON), st.sampled_from(IDS)), floats_payload(), st.sampled_from([(1, 191), (1, 1), (2, 191)]))
def test_any_well_formed_message_anywhere_is_harmless(msgid, payload, src):
    standin, core = fresh()
    data = frame(msgid, payload, *src)
    msgs = LinkCodec(1, 191).decode_datagram(data).messages
    assert len(msgs) == 1  # a valid frame, whatever it says
    m = msgs[0]
    # at the stand-in, as if the companion had sent it
    standin.command(0, [m])
    for out in standin.telemetry(0):
        core.on_autopilot(out)
    # at the companion, as if the autopilot had sent it (then a frame of real telemetry)
    core.on_autopilot(m)
    inbox = []
    if is_coordination(m):
        c = coord_from_mavlink(m)
        if not isinstance(c, RejectReason):
            inbox.append(c)
    core.poll(inbox)
    standin.advance(MISSION.frame_us)
    for out in standin.telemetry(MISSION.frame_us):
        core.on_autopilot(out)
    step = core.poll(inbox)
    if step is not None:  # whatever was commanded crosses the link and the stand-in takes it
        standin.command(MISSION.frame_us, via_link(step.to_autopilot))


def test_telemetry_that_gives_a_non_finite_estimate_is_never_flown():
    """A NaN attitude or an infinite wind direction: no command that frame (counted); the
    agent would otherwise clip NaN to a full bank."""
    for bad in (cpfmav.MAVLink_attitude_message(20, float("nan"), 0, 0, 0, 0, 0),
                cpfmav.MAVLink_wind_message(float("inf"), 3.0, 0.0)):
        standin, core = fresh()
        standin.advance(MISSION.frame_us)
        for m in standin.telemetry(MISSION.frame_us):
            core.on_autopilot(m)
        core.on_autopilot(bad)
        step = core.poll([])
        assert step is not None and step.to_autopilot == () and step.status is None
        assert core.counters.invalid_telemetry == 1
