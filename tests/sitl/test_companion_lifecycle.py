"""The drop-in companion and the stand-ins as a person or a script starts them: the companion
outlives its launcher (unless told --exit-with-parent), rewrites its status file while it
runs, and a stand-in and a companion that disagree on lockstep both say so and exit, while
one forged or stray datagram ends neither."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from sitl_helpers import FIG3, ROOT

from cpf_guidance.wire.udp import find_free_udp_ports

FIG2 = str(ROOT / "mission_configs" / "paper_fig2.yaml")
CPF = [sys.executable, "-m", "cpf_guidance"]


def _wait_for(pred, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while True:
        got = pred()
        if got:
            return got
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1][0]
    except OSError:
        return False
    return state != "Z"


def _status(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@contextlib.contextmanager
def _launched(tmp_path: Path, *extra: str):
    """``bash -c 'nohup cpf companion … & echo $!; read'``: the launcher holds on until
    :func:`_end_launcher` writes it a line, then exits, as a script that started the
    companion and ended. Yields (launcher, companion pid, its status file); kills what is
    left at the end."""
    (port,) = find_free_udp_ports(1)
    logs = tmp_path / "logs"
    cmd = " ".join([*CPF, "companion", "--mission", FIG2, "--aircraft", "1", "--autopilot",
                    f"udpin://127.0.0.1:{port}", "--log-dir", str(logs), *extra])
    launcher = subprocess.Popen(["bash", "-c", f"nohup {cmd} > {tmp_path}/out.txt 2>&1 & "
                                 f"echo $!; read line"], cwd=ROOT, stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
    pid = int(launcher.stdout.readline())
    try:
        yield launcher, pid, logs / "companion_1.json"
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
        if launcher.poll() is None:
            launcher.kill()


def _end_launcher(launcher: subprocess.Popen) -> None:
    launcher.stdin.write("go\n")
    launcher.stdin.close()
    assert launcher.wait(30) == 0


def _final(status: Path) -> dict:
    return _wait_for(lambda: (s := _status(status)) and s["final"] and s, 30, "the final result")


def test_a_companion_started_by_a_script_outlives_it(tmp_path):
    with _launched(tmp_path) as (launcher, pid, status):
        first = _wait_for(lambda: _status(status), 60, "the companion's first status")
        assert first["final"] is False and first["stopped_by"] == ""
        _end_launcher(launcher)
        after = _status(status)["status_seq"]
        # two rewrites later (2 s of wall time each) the parent watch, had it been on, would
        # have stopped it (it looks every 0.5 s)
        later = _wait_for(lambda: (s := _status(status)) and s["status_seq"] >= after + 2 and s,
                          60, "two more status rewrites")
        assert _alive(pid) and later["final"] is False and later["stopped_by"] == ""
        os.kill(pid, signal.SIGTERM)
        assert _final(status)["stopped_by"] == f"signal {int(signal.SIGTERM)}"
        _wait_for(lambda: not _alive(pid), 30, "the companion's exit")
    said = (tmp_path / "out.txt").read_text()
    assert "cpf companion: aircraft 1: autopilot udpin://127.0.0.1:" in said
    assert "Traceback" not in said


def test_with_exit_with_parent_it_stops_when_its_launcher_exits(tmp_path):
    with _launched(tmp_path, "--exit-with-parent") as (launcher, pid, status):
        _wait_for(lambda: _status(status), 60, "the companion's first status")
        _end_launcher(launcher)
        assert _final(status)["stopped_by"] == "parent_died"
        _wait_for(lambda: not _alive(pid), 30, "the companion's exit")


@pytest.fixture
def ported_mission(tmp_path) -> tuple[str, int]:
    data = yaml.safe_load(Path(FIG2).read_text())
    ap, coord = find_free_udp_ports(2)
    data["aircraft"][0]["link"] = {"autopilot_port": ap, "coordination_port": coord}
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path), ap


@pytest.mark.parametrize("vehicle_lockstep", [True, False], ids=["vehicle lockstep",
                                                                 "vehicle real time"])
def test_a_lockstep_mismatch_is_said_on_both_sides_and_both_exit(tmp_path, ported_mission,
                                                                  vehicle_lockstep):
    """A lockstep stand-in and a real-time companion, or the reverse: the stand-in sees the
    companion's first datagram, tells it, and both exit with status 2 by themselves (neither
    waits at frame 0 for the other, nor for the vehicle's 60 s start timeout)."""
    mission, port = ported_mission
    logs = tmp_path / "deep" / "logs"  # created by cpf vehicle
    vehicle = subprocess.Popen(
        [*CPF, "vehicle", mission, "--lockstep" if vehicle_lockstep else "--realtime",
         "--log-dir", str(logs), "--tlog-dir", str(tmp_path / "deep" / "tlogs"),
         "--report-json"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    companion = None
    try:
        assert json.loads(vehicle.stdout.readline())["ready"] is True
        companion = subprocess.Popen(
            [*CPF, "companion", "--mission", mission, "--aircraft", "1", "--autopilot",
             f"udpout://127.0.0.1:{port}", *([] if vehicle_lockstep else ["--lockstep"])],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _, c_err = companion.communicate(timeout=50)
        _, v_err = vehicle.communicate(timeout=50)
    finally:
        for p in (vehicle, companion):
            if p is not None and p.poll() is None:
                p.kill()
    assert companion.returncode == 2 and vehicle.returncode == 2, (c_err, v_err)
    v_line = [line for line in v_err.splitlines() if "lockstep mismatch" in line]
    c_line = [line for line in c_err.splitlines() if "lockstep mismatch" in line]
    assert len(v_line) == 1 and len(c_line) == 1, (c_err, v_err)
    if vehicle_lockstep:
        assert "this vehicle runs in lockstep" in v_line[0] and "--lockstep" in v_line[0]
        assert "runs in lockstep, this companion does not" in c_line[0]
    else:
        assert "this vehicle runs in real time" in v_line[0]
        assert "runs in real time, this companion is in lockstep" in c_line[0]
    result = json.loads((logs / "vehicle.json").read_text())
    assert result["outcome"] == "lockstep_mismatch"
    if vehicle_lockstep:
        assert result["frames"] == 0  # it never started
    assert (tmp_path / "deep" / "tlogs" / "autopilot_1.tlog").exists()


def test_cpf_sitl_on_clock_unix_without_gps_time_did_not_fly(tmp_path):
    r = subprocess.run([*CPF, "sitl", FIG3, "--out", str(tmp_path / "run"), "--duration", "1",
                        "--set", "session.clock=unix", "--no-plots", "--quiet"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["outcome"] == "no_clock" and "aircraft 1, 2, 3" in s["reason"]
    said = (tmp_path / "run" / "logs" / "companion_1.stderr").read_text()
    assert "waiting for a clock: clock unix" in said


def test_a_companion_told_to_wait_for_its_go_starts_nothing_when_stdin_closes(tmp_path):
    """``--wait-go`` (how cpf sitl starts its companions): without the line on stdin the
    companion binds no port, writes no status, says why and exits 1."""
    logs = tmp_path / "logs"
    r = subprocess.run([*CPF, "companion", "--mission", FIG2, "--aircraft", "1", "--autopilot",
                        "udpout://127.0.0.1:9", "--log-dir", str(logs), "--wait-go"],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60,
                       cwd=ROOT, check=False)
    assert r.returncode == 1, r.stderr
    assert "stdin closed before its go line: not started" in r.stderr
    assert not list(logs.glob("*"))


def test_a_stand_in_nobody_speaks_to_says_which_port_and_how_to_reach_it():
    """A lockstep stand-in whose companion never speaks (given ``udpin://``, it waits to be
    spoken to, as next to a real ArduPlane; the stand-in speaks only once spoken to) ends in
    a timeout whose reason names the silent aircraft, its port and the udpout URL to use;
    an aircraft whose port heard something (a stray datagram) is left out of that hint."""
    import socket

    from cpf_guidance.mission import load_mission
    from cpf_guidance.results import RunOutcome
    from cpf_guidance.runtime import StopSignals
    from cpf_guidance.session.sitl import assign_ports
    from cpf_guidance.standin.process import VehicleOptions, VehicleProcess

    m = assign_ports(load_mission(FIG3))
    vp = VehicleProcess(VehicleOptions(m, "unicycle", start_timeout_s=0.5))
    signals = StopSignals()
    try:
        port1 = m.aircraft_by_id(1).link.autopilot_port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"not mavlink", ("127.0.0.1", port1))  # aircraft 1's port heard this
        vp.run_lockstep(signals, None)
    finally:
        signals.restore()
        vp.close()
    assert vp.outcome is RunOutcome.TIMEOUT
    others = [a.id for a in m.aircraft if a.id != 1]
    ports = [m.aircraft_by_id(i).link.autopilot_port for i in others]
    assert vp.reason.startswith(f"aircraft {list(m.ids)}: no companion start (CPF_LOCKSTEP_ACK) "
                                f"within 0.5 s; nothing at all reached aircraft {others} "
                                f"(UDP {', '.join(f'127.0.0.1:{p}' for p in ports)}): ")
    assert f"--autopilot udpout://127.0.0.1:{ports[0]}" in vp.reason


@pytest.mark.parametrize("then_start", [True, False], ids=["then its START", "nothing more"])
def test_one_datagram_of_the_other_kind_before_the_start_does_not_end_the_run(then_start):
    """Before its START anyone can send a companion's identity (a forger, a stray): a
    lockstep stand-in that hears one such datagram without CPF_LOCKSTEP_ACK tells the
    sender and waits; the real companion's START then wins (the run goes on, here to the
    first frame's ack, which no one sends); with no START within MISMATCH_GRACE_S it is a
    lockstep mismatch."""
    import socket

    from cpf_guidance.mission import load_mission
    from cpf_guidance.results import RunOutcome
    from cpf_guidance.runtime import StopSignals
    from cpf_guidance.session.sitl import assign_ports
    from cpf_guidance.standin.process import MISMATCH_GRACE_S, VehicleOptions, VehicleProcess
    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.wire.lockstep import lockstep_ack
    from cpf_guidance.wire import cpfmav

    m = assign_ports(load_mission(FIG3))
    vp = VehicleProcess(VehicleOptions(m, "unicycle", start_timeout_s=MISMATCH_GRACE_S + 5.0,
                                       lockstep_timeout_s=0.5))
    signals = StopSignals()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as real:
            hb = cpfmav.MAVLink_heartbeat_message(cpfmav.MAV_TYPE_ONBOARD_CONTROLLER,
                                                  cpfmav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
            port1 = m.aircraft_by_id(1).link.autopilot_port
            forger.sendto(LinkCodec(1, 191).encode(hb), ("127.0.0.1", port1))
            if then_start:
                for a in m.aircraft:
                    real.sendto(LinkCodec(a.id, 191).encode(lockstep_ack(0, a.id, 1,
                                                                          start=True)),
                                ("127.0.0.1", a.link.autopilot_port))
            vp.run_lockstep(signals, None)
            a1 = vp.result().aircraft[1]
    finally:
        signals.restore()
        vp.close()
    assert a1.rejects.get("other_lockstep_kind") == 1, a1.rejects  # the forged heartbeat
    if then_start:
        assert vp.outcome is RunOutcome.TIMEOUT, vp.reason
        assert "no lockstep ack for t = 0 s" in vp.reason
    else:
        assert vp.outcome is RunOutcome.LOCKSTEP_MISMATCH, vp.reason
        assert vp.mismatched == {1}


def _json_line(proc: subprocess.Popen, timeout_s: float, what: str) -> dict:
    """The next line of ``proc``'s stdout as JSON, waited for at most ``timeout_s``."""
    import select

    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    assert ready, f"timed out waiting for {what}"
    line = proc.stdout.readline()
    assert line, f"{what}: stdout closed (exit status {proc.wait(30)})"
    return json.loads(line)


def _stopped(proc: subprocess.Popen, timeout_s: float = 30.0) -> tuple[str, str]:
    """SIGTERM ``proc`` if still running; its stdout and stderr once it has exited."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    return proc.communicate(timeout=timeout_s)


@pytest.mark.parametrize("then_companion", [True, False],
                         ids=["then its companion", "nothing more"])
def test_one_acked_datagram_does_not_end_a_real_time_run(ported_mission, then_companion):
    """A real-time stand-in that hears one datagram with its companion's identity carrying a
    CPF_LOCKSTEP_ACK (a forger, a stray) tells the sender and flies on: the real real-time
    companion's datagrams (without acks) clear it, and the run completes with the commands
    taken; with nothing of the real-time kind within MISMATCH_GRACE_S it is a lockstep
    mismatch (not at once)."""
    import socket

    from cpf_guidance.mission import load_mission
    from cpf_guidance.results import RunOutcome
    from cpf_guidance.runtime import StopSignals
    from cpf_guidance.standin.process import MISMATCH_GRACE_S, VehicleOptions, VehicleProcess
    from cpf_guidance.wire import cpfmav
    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.wire.lockstep import lockstep_ack, mismatch_from

    mission, port = ported_mission
    # completing needs more wall time than the grace; the mismatch must come long before
    duration_s = MISMATCH_GRACE_S + 3.0 if then_companion else 6 * MISMATCH_GRACE_S
    m = load_mission(mission, [f"session.duration_s={duration_s}"])
    vp = VehicleProcess(VehicleOptions(m, "unicycle", lockstep=False))
    signals = StopSignals()
    companion = None
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
            forger.settimeout(30.0)
            forger.sendto(LinkCodec(1, 191).encode(lockstep_ack(0, 1, 1, start=True)),
                          ("127.0.0.1", port))  # first in the stand-in's queue
            if then_companion:
                companion = subprocess.Popen(
                    [*CPF, "companion", "--mission", mission, "--aircraft", "1", "--autopilot",
                     f"udpout://127.0.0.1:{port}", "--report-json"],
                    cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                assert _json_line(companion, 120, "the companion's ready line")["ready"]
            t0 = time.monotonic()
            vp.run_realtime(signals, None)
            wall_s = time.monotonic() - t0
            told, _ = forger.recvfrom(4096)  # the sender was told, whatever came next
            a1 = vp.result().aircraft[1]
        texts = [m for m in LinkCodec(99, 191).decode_datagram(told).messages
                 if m.get_msgId() == cpfmav.MAVLINK_MSG_ID_STATUSTEXT]
        assert [mismatch_from(t) for t in texts] == [False]  # "the autopilot is real time"
        # the forged datagram (one message) is counted where a link's refusals are
        assert a1.rejects.get("other_lockstep_kind") == 1, a1.rejects
    finally:
        signals.restore()
        vp.close()
        c_err = _stopped(companion)[1] if companion is not None else ""
    if then_companion:
        assert vp.outcome is RunOutcome.COMPLETED, (vp.reason, c_err)
        assert vp.mismatched == set() and not vp._unconfirmed
        assert a1.attitude_targets > 0, c_err
        assert "lockstep mismatch" not in c_err  # the companion was told nothing
    else:
        assert vp.outcome is RunOutcome.LOCKSTEP_MISMATCH, vp.reason
        assert vp.mismatched == {1} and a1.attitude_targets == 0
        assert wall_s >= MISMATCH_GRACE_S  # ended after the grace, not at once


class _Relay:
    """A UDP hop between a companion (``udpout`` to it) and its autopilot's port, as a
    router (mavlink-router, MAVProxy) sits on an aircraft: each datagram goes on to the
    other side. Before the autopilot's datagrams numbered ``inject_at`` (from 1), it sends
    the companion ``forged`` from its own address, the autopilot's for the companion."""

    def __init__(self, autopilot_port: int, forged: bytes, inject_at: tuple[int, ...]) -> None:
        import socket
        import threading

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.autopilot = ("127.0.0.1", autopilot_port)
        self.forged, self.inject_at = forged, inject_at
        self.from_autopilot = 0
        self.injected = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        companion = None
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            if addr == self.autopilot:
                if companion is None:
                    continue
                self.from_autopilot += 1
                if self.from_autopilot in self.inject_at:
                    self.sock.sendto(self.forged, companion)
                    self.injected += 1
                self.sock.sendto(data, companion)
            else:
                companion = addr
                self.sock.sendto(data, self.autopilot)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(10)
        self.sock.close()


def test_a_forged_mismatch_text_beside_a_working_autopilot_does_not_stop_the_companion(
        tmp_path, ported_mission):
    """A real-time companion flying a real-time stand-in through a router gets a STATUSTEXT
    from the autopilot's address saying the autopilot runs in lockstep, just before the
    first telemetry and again later: telemetry follows, so the companion ignores both
    (counted, said once on stderr) and flies on past MISMATCH_GRACE_S to the end of the
    run; it stops only when told to (SIGTERM)."""
    from cpf_guidance.standin.process import MISMATCH_GRACE_S
    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.wire.lockstep import mismatch_text

    mission, port = ported_mission
    logs = tmp_path / "logs"
    vehicle = subprocess.Popen(
        [*CPF, "vehicle", mission, "--realtime", "--wait-companions", "--model", "unicycle",
         "--set", f"session.duration_s={MISMATCH_GRACE_S + 3.0}", "--log-dir", str(logs),
         "--report-json"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    companion = relay = None
    try:
        assert _json_line(vehicle, 120, "the vehicle's ready line")["ready"] is True
        relay = _Relay(port, LinkCodec(1, 1).encode(mismatch_text(True)), inject_at=(1, 50))
        companion = subprocess.Popen(
            [*CPF, "companion", "--mission", mission, "--aircraft", "1", "--autopilot",
             f"udpout://127.0.0.1:{relay.port}", "--log-dir", str(logs)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # the vehicle's clock starts at the companion's first datagram and the first forged
        # text goes just before its first telemetry: the run's end is more than the grace
        # after that text
        _, v_err = vehicle.communicate(timeout=300)
        assert vehicle.returncode == 0, v_err
        assert companion.poll() is None, companion.communicate(timeout=30)[1]
        _, c_err = _stopped(companion)
    finally:
        for p in (vehicle, companion):
            if p is not None and p.poll() is None:
                p.kill()
        if relay is not None:
            relay.close()
    assert companion.returncode == 0, c_err
    assert relay.injected == 2
    result = json.loads((logs / "companion_1.json").read_text())
    assert result["final"] is True and result["stopped_by"] == f"signal {int(signal.SIGTERM)}"
    assert result["companion"]["mismatch_texts_ignored"] == 2
    assert result["companion"]["steps"] > 0
    ignored = [line for line in c_err.splitlines() if "ignored a lockstep mismatch text" in line]
    assert len(ignored) == 1 and "runs in lockstep" in ignored[0], c_err
    assert "lockstep mismatch: the autopilot stand-in runs" not in c_err
    v = json.loads((logs / "vehicle.json").read_text())
    assert v["outcome"] == "completed" and v["aircraft"]["1"]["attitude_targets"] > 0


@pytest.mark.parametrize("lockstep", [False, True], ids=["real time", "lockstep"])
def test_one_mismatch_text_alone_never_stops_a_companion(tmp_path, ported_mission, lockstep):
    """A companion whose autopilot has sent no telemetry yet (a real ArduPilot not answering
    its stream requests yet, a lockstep stand-in waiting for the other companions) gets one
    mismatch text, forged or stray, and nothing more: it keeps asking its autopilot past
    MISMATCH_GRACE_S (a genuine stand-in would have answered its later datagrams with the
    text again) and stops only when told to."""
    import socket

    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.wire.lockstep import MISMATCH_GRACE_S, mismatch_text

    mission, _ = ported_mission
    logs = tmp_path / "logs"
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.bind(("127.0.0.1", 0))
    companion = subprocess.Popen(
        [*CPF, "companion", "--mission", mission, "--aircraft", "1", "--autopilot",
         f"udpout://127.0.0.1:{ap.getsockname()[1]}", "--log-dir", str(logs),
         *(["--lockstep"] if lockstep else [])],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ap.settimeout(120)
        _, sender = ap.recvfrom(4096)  # its first datagram (stream requests, START)
        ap.sendto(LinkCodec(1, 1).encode(mismatch_text(not lockstep)), sender)
        told = time.monotonic()
        ap.settimeout(1.0)
        after_grace = 0  # its datagrams once the grace is over (it asks again every 2 s)
        while after_grace < 2:
            assert companion.poll() is None, companion.communicate(timeout=30)[1]
            assert time.monotonic() - told < 120, "the companion went silent"
            try:
                ap.recvfrom(4096)
            except TimeoutError:
                continue
            if time.monotonic() - told > MISMATCH_GRACE_S + 0.5:
                after_grace += 1
        assert companion.poll() is None, companion.communicate(timeout=30)[1]
        _, err = _stopped(companion)
    finally:
        if companion.poll() is None:
            companion.kill()
        ap.close()
    assert companion.returncode == 0, err
    assert "lockstep mismatch" not in err
    result = json.loads((logs / "companion_1.json").read_text())
    assert result["stopped_by"] == f"signal {int(signal.SIGTERM)}"
    assert result["companion"]["mismatch_texts_ignored"] == 0  # no telemetry ever came
