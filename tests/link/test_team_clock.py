"""The companion's time base (companion/clock.py) and how the companion core runs on it.

The unix clock: unix_at_boot = SYSTEM_TIME.time_unix_usec − time_boot_ms·1000 is learnt
from the autopilot (0 = no GPS time: ignored, and no guidance until a value comes), the
first value is kept, a move of more than 1 s is re-adopted and counted, and the guidance
runs on t = time_boot_ms·1000 + unix_at_boot − TEAM_EPOCH_UNIX_US, never backwards.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from link_fakes import CoreRig

from cpf_guidance.companion.clock import TEAM_EPOCH_UNIX_US, ClockMode, TeamClock
from cpf_guidance.companion.core import EngageState
from cpf_guidance.mission import load_mission
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team
from cpf_guidance.standin.aircraft import build_standin
from cpf_guidance.wire import cpfmav

FIG3 = "mission_configs/paper_fig3.yaml"
E = TEAM_EPOCH_UNIX_US
S = 1_000_000  # µs per second
ST = cpfmav.MAVLINK_MSG_ID_SYSTEM_TIME


def system_time(unix_us: int, boot_ms: int):
    return cpfmav.MAVLink_system_time_message(unix_us, boot_ms)


# ------------------------------------------------------------------------- the clock alone
def test_no_unix_time_means_no_time_base():
    c = TeamClock(ClockMode.UNIX)
    assert not c.known and c.offset_us is None and c.guidance_us(5 * S) is None
    assert not c.on_system_time(0, 5000)  # ArduPilot without GPS time
    assert not c.on_system_time(E - 1, 5000)  # before the team epoch: not a real clock
    assert not c.known
    assert (c.counters.system_times, c.counters.no_unix_time, c.counters.before_epoch) == (2, 1, 1)


def test_the_offset_and_the_guidance_time():
    c = TeamClock(ClockMode.UNIX)
    # booted at E + 10 s; SYSTEM_TIME sent 5 s after boot
    assert c.on_system_time(E + 15 * S, 5000)
    assert c.unix_at_boot_us == E + 10 * S and c.offset_us == 10 * S
    # t = time_boot_ms·1000 + unix_at_boot − epoch
    assert c.guidance_us(7_020_000) == 7_020_000 + 10 * S
    assert c.report()["adopted"] == [[5 * S, E + 10 * S]]


def test_the_offset_stays_put_below_a_second_and_jumps_are_readopted_and_counted():
    c = TeamClock(ClockMode.UNIX)
    c.on_system_time(E + 15 * S, 5000)
    # within 1 s (time_boot_ms truncation, a jittery RTC): kept, deviation recorded
    for unix, boot in ((E + 16 * S + 999, 6000), (E + 17 * S - 400_000, 7000),
                       (E + 18 * S + 1_000_000, 8000)):
        assert not c.on_system_time(unix, boot)
    assert c.offset_us == 10 * S and c.counters.jumps == 0
    assert c.counters.max_deviation_us == 1_000_000
    # more than 1 s: re-adopted and counted (forward: the RTC set from GPS after a worse
    # source; back as well)
    assert c.on_system_time(E + 25 * S, 9000)
    assert c.offset_us == 16 * S and c.counters.jumps == 1
    assert c.on_system_time(E + 20 * S, 10_000)
    assert c.offset_us == 10 * S and c.counters.jumps == 2
    assert len(c.counters.adopted) == 3


def test_the_autopilot_clock_ignores_system_time():
    c = TeamClock(ClockMode.AUTOPILOT)
    assert c.known and c.offset_us == 0 and c.guidance_us(123_000) == 123_000
    assert not c.on_system_time(E + 15 * S, 5000)
    assert c.offset_us == 0 and c.report() == {"mode": "autopilot"}


# ------------------------------------------------------------------------- the core on it
class Rig(CoreRig):
    """Aircraft 1 of the paper's mission: a stand-in and a companion core, frame by frame,
    with the stand-in's own SYSTEM_TIME replaced by what a test says (``override``)."""

    def __init__(self, sets=(), clock=ClockMode.UNIX, override=False):
        self.override = override
        super().__init__(load_mission(FIG3, ["session.duration_s=30", *sets]), clock=clock)

    def keep(self, msg) -> bool:
        return not (self.override and msg.get_msgId() == ST)


BOOT = ["aircraft[0].standin.boot_s=3.5"]


def test_without_gps_time_the_core_waits_then_flies_when_it_comes():
    """Stand-in without GPS time (SYSTEM_TIME.time_unix_usec = 0), clock unix: no guidance,
    nothing sent, state WAITING_CLOCK; once a UNIX time arrives it engages and its first
    step is at that time base."""
    r = Rig(BOOT)
    for _ in range(150):
        step = r.frame()
        assert step.t_us is None and step.status is None
        assert step.to_autopilot == () and step.to_neighbours == ()
        assert step.state is EngageState.WAITING_CLOCK
        assert step.autopilot_us == (r.k - 1) * r.m.frame_us + 3_500_000  # named by its clock
    c = r.core
    assert c.counters.waiting_clock == 150 and c.counters.steps == 0
    assert not r.core.agent.coord.started
    assert c.clock.counters.no_unix_time == 2  # SYSTEM_TIME at 1 Hz, at 0 s and 1 s
    # GPS time arrives: UNIX time at boot = E + 100 s
    boot_ms = 3500 + r.k * r.m.frame_us // 1000
    step = r.frame([system_time(E + 100 * S + boot_ms * 1000, boot_ms)])
    assert step.state is EngageState.ENGAGED and step.to_autopilot
    assert step.t_us == boot_ms * 1000 + 100 * S
    assert step.status is not None and step.status.t_s == step.t_us / 1e6


