"""The stand-in's dispatch tables: what has a handler is answered by it, the rest UNSUPPORTED."""

import pytest
from link_fakes import HOME, FakePlane

from cpf_guidance.standin.commands import COMMAND_HANDLERS, MESSAGE_HANDLERS, MavResult
from cpf_guidance.standin.endpoint import ArduPlaneEndpoint, Home, PlaneParams
from cpf_guidance.wire import cpfmav

COMPANION = 191


def _endpoint() -> tuple[ArduPlaneEndpoint, FakePlane]:
    plane = FakePlane(north_m=0.0, east_m=0.0, yaw_rad=0.0)
    p = PlaneParams(system_id=1, companion_system_ids=frozenset({COMPANION}), home=Home(*HOME),
                    airspeed_min_mps=14.0, airspeed_max_mps=28.0, airspeed_cruise_mps=20.0)
    return ArduPlaneEndpoint(p, plane.state()), plane


def _command(command: int, *params: float) -> cpfmav.MAVLink_command_long_message:
    m = cpfmav.MAVLink_command_long_message(1, 1, command, 0, *(list(params) + [0.0] * 7)[:7])
    m._header = cpfmav.MAVLink_header(m.id, srcSystem=COMPANION, srcComponent=191)
    return m


def _ack(ep: ArduPlaneEndpoint, plane: FakePlane, msg) -> MavResult:
    out = ep.step(plane.state().t_us, plane.state(), [msg]).messages
    acks = [m for m in out if m.get_msgId() == cpfmav.MAVLINK_MSG_ID_COMMAND_ACK]
    assert len(acks) == 1 and acks[0].command == msg.command
    return MavResult(acks[0].result)


@pytest.mark.parametrize("command", sorted(COMMAND_HANDLERS))
def test_a_command_with_a_handler_is_not_answered_unsupported(command):
    # arguments a handler accepts for every command in the table: GUIDED, airspeed type 0 at
    # 20 m/s, a message id that streams, arm
    args = {cpfmav.MAV_CMD_DO_SET_MODE: (cpfmav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15),
            cpfmav.MAV_CMD_GUIDED_CHANGE_ALTITUDE: (0, 0, 0, 0, 0, 0, 150.0),
            cpfmav.MAV_CMD_DO_REPOSITION: (0, 0, 0, 0, HOME[0], HOME[1], 100.0),
            cpfmav.MAV_CMD_SET_MESSAGE_INTERVAL: (cpfmav.MAVLINK_MSG_ID_ATTITUDE, 100_000),
            cpfmav.MAV_CMD_GET_MESSAGE_INTERVAL: (cpfmav.MAVLINK_MSG_ID_ATTITUDE,),
            cpfmav.MAV_CMD_REQUEST_MESSAGE: (cpfmav.MAVLINK_MSG_ID_ATTITUDE,),
            cpfmav.MAV_CMD_COMPONENT_ARM_DISARM: (1.0,)}.get(command, (0, 20.0))
    ep, plane = _endpoint()
    assert _ack(ep, plane, _command(command, *args)) is MavResult.ACCEPTED


@pytest.mark.parametrize("command", [cpfmav.MAV_CMD_GUIDED_CHANGE_HEADING,
                                     cpfmav.MAV_CMD_DO_SET_HOME, cpfmav.MAV_CMD_NAV_TAKEOFF,
                                     cpfmav.MAV_CMD_DO_FLIGHTTERMINATION, 65535])
def test_a_command_without_a_handler_is_unsupported(command):
    assert command not in COMMAND_HANDLERS
    ep, plane = _endpoint()
    assert _ack(ep, plane, _command(command)) is MavResult.UNSUPPORTED
    assert ep.counters.commands[(command, MavResult.UNSUPPORTED)] == 1


def test_a_message_without_a_handler_is_counted_and_not_answered():
    assert cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME not in MESSAGE_HANDLERS
    ep, plane = _endpoint()
    m = cpfmav.MAVLink_system_time_message(0, 0)
    m._header = cpfmav.MAVLink_header(m.id, srcSystem=COMPANION, srcComponent=191)
    t = plane.state().t_us + 1  # nothing due yet: the defaults were sent at t0
    ep.step(plane.state().t_us, plane.state())
    assert ep.step(t, plane.state(), [m]).messages == ()
    assert ep.counters.unhandled["SYSTEM_TIME"] == 1
