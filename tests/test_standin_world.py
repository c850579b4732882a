"""The sans-IO stand-in world (frames, fault timeline, link states, replies, commands,
failure) and the companion decisions that live in CompanionCore (autopilot lost, clock
going back, held news), driven directly with MAVLink message objects."""

from __future__ import annotations

import math

import pytest

from cpf_guidance.companion.core import (
    AUTOPILOT_TIMEOUT_US, ONBOARD_COMPONENT_ID, CompanionConfig, CompanionCore, EngageState,
)
from cpf_guidance.core.agent import Agent
from cpf_guidance.companion.clock import ClockMode
from cpf_guidance.core.types import CoordUpdate, MessageKind
from cpf_guidance.mission import build_agent_params, load_mission
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team
from cpf_guidance.results import RunOutcome
from cpf_guidance.standin.aircraft import build_standin
from cpf_guidance.standin.endpoint import PlaneMode
from cpf_guidance.standin.world import Delivery, LinkState, StandInWorld, vehicle_failure
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, guided_change_speed, set_attitude_target_roll

FIG3 = "mission_configs/paper_fig3.yaml"
FAULTS = ("faults=[{t_s: 0.2, kind: autopilot_link_cut, aircraft: 2, duration_s: 0.2}, "
          "{t_s: 0.3, kind: kill_companion, aircraft: 3}, "
          "{t_s: 0.1, kind: leave_guided, aircraft: 1, duration_s: 0.1, mode: LOITER}]")


def make_world(*overrides):
    m = load_mission(FIG3, ["session.duration_s=1", *overrides])
    team = make_unicycle_team(m)
    return m, StandInWorld(m, {aid: build_standin(m, aid, team[aid]) for aid in team})


def from_companion(aid, msgs):
    """Messages as the stand-in receives them from the companion (through the codec: source
    system and component set, floats as the wire carries them)."""
    up, down = LinkCodec(aid, ONBOARD_COMPONENT_ID), LinkCodec(aid, 1)
    return [m for x in msgs for m in down.decode_datagram(up.encode(x)).messages]


def stream_requests(m, aid):
    o = m.origin
    return from_companion(aid, CompanionCore(Agent(build_agent_params(m, aid)), CompanionConfig(
        aid, m.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m)).startup_messages())


def ids(msgs):
    return [m.get_type() for m in msgs]


def fly(world, t_us, answers=None):
    world.begin_frame(t_us)
    out = world.frame_out(t_us)
    for aid, msgs in (answers or {}).items():
        world.frame_in(aid, msgs)
    world.apply(t_us)
    rows, failed = world.end_frame(t_us)
    return out, rows, failed


def test_link_states_and_deliveries_follow_the_fault_timeline():
    m, world = make_world(FAULTS)
    world.start({aid: stream_requests(m, aid) for aid in world.ids})
    f = m.frame_us
    kinds, modes, killed = {}, [], {}
    for k in range(world.n_frames):
        t = k * f
        world.begin_frame(t)
        for aid in world.ids:
            killed.setdefault(aid, world.killed_at_us(aid))
        out = world.frame_out(t)
        kinds[t] = {aid: fo.kind for aid, fo in out.items()}
        modes.append(world.standin(1).mode)
        for fo in out.values():  # mirrors get the telemetry whatever the link
            assert fo.to_mirrors == fo.telemetry and (fo.telemetry or k == 0)
            assert fo.autopilot_us == t  # no boot time in this mission
        world.apply(t)
        world.end_frame(t)
    cut = [t for t in kinds if kinds[t][2] is Delivery.TICK]
    assert cut == list(range(200_000, 400_000, f))  # [0.2 s, 0.4 s)
    assert all(kinds[t][3] is Delivery.NOTHING for t in kinds if t >= 300_000)
    assert all(kinds[t][3] is Delivery.TELEMETRY for t in kinds if t < 300_000)
    assert world.state(3) is LinkState.KILLED and world.killed_at_us(3) == 300_000
    assert world.state(2) is LinkState.LIVE and world.killed_at_us(2) is None
    # the pilot: LOITER from the frame at 0.1 s to the one at 0.2 s, then GUIDED again
    n1, n2 = 100_000 // f, 200_000 // f
    assert set(modes[:n1]) == {PlaneMode.GUIDED} and set(modes[n1:n2]) == {PlaneMode.LOITER}
    assert set(modes[n2:]) == {PlaneMode.GUIDED}
    assert world.frames_done == world.n_frames