def test_steps_and_stamps_run_on_unix_time():
    """Boot clock 3.5 s, GPS time 2025-06-15: t = time_boot + unix_at_boot − epoch, the
    same as UNIX(t_sim) − epoch; the coordination messages carry it."""
    u0 = 1_750_000_000
    r = Rig([*BOOT, f"session.standin_unix_time_s={u0}"])
    stamps = []
    for k in range(300):
        step = r.frame()
        assert step.t_us == k * r.m.frame_us + u0 * S - E
        assert step.autopilot_us == k * r.m.frame_us + 3_500_000
        stamps += [(step.t_us, o.message.stamp_s) for o in step.to_neighbours]
    assert stamps and all(abs(s - t / 1e6) < 1e-7 for t, s in stamps)
    assert r.core.clock.unix_at_boot_us == u0 * S - 3_500_000
    assert r.core.clock.counters.jumps == 0 and r.core.counters.waiting_clock == 0


def test_a_jump_is_readopted_counted_and_the_guidance_never_runs_backwards():
    r = Rig(BOOT, override=True)
    ms = r.m.frame_us // 1000

    def st(offset_s: float):  # SYSTEM_TIME now, UNIX time of boot E + offset_s
        boot_ms = 3500 + r.k * ms
        return system_time(E + int(offset_s * S) + boot_ms * 1000, boot_ms)

    r.frame([st(50)])
    t = [r.frame([st(50.4)] if k == 10 else []).t_us for k in range(20)]
    assert all(b - a == r.m.frame_us for a, b in zip(t, t[1:]))  # 0.4 s: ignored
    last = t[-1]
    step = r.frame([st(55)])  # +5 s: re-adopted, the guidance jumps ahead
    assert r.core.clock.counters.jumps == 1
    assert step.t_us == last + r.m.frame_us + 5 * S
    last = step.t_us
    step = r.frame([st(53.5)])  # −1.5 s: re-adopted; held until time passes the last step
    assert r.core.clock.counters.jumps == 2 and step.t_us is None
    held = 1
    while (step := r.frame()).t_us is None:
        held += 1
    assert step.t_us > last and r.core.counters.clock_held == held
    assert held == 150  # 1.5 s of frames at 100 Hz
    assert step.state is EngageState.ENGAGED


def test_a_rebooted_autopilot_keeps_the_team_time():
    """The autopilot reboots at 1.5 s (its time_boot_ms restarts from 0) and has GPS time
    again at its next SYSTEM_TIME (2 s): the frames in between would be 100 s in the past
    on the old time base and are held; the new UNIX time of boot is re-adopted (a jump) and
    the guidance time carries on where it would be."""
    u0 = 1_750_000_000
    a = Rig(["aircraft[0].standin.boot_s=100", f"session.standin_unix_time_s={u0}"])
    b_m = load_mission(FIG3, ["session.duration_s=30", f"session.standin_unix_time_s={u0}"])
    b_vehicle = make_unicycle_team(b_m)[1]
    b = build_standin(b_m, 1, b_vehicle)  # the same aircraft, its clock restarted at t = 0
    core, frame = a.core, a.m.frame_us

    def link(msgs):
        return [x for m in msgs for x in a.down.decode_datagram(a.up.encode(m)).messages]

    b.command(0, link(core.startup_messages()))
    ts = [a.frame().t_us for _ in range(150)]  # 1.5 s on the old boot
    b_vehicle.advance(150 * frame)
    steps = []
    for k in range(150, 400):  # now the rebooted autopilot talks
        t_us = k * frame
        for msg in b.telemetry(t_us):
            if msg.get_msgId() == ST and t_us < 2_000_000:
                msg = system_time(0, msg.time_boot_ms)  # no GPS time yet after the reboot
            core.on_autopilot(msg)
        step = core.poll([])
        steps.append(step)
        b.command(t_us, link(step.to_autopilot))
        b_vehicle.advance(frame)
    ran = [s for s in steps if s.t_us is not None]
    assert core.clock.counters.jumps == 1 and core.clock.counters.no_unix_time == 1
    assert core.counters.clock_held == 50  # 1.5 s .. 2 s
    assert ran[0].t_us == 200 * frame + u0 * S - E  # the team time, where it would be
    assert all(y.t_us - x.t_us == frame for x, y in zip(ran, ran[1:]))
    assert ts[-1] < ran[0].t_us and ran[0].state is EngageState.ENGAGED


def test_the_autopilot_clock_is_time_boot_whatever_system_time_says():
    r = Rig([*BOOT, "session.standin_unix_time_s=1750000000"], clock=ClockMode.AUTOPILOT)
    for k in range(120):
        step = r.frame()
        assert step.t_us == step.autopilot_us == k * r.m.frame_us + 3_500_000
    assert r.core.clock.report() == {"mode": "autopilot"}


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2**64 - 1), st.integers(0, 2**32 - 1)),
                min_size=1, max_size=6),
       st.lists(st.integers(0, 40), min_size=6, max_size=6))
def test_any_system_time_never_steps_the_guidance_backwards(values, at):
    """Hostile SYSTEM_TIMEs (any UNIX time, any boot time) at any frames: nothing raises,
    the guidance times that run strictly increase."""
    r = Rig(BOOT, override=True)
    when = dict(zip(at, values))
    t = []
    for k in range(45):
        v = when.get(k)
        step = r.frame([system_time(*v)] if v is not None else [])
        if step.t_us is not None:
            t.append(step.t_us)
    assert all(b > a for a, b in zip(t, t[1:]))
