"""A drop-in companion loads only what a companion computer needs: never the simulator's,
the plots' or the campaigns' libraries (the base install has none of them)."""

from __future__ import annotations

import re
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
HEAVY = ("jsbsim", "matplotlib", "pandas", "pyarrow", "dask", "distributed", "tqdm",
         "pymavlink", "scipy")


def test_an_engaged_companion_imports_none_of_the_simulation_libraries(tmp_path):
    """``python -X importtime`` lists every module the process imported, lazily or not, from
    start to exit; the companion flies a stand-in until it has sent 20 roll commands."""
    m = load_mission(FIG2)
    (port,) = find_free_udp_ports(1)
    comp = subprocess.Popen(
        [sys.executable, "-X", "importtime", "-m", "cpf_guidance", "companion", "--mission",
         FIG2, "--aircraft", "1", "--autopilot", f"udpin://127.0.0.1:{port}",
         "--log-dir", str(tmp_path / "logs")], cwd=ROOT, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE)
    standin = build_standin(m, 1, make_unicycle_team(m)[1])
    codec = LinkCodec(1, 1)
    sock = DatagramSocket.bind(("127.0.0.1", 0))
    rolls, t_us = 0, 0
    deadline = time.monotonic() + 120.0
    try:
        while rolls < 20:
            assert time.monotonic() < deadline and comp.poll() is None, "companion never flew"
            inbound = [x for data, _ in sock.recv_all()
                       for x in codec.decode_datagram(data).messages]
            rolls += sum(1 for x in inbound if x.get_type() == "SET_ATTITUDE_TARGET")
            out = standin.command(t_us, inbound) + standin.telemetry(t_us)
            sock.sendto(b"".join(codec.encode(x) for x in out), ("127.0.0.1", port))
            standin.advance(m.frame_us)
            t_us += m.frame_us
            time.sleep(m.frame_us / 1e6)  # paces the stand-in like an autopilot's stream
    finally:
        comp.send_signal(signal.SIGTERM)
        _, err = comp.communicate(timeout=60)
        sock.close()
    assert comp.returncode == 0, err.decode()[-2000:]
    imported = {mo.group(1).split(".")[0] for mo in
                re.finditer(r"^import time:\s+\d+ \|\s+\d+ \|\s*(\S+)", err.decode(), re.M)}
    assert "cpf_guidance" in imported and "numpy" in imported  # the listing is complete
    assert sorted(imported & set(HEAVY)) == []
