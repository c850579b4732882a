"""``cpf companion`` over a byte stream: TCP to a server that plays the autopilot, and a
serial port through a pseudo-terminal pair; real bytes, frames split at random points,
garbage between them, and a GCS's traffic routed to the companion's link."""

from __future__ import annotations

import json
import os
import random
import select
import signal
import socket
import subprocess
import sys
import time
import tty

import pytest
from sitl_helpers import ROOT

from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.mission import load_mission
from cpf_guidance.standin.aircraft import build_standin
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team

FIG2 = str(ROOT / "mission_configs" / "paper_fig2.yaml")
FRAMES = 240  # 12 s at 20 Hz
CUT_AT = 120  # TCP: the autopilot's side drops the connection after this frame


class Tcp:
    def __init__(self) -> None:
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.srv.settimeout(20.0)
        self.url = f"tcp://127.0.0.1:{self.srv.getsockname()[1]}"
        self.conn: socket.socket | None = None

    def accept(self) -> None:
        self.conn, _ = self.srv.accept()
        self.conn.setblocking(False)

    def fileno(self) -> int:
        assert self.conn is not None
        return self.conn.fileno()

    def read(self) -> bytes:
        assert self.conn is not None
        try:
            return self.conn.recv(65536)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> None:
        assert self.conn is not None
        self.conn.setblocking(True)
        self.conn.sendall(data)
        self.conn.setblocking(False)

    def drop(self) -> None:
        assert self.conn is not None
        self.conn.close()
        self.conn = None

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.srv.close()


class Pty:
    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line editing even before pyserial configures it
        os.set_blocking(self.master, False)
        self.url = f"serial://{os.ttyname(self.slave)}:115200"

    def accept(self) -> None:
        pass  # the companion opens the slave side by itself

    def fileno(self) -> int:
        return self.master

    def read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.master, view)
            except BlockingIOError:
                select.select([], [self.master], [], 1.0)
                continue
            view = view[n:]

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("transport", ["tcp", "serial"])
def test_companion_flies_over_a_byte_stream(tmp_path, transport):
    """The test plays ArduPlane frame by frame (an ArduPlane-like stand-in on a unicycle):
    telemetry written in random pieces with junk between frames, a GCS's COMMAND_LONG to
    component 0 and the autopilot's COMMAND_ACK to that GCS every 25 frames (ArduPilot routes
    both to every link). The companion asks for its streams, engages, sends a roll for every
    frame; the GCS traffic is counted as not for it, not as rejects; over TCP it reconnects
    after the autopilot's side drops the connection and flies on."""
    m = load_mission(FIG2)
    end = Tcp() if transport == "tcp" else Pty()
    logs = tmp_path / "logs"
    comp = subprocess.Popen(
        [sys.executable, "-m", "cpf_guidance", "companion", "--mission", FIG2, "--aircraft",
         "1", "--autopilot", end.url, "--log-dir", str(logs)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    vehicle = make_unicycle_team(m)[1]
    standin = build_standin(m, 1, vehicle)
    autopilot, gcs = LinkCodec(1, 1), LinkCodec(255, 190)
    rx = LinkCodec(1, 1)
    rnd = random.Random(7)
    rolls_at: dict[int, int] = {}  # frame → SET_ATTITUDE_TARGET count
    gcs_sent = 0
    inbound: list = []

    def read_for(deadline: float, want_ms: int | None) -> bool:
        """Decode what the companion sent until a roll for ``want_ms`` arrived (None: until
        anything arrived), or the deadline."""
        while time.monotonic() < deadline:
            ready, _, _ = select.select([end], [], [], 0.05)
            if not ready:
                continue
            for msg in rx.decode_stream(end.read()).messages:
                inbound.append(msg)
                if msg.get_type() == "SET_ATTITUDE_TARGET":
                    rolls_at[msg.time_boot_ms] = rolls_at.get(msg.time_boot_ms, 0) + 1
            if (want_ms in rolls_at) if want_ms is not None else inbound:
                return True
        return False

    try:
        end.accept()
        read_for(time.monotonic() + 30.0, None)  # its stream requests: the link is up
        assert inbound, comp.stderr.read1().decode() if comp.poll() is not None else "silent"
        frame = m.frame_us
        replies: list = []
        misses = 0
        for k in range(FRAMES):
            t_us = k * frame
            if transport == "tcp" and k == CUT_AT:
                end.drop()  # the router restarts: the companion must come back by itself
                end.accept()
            frames = [autopilot.encode(x) for x in replies + standin.telemetry(t_us)]
            if k % 25 == 0:
                frames.append(gcs.encode(cpfmav.MAVLink_command_long_message(
                    1, 0, cpfmav.MAV_CMD_DO_SET_SERVO, 0, 9, 1500, 0, 0, 0, 0, 0)))
                frames.append(autopilot.encode(cpfmav.MAVLink_command_ack_message(
                    cpfmav.MAV_CMD_DO_SET_SERVO, 0, 0, 0, 255, 190)))
                gcs_sent += 1
            data = b"".join(f + (b"\x00junk\x13" if rnd.random() < 0.3 else b"")
                            for f in frames)
            i = 0
            while i < len(data):
                n = rnd.randint(1, 200)
                end.write(data[i:i + n])
                i += n
            waited = 10 < k and k != CUT_AT
            if not read_for(time.monotonic() + (20.0 if waited else 1.0), t_us // 1000) \
                    and waited:
                misses += 1
                if misses > 3:
                    break  # the companion stopped answering: the asserts below say how
            replies = standin.command(t_us, inbound)
            inbound.clear()
            standin.advance(frame)
    finally:
        comp.send_signal(signal.SIGTERM)
        try:
            comp.wait(20)
        finally:
            end.close()
    assert comp.returncode == 0, comp.stderr.read().decode()
    r = json.loads((logs / "companion_1.json").read_text())
    link = r["autopilot_link"]
    # every frame from the 11th on got its roll (the engagement takes the first few)
    flown = [k for k in range(11, FRAMES) if rolls_at.get(k * m.frame_us // 1000)]
    missing = sorted(set(range(11, FRAMES)) - set(flown))
    if transport == "tcp":
        assert all(CUT_AT <= k < CUT_AT + 10 for k in missing), missing
        assert link["stream"] == {"opens": 2, "failures": 1}
    else:
        assert missing == []
    assert link["not_for_us"] == {"COMMAND_LONG": gcs_sent, "COMMAND_ACK": gcs_sent}
    assert set(link["rejects"]) <= {"junk"} and link["rejects"]["junk"] > 10
    assert r["totals"]["messages_rejected"] == 0
    acks = r["companion"]["acks"]
    assert acks.get("511:0", 0) >= 6 and acks.get("43000:0", 0) >= 1
    assert f"{cpfmav.MAV_CMD_DO_SET_SERVO}:0" not in acks  # the GCS's ack is not ours
    assert r["state"] == "engaged"
