"""``cpf companion`` on its own against an autopilot that is not ours to control (drop-in use)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

from sitl_helpers import ROOT

from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.wire.udp import DatagramSocket, find_free_udp_ports
from cpf_guidance.mission import load_mission
from cpf_guidance.standin.aircraft import build_standin
from cpf_guidance.vehicles.unicycle_vehicle import make_unicycle_team

FIG2 = str(ROOT / "mission_configs" / "paper_fig2.yaml")


def test_companion_listens_engages_declares_a_silent_autopilot_lost_and_resumes(tmp_path):
    """The companion listens (udpin) like next to a real ArduPlane; a stand-in flown by the
    test streams at 50 Hz of the wall clock from the start (a real autopilot does not wait for
    its companion), until the companion has commanded for 2 s of autopilot time; then it falls
    silent for 2 s, then streams again. The companion asks for the streams, commands roll at
    the guidance rate, declares the autopilot lost after 1 s of silence, and commands again
    once telemetry is back. The phases follow what the companion did, never how fast this
    machine is: a slow start-up only shifts them."""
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
    frame = m.frame_us
    first_roll_us = quiet_us = back_us = None
    deadline = time.monotonic() + 120.0  # generous bound on the whole exchange
    try:
        wall0 = time.monotonic()
        k = 0
        while True:
            assert time.monotonic() < deadline, f"companion never got through: {rolls}"
            t_us = k * frame
            if quiet_us is None and first_roll_us is not None \
                    and t_us >= first_roll_us + 2_000_000 and rolls["before"] > 50:
                quiet_us = t_us
            if back_us is None and quiet_us is not None and t_us >= quiet_us + 2_000_000:
                back_us = t_us
            phase = "before" if quiet_us is None else "silent" if back_us is None else "after"
            if back_us is not None and t_us >= back_us + 1_500_000 and rolls["after"] > 30:
                break
            inbound = []
            for data, _ in sock.recv_all():
                inbound += codec.decode_datagram(data).messages
            n_roll = sum(1 for x in inbound if x.get_type() == "SET_ATTITUDE_TARGET")
            rolls[phase] += n_roll
            if n_roll and first_roll_us is None:
                first_roll_us = t_us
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
        comp.wait(60)
        sock.close()
    assert comp.returncode == 0, comp.stderr.read().decode()
    r = json.loads((logs / "companion_1.json").read_text())
    # a roll command answering the last telemetry before the silence may arrive in it
    assert rolls["silent"] <= 2, rolls
    assert len(r["extra"]["autopilot_lost_s"]) == 1 and len(r["extra"]["autopilot_back_s"]) == 1
    lost_s, back_s = r["extra"]["autopilot_lost_s"][0], r["extra"]["autopilot_back_s"][0]
    # lost 1 s after the last telemetry (stamped on the autopilot's clock extrapolated by the
    # wall clock), before the silence ends; back at the first telemetry after it, exactly
    assert quiet_us / 1e6 + 1.0 - 0.05 <= lost_s < back_us / 1e6, (lost_s, quiet_us, back_us)
    assert back_s == back_us / 1e6
    assert r["state"] == "engaged" and r["companion"]["clock_backwards"] == 0
    acks = r["companion"]["acks"]
    assert acks.get("511:0", 0) >= 6  # the stream requests were accepted
