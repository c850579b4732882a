"""The session's processes: a pilot's mode change, Ctrl-C, a child dying, hostile input, real time."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sitl_helpers import FIG3, ROOT, processes_mentioning, read_tlog, wait_no_processes

from cpf_guidance.core.types import MessageKind
from cpf_guidance.mission import load_mission
from cpf_guidance.records import read_records
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.sitl import SessionOptions, run_session


def _start_cli(out: Path, *extra: str, sigint: object = signal.SIG_DFL) -> subprocess.Popen:
    """``cpf sitl`` with SIGINT at ``sigint`` when it starts (SIG_IGN: as a background job
    of a script gets it; whatever the test runner itself was started with)."""
    return subprocess.Popen([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out", str(out),
                             "--no-plots", "--quiet", *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, sigint))


def _wait_for(pred, timeout_s: float, what: str) -> None:
    """Poll ``pred`` until it holds; ``timeout_s`` is a generous bound for a loaded machine
    (four Python processes start before a session is ready), never a speed claim."""
    deadline = time.monotonic() + timeout_s
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _frames_logged(out: Path) -> int:
    """Frames of aircraft 1 the vehicle process has written to its record file so far
    (flushed every half second of wall time)."""
    path = out / "logs" / "truth_1.rec"
    try:
        return len(read_records(path)[1])
    except (OSError, ValueError):  # not there yet, or its header not yet written
        return 0


def _running_companions(out: Path) -> list[tuple[int, str]]:
    return [p for p in processes_mentioning(str(out)) if " companion " in p[1]]


def test_companion_stops_and_resumes_commanding_when_a_pilot_leaves_guided(tmp_path):
    """The pilot switches aircraft 1 to FBWA at 1 s and back to GUIDED at 2.5 s (the
    mission's leave_guided fault): over UDP its companion sends no SET_ATTITUDE_TARGET in
    between (it learns the mode from the 1 Hz HEARTBEAT), tells its neighbours it left and
    rejoined, and flies again; all as the in-process autopilot road does, bit for bit."""
    m = load_mission(FIG3, ["session.duration_s=4", "coordination.mu_m=0.01",
                            ("faults=[{t_s: 1.0, kind: leave_guided, aircraft: 1, "
                             "duration_s: 1.5, mode: FBWA}]")])
    s = run_session(SessionOptions(m, tmp_path / "run", plots=False))
    ref, _ = run_inprocess(m, "unicycle", plots=False, road="autopilot")
    assert s["outcome"] == "completed"
    assert s["aircraft"] == ref["aircraft"] and s["formation"] == ref["formation"]
    assert ref["aircraft"][0]["final_state"] == "engaged"
    said = (tmp_path / "run" / "logs" / "companion_1.stderr").read_text().splitlines()
    assert [line.split(": ", 2)[2].split(":")[0] for line in said[1:]] == [
        "engaged", "disengaged", "rejoined"], said  # one line each, on stderr
    assert "left GUIDED (now FBWA)" in said[2]
    msgs = read_tlog(tmp_path / "run" / "tlogs" / "autopilot_1.tlog")
    roll = sorted({t for t, m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"})
    modes = [(t, m.custom_mode) for t, m in msgs if m.get_type() == "HEARTBEAT"
             and m.get_srcSystem() == 1 and m.get_srcComponent() == 1]
    assert (1_000_000, 5) in modes and (3_000_000, 15) in modes
    gap = [t for t in roll if 1_000_000 <= t < 3_000_000]
    assert gap == []  # silent from the FBWA heartbeat to the next GUIDED heartbeat
    assert roll[0] == 0 and max(t for t in roll if t < 1_000_000) == 990_000
    assert min(t for t in roll if t >= 1_000_000) == 3_000_000 and roll[-1] == 3_990_000
    v = s["session"]["vehicle"]["1"]
    assert v["mode"] == "GUIDED" and v["ignored_outside_guided"] == 0
    coord = read_tlog(tmp_path / "run" / "tlogs" / "coord_1.tlog")
    flags = [m.flags for _, m in coord if m.get_type() == "CPF_EVENT" and m.get_srcSystem() == 1]
    assert sum(1 for f in flags if f & MessageKind.LEAVING) == 2  # to each neighbour
    assert sum(1 for f in flags if f & MessageKind.REJOIN) == 2
    other = s["session"]["vehicle"]["2"]
    assert other["attitude_targets"] == 400  # the others flew on, every frame


@pytest.mark.parametrize("sigint", [signal.SIG_DFL, signal.SIG_IGN], ids=["sigint", "ignored"])
def test_ctrl_c_stops_every_child_and_writes_the_run_folder(tmp_path, sigint):
    out = tmp_path / "run"
    p = _start_cli(out, "--realtime", "--duration", "60", sigint=sigint)
    try:
        _wait_for(lambda: len(_running_companions(out)) == 3 and all(
            (out / "logs" / f"status_{i}.rec").exists() for i in (1, 2, 3)), 300,
            "three companions")
        _wait_for(lambda: _frames_logged(out) > 0, 300, "the first frames flown")
        p.send_signal(signal.SIGINT)
        rc = p.wait(30)
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "interrupted" and "interrupted" in s["reason"]
    assert 0 < s["duration_s"] < 60
    assert wait_no_processes(str(out)) == []


def test_a_child_dying_ends_the_session_cleanly(tmp_path):
    out = tmp_path / "run"
    p = _start_cli(out, "--realtime", "--duration", "60")
    try:
        _wait_for(lambda: len(_running_companions(out)) == 3 and all(
            (out / "logs" / f"status_{i}.rec").exists() for i in (1, 2, 3))
            and (out / "logs" / "companion_2.json").exists(), 300,
            "three companions, 2's status file written")
        victim = next(pid for pid, cmd in _running_companions(out) if "--aircraft 2 " in cmd)
        os.kill(victim, signal.SIGKILL)
        rc = p.wait(30)
        err = p.stderr.read().decode()
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 1, err
    assert (out / "summary.json").exists(), err
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "child_died" and "companion_2" in s["reason"]
    # a SIGKILL loses only what came after the status file's last rewrite
    assert list(s["session"]["missing"]) == ["companion_2"], (s["session"]["missing"], err)
    assert s["session"]["missing"]["companion_2"].startswith("no final result (process killed?)")
    assert s["session"]["companions"]["2"]["stopped_by"] == ""
    assert s["session"]["exit_codes"]["companion_2"] == -9
    assert wait_no_processes(str(out)) == []


def test_session_survives_garbage_and_strangers_and_counts_them(tmp_path):
    """Bytes that are not MAVLink, a CPF_EVENT from a system that is no neighbour, and a
    stranger's SET_MODE at every port of a running lockstep session: it completes, flies
    exactly as without them, and the processes count what they dropped (the coordination
    links are signed: the stranger's unsigned frames go no further than the codec)."""
    from cpf_guidance.core.types import CoordUpdate
    from cpf_guidance.wire.codec import LinkCodec, set_mode

    # 500 frames: the junk is sent within a few tenths of a second of the companions binding
    # their ports, the run lasts seconds on any machine
    sets = ["session.duration_s=10", "coordination.mu_m=0.01", "guidance.rate_hz=50"]
    clean = run_session(SessionOptions(load_mission(FIG3, sets), tmp_path / "clean",
                                       plots=False))
    out = tmp_path / "run"
    p = _start_cli(out, *[x for kv in sets for x in ("--set", kv)])
    try:
        _wait_for(lambda: all((out / "logs" / f"status_{i}.rec").exists() for i in (1, 2, 3)),
                  300, "every companion bound")
        sm = load_mission(out / "session_mission.yaml")
        ports = [x for a in sm.aircraft for x in (a.link.autopilot_port,
                                                   a.link.coordination_port)]
        stranger = LinkCodec(77, 1)
        junk = [b"\x00" * 10, b"\xfd\xff" + bytes(range(40)), bytes(range(256)) * 2,
                stranger.encode_coord(CoordUpdate(77, 0.5, 1.0, 0.0, 0.0, 1)),
                stranger.encode(set_mode(11, 1))]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for _ in range(10):
                for port in ports:
                    for j in junk:
                        sock.sendto(j, ("127.0.0.1", port))
        assert p.wait(120) == 0, p.stderr.read().decode()
    finally:
        if p.poll() is None:
            p.kill()
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "completed"
    assert (out / "timeseries.csv").read_bytes() == (tmp_path / "clean" / "timeseries.csv"
                                                     ).read_bytes()
    assert (out / "events.csv").read_bytes() == (tmp_path / "clean" / "events.csv").read_bytes()
    for a, c in zip(s["aircraft"], clean["aircraft"], strict=True):
        rej = a["rejected_by_reason"]
        assert rej.get("link_unsigned", 0) == 20 and rej.get("link_junk", 0) > 0, rej
        assert rej["vehicle_not_companion"] == 20 and rej["vehicle_junk"] > 0, rej
        assert a["messages_rejected"] == sum(rej.values())
        assert a["events"] == c["events"] and c["messages_rejected"] == 0
    for v in s["session"]["vehicle"].values():
        assert v["mode"] == "GUIDED"  # the stranger's SET_MODE was not obeyed
        assert v["link_rejects"].get("junk", 0) > 0 and v["from_others"]["SET_MODE"] == 10


def test_realtime_session_flies_at_the_wall_clock(tmp_path):
    m = load_mission(FIG3, ["session.duration_s=2", "coordination.mu_m=0.01"])
    t0 = time.monotonic()
    s = run_session(SessionOptions(m, tmp_path / "run", plots=False, realtime=True))
    assert s["outcome"] == "completed" and s["session"]["lockstep"] is False
    assert time.monotonic() - t0 >= 2.0
    # paced by the wall clock: never faster than it (5 % for the pacing's granularity); how
    # much slower depends on how busy the machine is, so no lower bound here
    assert s["session"]["loop_real_time_factor"] < 1.05
    assert all(a["events"] > 0 and a["messages_received"] > 0 for a in s["aircraft"])
    # the companions answered: a busy machine may make them miss frames, never all of them
    assert all(v["attitude_targets"] > 0 for v in s["session"]["vehicle"].values())
