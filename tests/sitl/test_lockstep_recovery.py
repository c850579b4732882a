"""No lost datagram stops or changes a lockstep session (wire/lockstep.py, "Recovery").

Loopback loses datagrams only to full receive buffers, so the losses are made: the test
hook of wire/drops.py (``CPF_TEST_DROP_DATAGRAMS``, passed on by the session to its
children) loses chosen datagrams on their way out: a frame's telemetry and then its first
retransmission, a tick, a START, an ack, and a seeded share of every coordination
datagram (retransmissions included). The session must fly bit for bit as the in-process
autopilot road, with every fault of the mission (network loss, delay, duplication and
reordering drawn on receipt, a silence, an autopilot link cut, a killed companion), and say
what it re-sent.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from sitl_helpers import FIG3, ROOT, start_fuzzer

from cpf_guidance.wire.drops import ENV
from cpf_guidance.mission import load_mission
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.sitl import SessionOptions, run_session

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share the lossy session and its in-process reference (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_lockstep_recovery")

FAULTS = [
    "coordination.mu_m=0.01", "coordination.refresh_s=0.5",
    "coordination.silence_timeout_s=1.5", "session.duration_s=10",
    "network={loss: 0.2, delay_s: 0.03, jitter_s: 0.01, duplicate: 0.1, reorder: 0.1}",
    "faults=[{t_s: 2, kind: silence, aircraft: 2, duration_s: 2}, "
    "{t_s: 3, kind: autopilot_link_cut, aircraft: 3, duration_s: 2}, "
    "{t_s: 7, kind: kill_companion, aircraft: 1}]",
]
#: the 40th frame datagram of aircraft 2 and its first retransmission, the first tick of
#: 3 (cut at 3 s), 2's START, 1's 100th answer, and 8 % of every coordination datagram
PLAN = ("telemetry:2:40,telemetry:2:41,tick:3:1,start:2:1,ack:1:100,"
        "coord:*:p0.08:11,resend:*:p0.2:5")


def same_flight(s: dict, ref: dict, run, inproc) -> None:
    assert s["outcome"] == "completed", s["reason"]
    assert s["aircraft"] == ref["aircraft"] and s["formation"] == ref["formation"]
    for name in ("timeseries.csv", "events.csv"):
        assert (run / name).read_bytes() == (inproc / name).read_bytes(), name


@pytest.fixture(scope="module")
def lossy(tmp_path_factory):
    base = tmp_path_factory.mktemp("recovery")
    m = load_mission(FIG3, FAULTS)
    old = os.environ.get(ENV)
    os.environ[ENV] = PLAN
    try:
        s = run_session(SessionOptions(m, base / "sitl", plots=False))
    finally:
        if old is None:
            del os.environ[ENV]
        else:
            os.environ[ENV] = old
    ref, _ = run_inprocess(m, "unicycle", base / "inproc", plots=False, road="autopilot")
    return base, s, ref


def test_lost_datagrams_change_nothing(lossy):
    base, s, ref = lossy
    same_flight(s, ref, base / "sitl", base / "inproc")
    net, rnet = s["network"], ref["network"]
    # the in-process bus also draws the fates of messages sent to the dead companion 1
    assert net["sent"] == rnet["sent"] and net["duplicated"] > 0
    assert 0 <= rnet["duplicated"] - net["duplicated"] <= 5 and 0 < rnet["lost"] - net["lost"] <= 8
    sess = s["session"]
    assert sess["killed"] == {"1": 7.0} and sess["missing"] == {}
    assert set(sess["exit_codes"].values()) == {0}
    assert sess["late_coordination"] == 0 and sess["coordination_unrecovered"] == 0


def test_what_was_lost_and_sent_again(lossy):
    _, s, _ = lossy
    sess = s["session"]
    drops = sess["test_drops"]
    # the chosen ones, exactly; the seeded share of coordination, some
    assert {k: drops.get(k) for k in ("telemetry:2", "tick:3", "start:2", "ack:1")} == {
        "telemetry:2": 2, "tick:3": 1, "start:2": 1, "ack:1": 1}
    coord_lost = sum(n for k, n in drops.items() if k.startswith("coord:"))
    assert coord_lost > 0
    v = sess["vehicle"]
    # each lost frame datagram or answer was sent again (a slow machine may add more)
    assert v["2"]["retransmissions"] >= 2 and v["3"]["retransmissions"] >= 1
    assert v["1"]["retransmissions"] >= 1
    c = sess["companions"]
    assert c["1"]["companion"]["answers_resent"] >= 1  # its lost answer, answered again
    assert sess["retransmissions"] == sum(a["retransmissions"] for a in v.values())
    # every lost coordination datagram was asked for and sent again
    links = [x["coordination_link"] for x in c.values()]
    assert sess["coordination_resent"] == sum(x["resent"] for x in links) >= coord_lost
    assert sum(x["resend_requests"] for x in links) > 0
    assert sum(x["companion"]["held_frames"] for x in c.values()) > 0


def test_flood_of_hostile_datagrams_with_losses_changes_nothing(tmp_path):
    """tools/fuzz_session.py in bursts of 50 at every port, while the hook loses 2 % of the
    frame datagrams, answers and coordination datagrams: the session completes and flies
    as in process."""
    sets = ["coordination.mu_m=0.01", "session.duration_s=5", "guidance.rate_hz=50"]
    out = tmp_path / "run"
    env = {**os.environ, ENV: "telemetry:*:p0.02:1,ack:*:p0.02:2,coord:*:p0.02:3"}
    fz = start_fuzzer(out, "--rate", "20000", "--burst", "50", "--seed", "9")
    sitl = subprocess.Popen([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out",
                             str(out), "--no-plots", "--quiet",
                             *[x for kv in sets for x in ("--set", kv)]], cwd=ROOT, env=env)
    try:
        assert fz.wait(300) == 0, fz.stderr.read()
        assert sitl.wait(300) == 0
    finally:
        for p in (sitl, fz):
            if p.poll() is None:
                p.kill()
                p.wait()
    s = json.loads((out / "summary.json").read_text())
    rep = json.loads((out / "fuzz.json").read_text())
    assert rep["sent"] > 2000
    ref, _ = run_inprocess(load_mission(FIG3, sets), "unicycle", tmp_path / "ref", plots=False,
                           road="autopilot")
    assert s["outcome"] == "completed", s["reason"]
    assert s["formation"] == ref["formation"]
    for name in ("timeseries.csv", "events.csv"):
        assert (out / name).read_bytes() == (tmp_path / "ref" / name).read_bytes(), name
    for a, r in zip(s["aircraft"], ref["aircraft"], strict=True):
        assert {k: v for k, v in a.items() if "rejected" not in k} == \
            {k: v for k, v in r.items() if "rejected" not in k}
    sess = s["session"]
    assert sess["retransmissions"] > 0 and sess["coordination_unrecovered"] == 0
    assert sess["late_coordination"] == 0
