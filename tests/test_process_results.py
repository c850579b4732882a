"""The processes' results (vehicle.json, companion_<id>.json) as typed values: what a
process writes reads back equal, field for field, and a file that is not such a result is
named, with its first bad field, in one clear error (and in the session's ``missing``)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from cpf_guidance.companion.process import CompanionOptions, CompanionProcess
from cpf_guidance.core.coordination import EventRecord
from cpf_guidance.core.types import MessageKind
from cpf_guidance.mission import load_mission
from cpf_guidance.process_results import (
    AutopilotLinkResult,
    CompanionCounts,
    CompanionResult,
    CompanionStop,
    CoordinationLinkResult,
    ResultError,
    StandInLinkResult,
    StopCause,
    StreamCounts,
    VehicleResult,
    read_result,
)
from cpf_guidance.records import write_json
from cpf_guidance.results import AircraftTotals, RunOutcome
from cpf_guidance.session.runfolder import TeamLog
from cpf_guidance.session.sitl import (
    add_companion_result,
    assign_ports,
    build_team_log,
    companions_entry,
    late_coordination,
    network_totals,
)
from cpf_guidance.standin.process import VehicleOptions, VehicleProcess


def _standin(**kw) -> StandInLinkResult:
    base = dict(
        port=14550, mode="GUIDED", mirrors=(("127.0.0.1", 14551),), attitude_targets=512,
        ignored_outside_guided=3, commands={"176:0": 1, "511:0": 4},
        ignored_sender={"COMMAND_LONG": 2}, unhandled={"PARAM_SET": 1},
        from_others={"HEARTBEAT": 7}, start_retries=1, stale_acks=0, retransmissions=2,
        duplicate_answers=1, link_rejects={"bad_crc": 1}, rejects={"bad_crc": 1,
                                                                   "not_companion": 2},
        wrong_address=0, dropped_by_faults=5, ticks=20, killed_at_s=None, signed=True,
        kernel_drops=None, rcvbuf_bytes=425984)
    return StandInLinkResult(**{**base, **kw})


def _vehicle() -> VehicleResult:
    return VehicleResult(
        outcome=RunOutcome.STALL, reason="aircraft 2: stalled at t = 3.1 s", model="jsbsim",
        lockstep=True, frames=31, frames_planned=600, frame_us=100_000,
        loop_wall_s=0.1 + 0.2, loop_cpu_s=0.25, overruns=0,
        aircraft={1: _standin(), 2: _standin(port=14560, killed_at_s=2.5, kernel_drops=0)},
        phases_s={"send": 1e-3 / 3, "commands": 0.0}, test_drops={"telemetry:1": 2})


def _companion(**kw) -> CompanionResult:
    base = dict(
        aircraft=2, t_autopilot_us=7_300_000, final=True, status_seq=4, loop_cpu_s=0.75,
        stopped_by=CompanionStop(StopCause.SIGNAL, 15), state="engaged",
        totals=AircraftTotals(events=3, refreshes=1, messages_sent=9, messages_received=8,
                              messages_rejected=1, rejected_by_reason={"too_old": 1},
                              exchanges=2, roll_saturated_s=0.1, airspeed_saturated_s=0.0,
                              vr_saturated_s=1 / 3, dropped=[(1.5, 3, "out_of_bounds")]),
        extra={"autopilot_lost_s": [2.0], "autopilot_back_s": [4.25], "speed_commands": 70,
               "final_state": "engaged", "clock": {"mode": "boot", "waiting_frames": 0}},
        events=(EventRecord(0.0, MessageKind.EVENT, 1.0, 0.5, -2.0),
                EventRecord(2.1, MessageKind.REFRESH, math.pi, -0.25, 3.5)),
        companion=CompanionCounts(
            steps=70, roll_commands=70, speed_commands=70, altitude_commands=1,
            acks={"176:0": 1}, dropped_before_engage=0, clock_backwards=1,
            invalid_telemetry=0, ticks=5, waiting_clock=0, clock_held=0, answers_resent=0,
            frame_copies=0, held_frames=1, mismatch_texts_ignored=2, test_drops={}),
        autopilot_link=AutopilotLinkResult(
            frames_in=900, frames_out=300, rejected=1, rejects={"wrong_address": 1},
            not_for_us={"COMMAND_LONG": 1}, send_errors=0, signed=False, kernel_drops=0,
            rcvbuf_bytes=None, stream=StreamCounts(opens=2, failures=1)),
        coordination_link=CoordinationLinkResult(
            sent=9, received=8, late=1, overflow=0, rejected=0, rejects={}, send_errors=0,
            address=("127.0.0.1", 40001), signed=True, silenced=2, lost=1, duplicated=0,
            kernel_drops=0, rcvbuf_bytes=212992, wire_lost=0, wire_duplicates=0,
            resend_requests=0, resent=0, unrecovered=0))
    return CompanionResult(**{**base, **kw})


def _through_a_file(result, tmp_path, name):
    path = tmp_path / name
    write_json(path, result.to_json())
    return read_result(path, type(result))


@pytest.mark.parametrize("make", [_vehicle, _companion,
                                  lambda: _companion(autopilot_link=replace(
                                      _companion().autopilot_link, stream=None))])
def test_a_result_reads_back_equal_through_its_file(make, tmp_path):
    result = make()
    back = _through_a_file(result, tmp_path, "result.json")
    assert back == result  # every float bit for bit (== on the dataclass fields)
    assert back.to_json() == result.to_json()


def test_the_files_keep_their_shape():
    """The JSON is the fields by name: summary.json's session.vehicle and
    session.companions copy it, and tests and docs read those keys."""
    v = _vehicle().to_json()
    assert v["outcome"] == "stall" and list(v["aircraft"]) == ["1", "2"]
    assert v["aircraft"]["2"]["killed_at_s"] == 2.5 and v["aircraft"]["1"]["mirrors"] == [
        ["127.0.0.1", 14551]]
    c = _companion().to_json()
    assert c["events"][1] == [2.1, int(MessageKind.REFRESH), math.pi, -0.25, 3.5]
    assert c["totals"]["dropped"] == [[1.5, 3, "out_of_bounds"]]
    assert c["autopilot_link"]["stream"] == {"opens": 2, "failures": 1}
    assert c["stopped_by"] == "signal 15" and _companion().session_entry()["stopped_by"] == (
        "signal 15")
    assert set(_companion().session_entry()) == {
        "stopped_by", "state", "companion", "autopilot_link", "coordination_link"}


def test_what_the_processes_build_reads_back_equal(tmp_path):
    """The results of a real ``cpf vehicle`` and ``cpf companion`` (sockets bound, nothing
    flown yet) go through their files unchanged."""
    m = assign_ports(load_mission("mission_configs/default.yaml"))
    vp = VehicleProcess(VehicleOptions(m, "unicycle"))
    try:
        v = vp.result()
    finally:
        vp.close()
    aid = m.ids[0]
    cp = CompanionProcess(CompanionOptions(
        m, aid, f"udpout://127.0.0.1:{m.aircraft_by_id(aid).link.autopilot_port}"))
    try:
        c = cp.result(final=False)
    finally:
        cp.close()
    assert set(v.aircraft) == set(m.ids) and v.outcome is RunOutcome.COMPLETED
    assert c.aircraft == aid and not c.final and c.t_autopilot_us == 0
    assert _through_a_file(v, tmp_path, "vehicle.json") == v
    assert _through_a_file(c, tmp_path, f"companion_{aid}.json") == c


def _garble(d: dict, path: str, value) -> dict:
    d = json.loads(json.dumps(d))
    *outer, last = path.split(".")
    node = d
    for k in outer:
        node = node[k]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return d


@pytest.mark.parametrize("cls, make, path, value, says", [
    (CompanionResult, _companion, "totals.events", "x", "totals.events: expected an integer"),
    (CompanionResult, _companion, "coordination_link.late", KeyError,
     "coordination_link.late: missing"),
    (CompanionResult, _companion, "final", 1, "final: expected true or false"),
    (CompanionResult, _companion, "stopped_by", "tired", "stopped_by: unreadable"),
    (CompanionResult, _companion, "autopilot_link.stream.opens", None,
     "autopilot_link.stream.opens: expected an integer, got None"),
    (CompanionResult, _companion, "events", [[0.0, 1, 1.0]], "events: unreadable"),
    (CompanionResult, _companion, "extra.autopilot_lost_s", "soon",
     "extra.autopilot_lost_s: expected a list of numbers"),
    (CompanionResult, _companion, "coordination_link.address", ["127.0.0.1"],
     "coordination_link.address: expected a list of 2"),
    (VehicleResult, _vehicle, "outcome", "exploded", "outcome: expected one of 'completed'"),
    (VehicleResult, _vehicle, "aircraft.2.rejects.bad_crc", 1.5,
     "aircraft.2.rejects.bad_crc: expected an integer, got 1.5"),
    (VehicleResult, _vehicle, "aircraft.1.killed_at_s", "later",
     "aircraft.1.killed_at_s: expected a number"),
    (VehicleResult, _vehicle, "phases_s", [], "phases_s: expected an object, got []"),
])
def test_a_garbled_result_names_its_file_and_field(cls, make, path, value, says, tmp_path):
    f = tmp_path / "result.json"
    write_json(f, _garble(make().to_json(), path, value))
    with pytest.raises(ResultError) as exc:
        read_result(f, cls)
    assert str(exc.value).startswith(f"result.json: {says}"), str(exc.value)
    assert "\n" not in str(exc.value)


def test_not_json_and_no_file(tmp_path):
    f = tmp_path / "vehicle.json"
    assert read_result(f, VehicleResult) is None
    f.write_text('{"outcome": "compl')  # cut short (a file copied half)
    with pytest.raises(ResultError, match=r"^vehicle\.json: not JSON"):
        read_result(f, VehicleResult)
    f.write_text("[]")
    with pytest.raises(ResultError, match=r"^vehicle\.json: the result: expected an object"):
        read_result(f, VehicleResult)


def test_the_session_names_a_garbled_companion_result_and_goes_on(tmp_path):
    """A run folder with a garbled companion_<id>.json still gives a TeamLog: the file is
    named in ``missing``, the other aircraft's result is taken."""
    m = load_mission("mission_configs/default.yaml")
    a, b = m.ids[:2]
    write_json(tmp_path / f"companion_{a}.json",
               _garble(_companion(aircraft=a).to_json(), "totals.events", "three"))
    write_json(tmp_path / f"companion_{b}.json", _companion(aircraft=b).to_json())
    log, missing = build_team_log(m, tmp_path, None)
    assert missing[f"companion_{a}"].startswith(
        f"unreadable result: companion_{a}.json: totals.events: expected an integer")
    assert f"companion_{b}" not in missing
    assert log.totals[b].events == 3 and len(log.events[b]) == 2
    # its links' rejects are counted in its totals, under their prefixes
    assert log.totals[b].rejected_by_reason == {"too_old": 1, "autopilot_link_wrong_address": 1}
    assert log.totals[b].extra["autopilot_lost_s"] == [2.0]


def test_a_companion_on_another_clock_is_moved_to_session_time():
    """The ArduPlane session's companions stamp their autopilot's time_boot: their events
    and autopilot lost/back instants move by the shift, their counters do not, and the
    result they came from is left as it was."""
    m = load_mission("mission_configs/default.yaml")
    aid = m.ids[0]
    res = _companion(aircraft=aid)
    log = TeamLog(m)
    add_companion_result(log, aid, res, shift_s=10.5)
    assert [e.t_s for e in log.events[aid]] == [10.5, 12.6]
    assert log.totals[aid].extra["autopilot_lost_s"] == [12.5]
    assert log.totals[aid].extra["autopilot_back_s"] == [14.75]
    assert res.autopilot_lost_s == (2.0,) and res.totals.rejected_by_reason == {"too_old": 1}
    both = {aid: res, m.ids[1]: _companion(aircraft=m.ids[1])}
    assert network_totals(both) == {"sent": 22, "lost": 6, "duplicated": 0}
    assert late_coordination(both) == 2
    assert companions_entry(both)[str(aid)]["coordination_link"]["address"] == [
        "127.0.0.1", 40001]
