"""An independent MAVLink client (MAVProxy, headless) attached to a stand-in during a session."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sitl_helpers import FIG3, read_tlog

from cpf_guidance.wire.udp import find_free_udp_ports
from cpf_guidance.mission import load_mission
from cpf_guidance.session.sitl import SessionOptions, run_session

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which(
    "mavproxy.py")


def _gpi_sources(gcs_log: Path) -> list[int]:
    """The system id of every GLOBAL_POSITION_INT in MAVProxy's log."""
    return [m.get_srcSystem() for _, m in read_tlog(gcs_log)
            if m.get_type() == "GLOBAL_POSITION_INT"]


def _logged_enough(gcs_log: Path, out_txt: Path) -> bool:
    """MAVProxy said it saw aircraft 1 in GUIDED and logged more than 100 positions of it
    and positions of all three (its log read while it is written: a frame cut short is not
    yet enough)."""
    text = out_txt.read_text(errors="replace")
    if not all(s in text for s in ("Detected vehicle 1:1 on link 0", "online system 1",
                                   "Mode GUIDED")):
        return False
    try:
        src = _gpi_sources(gcs_log)
    except (OSError, AssertionError):
        return False
    return set(src) == {1, 2, 3} and src.count(1) > 100


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install MAVProxy)")
def test_mavproxy_sees_fixed_wings_in_guided_and_logs_their_telemetry(tmp_path):
    (port,) = find_free_udp_ports(1)
    gcs_log = tmp_path / "gcs.tlog"
    out_txt = tmp_path / "mavproxy.out"
    with open(out_txt, "wb") as fh:
        mp = subprocess.Popen(
            ["timeout", "-s", "INT", "60", sys.executable, MAVPROXY,
             f"--master=udpin:127.0.0.1:{port}", "--daemon", f"--state-basedir={tmp_path}",
             f"--logfile={gcs_log}", "--default-modules=link,log", "--cmd=set heartbeat 0"],
            stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=tmp_path,
            start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while b"Waiting for heartbeat" not in out_txt.read_bytes():
            assert mp.poll() is None and time.monotonic() < deadline, out_txt.read_text()
            time.sleep(0.1)
        m = load_mission(FIG3, ["session.duration_s=10"])
        s = run_session(SessionOptions(m, tmp_path / "run", plots=False,
                                       gcs=(f"udpout:127.0.0.1:{port}",)))
        assert s["outcome"] == "completed"
        # MAVProxy reads and logs at its own pace: stop it once it has logged what the
        # assertions below look for (a busy machine may keep it behind the session)
        deadline = time.monotonic() + 60
        while not _logged_enough(gcs_log, out_txt):
            assert mp.poll() is None and time.monotonic() < deadline, out_txt.read_text()
            time.sleep(0.1)
    finally:
        if mp.poll() is None:
            os.killpg(mp.pid, signal.SIGINT)
        try:
            mp.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(mp.pid, signal.SIGKILL)
            mp.wait()
    text = out_txt.read_text(errors="replace")
    assert "Detected vehicle 1:1 on link 0" in text and "online system 1" in text, text
    assert "Mode GUIDED" in text, text  # ArduPlane's mode 15: MAVProxy took it for a plane
    msgs = read_tlog(gcs_log)
    hb = [m for _, m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert hb and all(h.type == 1 and h.autopilot == 3 and h.custom_mode == 15 for h in hb)
    gpi = [m for _, m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    assert {m.get_srcSystem() for m in gpi} == {1, 2, 3}
    assert len([m for m in gpi if m.get_srcSystem() == 1]) > 100
    # a mirror gets telemetry only: the acks belong to the companion's link
    assert not [m for _, m in msgs if m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == 1]
