"""A speed command stands only once the autopilot has accepted it: GUIDED_CHANGE_SPEED refused
(COMMAND_ACK not ACCEPTED) or left unanswered is sent again after SPEED_RETRY_MS of the
autopilot's clock, and counted. The companion core (sans-IO) against the ArduPlane-like
stand-in, frame by frame through MAVLink bytes; no sockets, no ArduPlane."""

from __future__ import annotations

import dataclasses

import pytest
from link_fakes import CoreRig

from cpf_guidance.companion.core import ONBOARD_COMPONENT_ID, SPEED_RETRY_MS, EngageState
from cpf_guidance.mission import load_mission
from cpf_guidance.wire import cpfmav

DEFAULT = "mission_configs/default.yaml"
#: a coarse airspeed step (the guidance asks for 15-20 m/s over these seconds: always 20), so
#: that every GUIDED_CHANGE_SPEED after the first is a retry
STEP_MPS = 20.0


class Rig(CoreRig):
    """Aircraft 1 of the default mission; ``verdict`` sees each COMMAND_ACK of
    GUIDED_CHANGE_SPEED on its way to the core and passes it on (returns it) or loses it
    (returns None)."""

    def __init__(self, verdict=lambda ack: ack) -> None:
        self.verdict = verdict
        self.acks: list[int] = []  # results of the speed acks the stand-in sent
        super().__init__(load_mission(DEFAULT, ["session.duration_s=30"]),
                         airspeed_step_mps=STEP_MPS)

    def reply(self, msg):
        if msg.get_type() == "COMMAND_ACK" and msg.command == cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED:
            self.acks.append(int(msg.result))
            return self.verdict(msg)
        return msg

    def speeds(self) -> list[float]:
        """One frame; the airspeeds it sent (GUIDED_CHANGE_SPEED)."""
        step = self.frame()
        assert step.state is EngageState.ENGAGED
        return [float(x.param2) for x in step.to_autopilot if x.get_type() == "COMMAND_INT"
                and x.command == cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED]

    def fly(self, frames: int) -> dict[int, float]:
        """``frames`` frames; {frame number: airspeed sent} of the frames that sent one."""
        sent = {}
        for _ in range(frames):
            k = self.k
            for v in self.speeds():
                sent[k] = v
        return sent


def _retry_frames(m) -> int:
    return round(SPEED_RETRY_MS * 1000 / m.frame_us)


def test_accepted_speed_commands_are_not_repeated():
    r = Rig()
    sent = r.fly(100)
    assert list(sent) == [0] and r.acks == [0]  # one value, accepted once: nothing more
    c = r.core.counters
    assert (c.speed_commands, c.speed_refused, c.speed_unanswered) == (1, 0, 0)


def test_a_refused_speed_command_is_sent_again_each_retry_period_until_accepted():
    """An autopilot whose AIRSPEED_MAX is below the command refuses it (FAILED): the core sends
    it again once a period of the autopilot's clock has passed, no more often, counting each
    refusal; once the autopilot takes it (AIRSPEED_MAX raised) it stands and is not repeated."""
    r = Rig()
    p = r.standin.endpoint.params
    r.standin.endpoint.params = dataclasses.replace(p, airspeed_min_mps=5.0,
                                                    airspeed_cruise_mps=10.0,
                                                    airspeed_max_mps=15.0)
    n = _retry_frames(r.m)
    sent = r.fly(3 * n + 1)
    assert list(sent) == [0, n, 2 * n, 3 * n]  # at engagement, then once a period
    assert len(set(sent.values())) == 1 and list(sent.values())[0] > 15.0
    assert r.acks == [cpfmav.MAV_RESULT_FAILED] * 4
    assert r.core.counters.speed_refused == 4 and r.core.counters.speed_unanswered == 0
    asked = sent[0] * r.core.eas2tas  # the command (EAS) as true airspeed
    assert r.standin.last_command.airspeed_mps != pytest.approx(asked, rel=1e-4)  # cruise
    r.standin.endpoint.params = p  # the autopilot takes the command now
    more = r.fly(3 * n)
    assert list(more) == [4 * n] and r.acks[-1] == cpfmav.MAV_RESULT_ACCEPTED
    assert r.standin.last_command.airspeed_mps == pytest.approx(asked, rel=1e-4)
    c = r.core.counters
    assert (c.speed_commands, c.speed_refused, c.speed_unanswered) == (5, 4, 0)


def test_an_unanswered_speed_command_is_sent_again():
    """The first answer is lost: the command is sent again a period later (counted as
    unanswered, not refused); its answer, ACCEPTED, ends the retries."""
    lost = []

    def lose_first(ack):
        if not lost:
            lost.append(ack)
            return None
        return ack
    r = Rig(lose_first)
    n = _retry_frames(r.m)
    sent = r.fly(4 * n)
    assert list(sent) == [0, n] and r.acks == [0, 0]
    c = r.core.counters
    assert (c.speed_commands, c.speed_refused, c.speed_unanswered) == (2, 0, 1)


def test_a_late_refusal_of_an_older_command_does_not_cancel_a_newer_one():
    """Two sends in flight answer in order: the second's ACCEPTED is what stands."""
    r = Rig()
    core = r.core
    ack = lambda res: cpfmav.MAVLink_command_ack_message(  # noqa: E731
        cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED, res, 0, 0, 1, ONBOARD_COMPONENT_ID)
    core._speed.sent(0, again=False)
    core._speed.sent(50, again=False)
    core.on_autopilot(ack(cpfmav.MAV_RESULT_DENIED))
    assert core.counters.speed_refused == 1 and core._speed.retry_due(10_000)
    core.on_autopilot(ack(cpfmav.MAV_RESULT_IN_PROGRESS))  # not an answer yet
    assert core._speed.retry_due(10_000)
    core.on_autopilot(ack(cpfmav.MAV_RESULT_ACCEPTED))
    assert not core._speed.retry_due(10_000)
    core.on_autopilot(ack(cpfmav.MAV_RESULT_DENIED))  # a duplicate: no send outstanding
    assert core.counters.speed_refused == 1 and not core._speed.retry_due(10_000)
