"""``cpf companion`` on its own against an autopilot that is not ours to control (drop-in use)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

from sitl_helpers import ROOT

from cpf_guidance.link.codec import LinkCodec
from cpf_guidance.link.udp import DatagramSocket, find_free_udp_ports
from cpf_guidance.mission import load_mission
from cpf_guidance.sim.standin import build_standin
from cpf_guidance.simulate import make_unicycle_team

FIG2 = str(ROOT / "mission_configs" / "paper_fig2.yaml")


def test_companion_listens_engages_declares_a_silent_autopilot_lost_and_resumes(tmp_path):
    """The companion listens (udpin) like next to a real ArduPlane; a stand-in flown by the
    test streams at 50 Hz of the wall clock, falls silent for 1.5 s, then streams again. The
    companion asks for the streams, commands roll at the guidance rate, declares the autopilot
    lost after 1 s of silence, and commands again once telemetry is back."""
    m = load_mission(FIG2, ["guidance.rate_hz=50"])
    (port,) = find_free_udp_ports(1)
    logs = tmp_path / "logs"
    comp = subprocess.Popen(
        [sys.executable, "-m", "cpf_guidance", "companion", "--mission", FIG2, "--set",
         "guidance.rate_hz=50", "--aircraft", "1", "--autopilot", f"udpin://127.0.0.1:{port}",
         "--log-dir", str(logs)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    vehicle = make_unicycle_team(m)[1]
    standin = build_standin(m, 1, vehicle)
    codec = LinkCodec(1, 1)
    sock = DatagramSocket.bind(("127.0.0.1", 0))
    rolls = {"before": 0, "silent": 0, "after": 0}
    try:
        time.sleep(1.5)  # the companion starts listening
        frame = m.frame_us
        wall0 = time.monotonic()
        k = 0
        while k * frame < 5_000_000:
            t_us = k * frame
            phase = "before" if t_us < 2_000_000 else "silent" if t_us < 3_500_000 else "after"
            inbound = []
            for data, _ in sock.recv_all():
                inbound += codec.decode_datagram(data).messages
            rolls[phase] += sum(1 for x in inbound if x.get_type() == "SET_ATTITUDE_TARGET")
            telemetry = standin.telemetry(t_us)
            replies = standin.command(t_us, inbound)
            if phase != "silent":
                sock.sendto(b"".join(codec.encode(x) for x in replies + telemetry),
                            ("127.0.0.1", port))
            standin.advance(frame)
            k += 1
            time.sleep(max(0.0, wall0 + k * frame / 1e6 - time.monotonic()))
    finally:
        comp.send_signal(signal.SIGTERM)
        comp.wait(20)
        sock.close()
    assert comp.returncode == 0, comp.stderr.read().decode()
    r = json.loads((logs / "companion_1.json").read_text())
    assert rolls["before"] > 50 and rolls["after"] > 30 and rolls["silent"] <= 2
    assert len(r["extra"]["autopilot_lost_s"]) == 1 and len(r["extra"]["autopilot_back_s"]) == 1
    assert 2.9 < r["extra"]["autopilot_lost_s"][0] < 3.4  # 1 s (+ a loop tick) after 2 s
    assert r["extra"]["autopilot_back_s"][0] == 3.5
    assert r["state"] == "engaged" and r["companion"]["clock_backwards"] == 0
    acks = r["companion"]["acks"]
    assert acks.get("511:0", 0) >= 6  # the stream requests were accepted
