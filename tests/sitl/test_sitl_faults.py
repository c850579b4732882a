"""Faults over UDP: the mission's faults and signing in a lockstep SITL session.

Every fault of the mission file flies in the multi-process SITL exactly as in process (the
autopilot road): coordination loss, delay with jitter, duplication and reordering (for all
links and per link), a silenced aircraft, an autopilot link cut (the lockstep tick), a
killed companion. The one figure allowed to differ is the network's ``lost`` count: the
in-process bus draws the fate of messages sent to a dead companion, the SITL's receiver
never reads them.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest
from sitl_helpers import FIG3, ROOT, read_tlog

from cpf_guidance.core.types import CoordUpdate
from cpf_guidance.wire.codec import LinkCodec, SigningConfig, set_mode
from cpf_guidance.mission import load_mission
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.sitl import SessionOptions, run_session

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share the faulty session and its reference (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_sitl_faults")

FAULTS = [
    "coordination.mu_m=0.01", "coordination.refresh_s=0.5",
    "coordination.silence_timeout_s=1.5", "session.duration_s=10",
    "network={loss: 0.2, delay_s: 0.03, jitter_s: 0.01, duplicate: 0.1, reorder: 0.1, "
    "links: [{from: 1, to: 2, loss: 0.5, both_ways: true}]}",
    "faults=[{t_s: 2, kind: silence, aircraft: 2, duration_s: 2}, "
    "{t_s: 3, kind: autopilot_link_cut, aircraft: 3, duration_s: 2}, "
    "{t_s: 7, kind: kill_companion, aircraft: 1}]",
]


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    base = tmp_path_factory.mktemp("faults")
    m = load_mission(FIG3, FAULTS)
    s = run_session(SessionOptions(m, base / "sitl", plots=False))
    ref, _ = run_inprocess(m, "unicycle", base / "inproc", plots=False, road="autopilot")
    return base, s, ref


def test_every_fault_flies_over_udp_bit_for_bit_as_in_process(faulty):
    base, s, ref = faulty
    assert s["outcome"] == "completed" and s["transport"] == "udp"
    assert s["aircraft"] == ref["aircraft"] and s["formation"] == ref["formation"]
    for name in ("timeseries.csv", "events.csv"):
        assert (base / "sitl" / name).read_bytes() == (base / "inproc" / name).read_bytes()
    net, rnet = s["network"], ref["network"]
    assert net["sent"] == rnet["sent"] and net["duplicated"] == rnet["duplicated"] > 0
    assert 0 < rnet["lost"] - net["lost"] <= 5  # messages to the dead companion 1
    sess = s["session"]
    assert sess["killed"] == {"1": 7.0} and sess["missing"] == {}
    assert set(sess["exit_codes"].values()) == {0}  # the kill was expected, not a crash
    assert sess["kernel_drops"] == 0 and sess["late_coordination"] == 0
    assert sess["signed"]["coordination"] is True


def test_what_each_fault_did(faulty):
    base, s, _ = faulty
    ac = {a["id"]: a for a in s["aircraft"]}
    # the cut aircraft declared its autopilot lost 1 s after its last telemetry, and resumed
    assert ac[3]["autopilot_lost_s"] == [pytest.approx(3.99)]
    assert ac[3]["autopilot_back_s"] == [pytest.approx(5.0)]
    assert s["session"]["vehicle"]["3"]["ticks"] == 200  # one tick per cut frame
    assert s["session"]["companions"]["3"]["companion"]["ticks"] == 200
    # the silenced aircraft said nothing for 2 s: 1 dropped it, then re-admitted it
    whys = [(d["neighbour"], d["why"]) for d in ac[1]["dropped"]]
    assert (2, "silent") in whys and (2, "readmitted") in whys
    assert s["session"]["companions"]["2"]["coordination_link"]["silenced"] > 0
    # the killed companion: the others dropped it, its stand-in flew on without commands
    assert [d["why"] for d in ac[2]["dropped"] if d["neighbour"] == 1][-1] == "silent"
    assert s["session"]["vehicle"]["1"]["killed_at_s"] == 7.0
    assert s["session"]["companions"]["1"]["stopped_by"] == "signal 15"
    msgs = read_tlog(base / "sitl" / "tlogs" / "autopilot_1.tlog")
    roll = [t for t, m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert max(roll) == 6_990_000  # the last frame before the kill
    # duplicates are rejected by the guard as repeated sequence numbers, as in process
    assert sum(a["rejected_by_reason"].get("sequence_backwards", 0) for a in ac.values()) > 0


def test_signed_autopilot_link_flies_the_same_and_refuses_unsigned_commands(tmp_path):
    """security.sign_autopilot_link: the stand-in and the companion sign every frame; a
    forger's unsigned SET_MODE with the companion's identity is rejected by the stand-in's
    codec; the flight is the in-process one, bit for bit."""
    m = load_mission(FIG3, ["coordination.mu_m=0.01", "session.duration_s=3",
                            "security.sign_autopilot_link=true"])
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out",
                             str(out), "--no-plots", "--quiet", "--set", "coordination.mu_m=0.01",
                             "--set", "session.duration_s=3",
                             "--set", "security.sign_autopilot_link=true"], cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while not (out / "logs" / "status_1.rec").exists():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.02)
        sm = load_mission(out / "session_mission.yaml")
        forger = LinkCodec(1, 191)  # the companion's identity, no key
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for _ in range(5):
                sock.sendto(forger.encode(set_mode(11, 1)),
                            ("127.0.0.1", sm.aircraft[0].link.autopilot_port))
        assert proc.wait(60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    import json
    s = json.loads((out / "summary.json").read_text())
    ref, _ = run_inprocess(m, "unicycle", plots=False, road="autopilot")
    assert s["aircraft"][1:] == ref["aircraft"][1:]
    a1 = {k: v for k, v in s["aircraft"][0].items() if k not in ("messages_rejected",
                                                                  "rejected_by_reason")}
    assert a1 == {k: v for k, v in ref["aircraft"][0].items() if k not in (
        "messages_rejected", "rejected_by_reason")}
    assert s["aircraft"][0]["rejected_by_reason"] == {"vehicle_unsigned": 5}
    v = s["session"]["vehicle"]["1"]
    assert v["signed"] is True and v["mode"] == "GUIDED"
    assert s["session"]["companions"]["1"]["autopilot_link"]["signed"] is True
    frames = read_tlog(out / "tlogs" / "autopilot_1.tlog")
    assert frames and all(m.get_msgbuf()[2] & 1 for _, m in frames)  # every frame signed


def test_coordination_link_rejects_unsigned_forged_and_replayed_frames():
    """A NeighbourLink with the mission key: a frame signed with another key, an unsigned
    one, and a replay of an authentic one are rejected by reason; the authentic one is
    taken once."""
    from cpf_guidance.companion.neighbours import NeighbourLink

    key = bytes(range(32))
    rx = NeighbourLink(1, ("127.0.0.1", 0), {2: ("127.0.0.1", 9)},
                       signing=SigningConfig(key, 1000, adopt_peer_time=False))
    good = LinkCodec(2, 191, SigningConfig(key, 1000))
    forged = LinkCodec(2, 191, SigningConfig(bytes(32), 1000))
    plain = LinkCodec(2, 191)
    u = CoordUpdate(2, 0.0, 1.0, 0.0, 0.0, 1)
    frame = good.encode_coord(u)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for data in (frame, frame, forged.encode_coord(u), plain.encode_coord(u)):
            sock.sendto(data, rx.local_address)
    time.sleep(0.05)
    assert [m.theta_m for m in rx.drain(20_000)] == [1.0]
    assert rx.rejects_by_reason() == {"replay": 1, "bad_signature": 1, "unsigned": 1}
    rx.close()