def test_start_up_replies_go_out_with_frame_zero_once():
    m, world = make_world()
    world.start({1: stream_requests(m, 1)})
    world.begin_frame(0)
    fo = world.frame_out(0)[1]
    # the endpoint's step at t = 0 that took the requests also gave the streams due then
    assert ids(fo.replies)[:6] == ["COMMAND_ACK"] * 6
    assert "GLOBAL_POSITION_INT" in ids(fo.replies) and fo.telemetry == ()
    assert fo.to_companion == fo.replies
    assert world.frame_out(0)[1].replies == ()  # handed over once
    assert world.frame_out(0)[2].replies == ()  # aircraft 2 sent no start-up batch


def test_commands_on_a_cut_link_are_dropped_and_counted_replies_owed_go_with_the_tick():
    m, world = make_world("faults=[{t_s: 0.1, kind: autopilot_link_cut, aircraft: 1, "
                          "duration_s: 0.1}]")
    f = m.frame_us
    speed = from_companion(1, [guided_change_speed(20.0, 1, 1)])
    t_before = 100_000 - f
    for k in range(t_before // f):
        fly(world, k * f)
    out, _, _ = fly(world, t_before, {1: speed})  # the last live frame
    assert out[1].kind is Delivery.TELEMETRY
    world.begin_frame(100_000)
    fo = world.frame_out(100_000)[1]
    assert fo.kind is Delivery.TICK and ids(fo.to_companion) == ["COMMAND_ACK"]
    roll = from_companion(1, [set_attitude_target_roll(0.3, 100, 1, 1)] * 2)
    world.frame_in(1, roll)  # came anyway: the cut drops it
    world.apply(100_000)
    world.end_frame(100_000)
    assert world.dropped_by_faults(1) == 2 and world.dropped_by_faults(2) == 0
    assert world.frame_out(100_000 + f)[1].replies == ()  # no reply to what was dropped


def test_end_frame_logs_before_advancing_and_names_a_failed_vehicle():
    m, world = make_world()
    f = m.frame_us
    world.begin_frame(0)
    world.frame_out(0)
    world.apply(0)
    before = {aid: dict(world.standin(aid).vehicle.truth()) for aid in world.ids}
    rows, failed = world.end_frame(0)
    assert failed is None and set(rows) == {1, 2, 3}
    for aid, row in rows.items():
        assert dict(row.truth) == before[aid]  # logged before the advance
        assert row.altitude_cmd_m == world.standin(aid).last_command.altitude_m
        assert dict(world.standin(aid).vehicle.truth()) != before[aid]  # then advanced
    veh = world.standin(2).vehicle
    veh.x = (math.nan, *veh.x[1:])  # the unicycle's state goes non-finite
    _, _, failed = fly(world, f)
    assert failed == vehicle_failure(2, "numerical_failure", 2 * f)
    assert failed.outcome is RunOutcome.NUMERICAL_FAILURE
    assert failed.reason == f"aircraft 2: numerical_failure at t = {2 * f / 1e6:.2f} s"


def test_vehicle_failure_outcomes_and_reasons():
    crash = vehicle_failure(4, "crash", 12_345_678, "below the ground at 3 m/s")
    assert crash.outcome is RunOutcome.CRASH and crash.aircraft_id == 4
    assert crash.reason == "aircraft 4: crash at t = 12.35 s (below the ground at 3 m/s)"
    assert vehicle_failure(1, "odd", 0).outcome is RunOutcome.NUMERICAL_FAILURE


# --------------------------------------------------------------- the core's decisions
def core_and_world(*overrides):
    m, world = make_world(*overrides)
    o = m.origin
    cores = {aid: CompanionCore(Agent(build_agent_params(m, aid)), CompanionConfig(
        aid, m.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m)) for aid in world.ids}
    world.start({aid: from_companion(aid, c.startup_messages()) for aid, c in cores.items()})
    return m, world, cores


def test_autopilot_lost_after_the_timeout_of_its_own_clock_and_back_with_telemetry():
    m, world, cores = core_and_world("session.duration_s=3", "faults=[{t_s: 0.5, kind: "
                                     "autopilot_link_cut, aircraft: 1, duration_s: 1.5}]")
    f = m.frame_us
    core = cores[1]
    lost_at, leaving, states = None, [], {}
    for k in range(world.n_frames):
        t = k * f
        world.begin_frame(t)
        fo = world.frame_out(t)[1]
        for msg in fo.to_companion:
            core.on_autopilot(msg)
        if fo.kind is Delivery.TICK:
            step = core.no_telemetry(fo.autopilot_us)
        else:
            step = core.poll([])
            world.frame_in(1, from_companion(1, step.to_autopilot))
        if step.to_neighbours:
            leaving += [(t, o.dest) for o in step.to_neighbours
                        if isinstance(o.message, CoordUpdate)
                        and o.message.kind & MessageKind.LEAVING]
        if step.state is EngageState.AUTOPILOT_LOST and lost_at is None:
            lost_at = t
        states[t] = step.state
        world.apply(t)
        world.end_frame(t)
    last_heard = 500_000 - f
    assert lost_at == last_heard + AUTOPILOT_TIMEOUT_US
    assert {t for t, _ in leaving} == {lost_at}  # LEAVING once, to each neighbour
    assert core.counters.autopilot_lost == [lost_at] and core.counters.autopilot_back == [2_000_000]
    assert states[2_000_000] is EngageState.ENGAGED


def test_no_telemetry_before_any_counts_from_the_first_such_frame():
    m, _, cores = core_and_world()
    core = cores[1]
    assert core.no_telemetry(5_000_000).state is EngageState.WAITING_TELEMETRY
    assert core.no_telemetry(5_000_000 + AUTOPILOT_TIMEOUT_US - 1).state \
        is EngageState.WAITING_TELEMETRY
    assert core.no_telemetry(5_000_000 + AUTOPILOT_TIMEOUT_US).state \
        is EngageState.AUTOPILOT_LOST
    assert core.heard_autopilot_us is None  # nothing was heard


def _news(sender, t_s):
    return CoordUpdate(sender, t_s, 0.0, 0.0, 0.0, 1)


def test_news_without_a_step_is_held_and_given_first_to_the_next_step(monkeypatch):
    m, world, cores = core_and_world()
    core = cores[1]
    seen = []
    real = core.agent.step

    def spy(t_s, est, inbox):
        seen.append(list(inbox))
        return real(t_s, est, inbox)

    monkeypatch.setattr(core.agent, "step", spy)
    world.begin_frame(0)
    fo = world.frame_out(0)[1]
    early, late = _news(2, 0.0), _news(3, 0.0)
    assert core.poll([early]) is None  # nothing due yet: held, not lost
    step = core.no_telemetry(0, [late])  # a tick: held too
    assert step.to_autopilot == step.to_neighbours == () and step.t_us is None
    for msg in fo.to_companion:
        core.on_autopilot(msg)
    step = core.poll([])
    assert step is not None and step.state is EngageState.ENGAGED
    assert seen == [[early, late]]
    world.frame_in(1, from_companion(1, step.to_autopilot))
    world.apply(0)
    world.end_frame(0)
    world.begin_frame(m.frame_us)
    for msg in world.frame_out(m.frame_us)[1].to_companion:
        core.on_autopilot(msg)
    core.poll([])
    assert seen[-1] == []  # handed over once


@pytest.mark.parametrize("clock", ["autopilot", "unix"])
def test_a_position_older_than_the_last_step_is_counted_and_on_the_autopilot_clock_dropped(
        clock):
    m, world, _ = core_and_world("session.standin_unix_time_s=1700000000")
    o = m.origin
    core = CompanionCore(Agent(build_agent_params(m, 1)), CompanionConfig(
        1, m.guidance.rate_hz, o.lat_deg, o.lon_deg, o.alt_m, clock=ClockMode(clock)))
    f = m.frame_us
    gpis = []
    for k in range(30):
        t = k * f
        world.begin_frame(t)
        fo = world.frame_out(t)[1]
        for msg in fo.to_companion:
            core.on_autopilot(msg)
            if msg.get_msgId() == cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                gpis.append(msg)
        step = core.poll([])
        world.frame_in(1, from_companion(1, step.to_autopilot))
        world.apply(t)
        world.end_frame(t)
    assert core.last_step_ms == gpis[-1].time_boot_ms and core.clock.known
    heard = core.heard_autopilot_us
    taken = core.on_autopilot(gpis[3])  # a stale copy (or an autopilot rebooted)
    assert core.counters.clock_backwards == 1
    if clock == "autopilot":
        assert taken is False and core.heard_autopilot_us == heard and not core.step_due
    else:
        assert taken is True and core.step_due and core.due_t_us is None  # held, not back
        assert core.poll([]).t_us is None and core.counters.clock_held == 1


def test_aircraft_by_aircraft_in_any_order_flies_the_same_frames():
    """The per-aircraft steps (begin_one, frame_out_one, apply_one, end_one, close_frame),
    taken in reverse id order with the next frame drawn as soon as an aircraft has flown on
    (as the lockstep vehicle process does, except on a pilot's or kill's frame), give the
    same telemetry, replies and log rows as the whole-world calls, frame by frame (exactly:
    every float compared with ==). Noise, faults and commands on: a shared generator or
    any state shared between aircraft would show."""
    sets = (FAULTS, "environment.noise={position_m: 0.5, velocity_mps: 0.1, attitude_deg: 0.3, "
            "airspeed_mps: 0.2}")
    m, whole = make_world(*sets)
    _, split = make_world(*sets)
    for w in (whole, split):
        w.start({aid: stream_requests(m, aid) for aid in w.ids})
    f, ids_ = m.frame_us, whole.ids

    def answers(t):
        return {aid: from_companion(aid, [set_attitude_target_roll(
            0.05 * aid * math.sin(t / 3e5), t // 1000, aid), guided_change_speed(
            15.0 + aid + math.cos(t / 4e5), aid)]) for aid in ids_}

    def row(r):  # NaN (no command yet) as None, so that == compares it
        return ({c: v for c, v in r.truth.items()},
                None if math.isnan(r.altitude_cmd_m) else r.altitude_cmd_m)

    def content(fo):
        return (fo.kind, fo.autopilot_us, [(x.get_type(), x.to_dict()) for x in fo.replies],
                [(x.get_type(), x.to_dict()) for x in fo.telemetry])

    drawn = {}
    for k in range(whole.n_frames):
        t = k * f
        out, rows, failed = fly(whole, t, answers(t))
        for aid in ids_:
            if aid not in drawn:
                split.begin_one(aid, t)
        assert [split.state(a) for a in ids_] == [whole.state(a) for a in ids_]
        split_out = {aid: drawn.pop(aid, None) or split.frame_out_one(aid, t) for aid in ids_}
        assert {a: content(o) for a, o in split_out.items()} == \
            {a: content(o) for a, o in out.items()}, f"frame {k}"
        for aid, msgs in answers(t).items():
            split.frame_in(aid, msgs)
        split_rows = {}
        for aid in reversed(ids_):
            split.apply_one(aid, t)
            split_rows[aid] = split.end_one(aid, t)
            if t + f < whole.n_frames * f and not split.eventful(aid, t + f):
                split.begin_one(aid, t + f)
                drawn[aid] = split.frame_out_one(aid, t + f)
        assert split.close_frame(t) == failed
        assert {a: row(r) for a, r in split_rows.items()} == {a: row(r) for a, r in rows.items()}
    assert split.frames_done == whole.frames_done == whole.n_frames
    assert [split.dropped_by_faults(a) for a in ids_] == [whole.dropped_by_faults(a)
                                                          for a in ids_]
