"""How a session with real ArduPlane ends when ArduPlane will not fly: arming refused (the
reason is ArduPlane's own text) and an ArduPlane process that dies. Skipped unless
CPF_ARDUPLANE names the binary."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from arduplane_helpers import BINARY, ROOT, mission_file, needs_arduplane, wait_no_processes
from sitl_helpers import sigkill_when_ready

from cpf_guidance.mission import load_mission
from cpf_guidance.session.arduplane import ArduPlaneOptions, Physics, run_arduplane_session

pytestmark = needs_arduplane


def test_arming_refused_ends_the_run_with_arduplanes_reason(tmp_path):
    # a parameter file of the user's that keeps the (simulated) safety switch on
    safety = tmp_path / "safety.parm"
    safety.write_text("BRD_SAFETY_DEFLT 1\n")
    out = tmp_path / "run"
    s = run_arduplane_session(ArduPlaneOptions(
        load_mission(mission_file(tmp_path, aircraft=1)), out, Path(BINARY), Physics.BUILTIN,
        defaults=safety,
        plots=False, boot_timeout_s=40.0))
    assert s["outcome"] == "timeout", s["reason"]
    assert s["reason"].startswith("aircraft 1: ArduPlane refused to arm for 40 s: ")
    assert s["reason"].endswith("Hardware safety switch")
    assert json.loads((out / "summary.json").read_text())["reason"] == s["reason"]
    assert wait_no_processes(str(out), timeout_s=10.0) == []


def test_an_arduplane_that_dies_ends_the_run(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "cpf_guidance", "sitl",
                             str(mission_file(tmp_path, aircraft=1)), "--autopilot", "arduplane",
                             "--physics", "builtin", "--out", str(out), "--no-plots", "--quiet"],
                            cwd=ROOT,
                            stderr=subprocess.PIPE, text=True)
    # the companion starts once ArduPlane's heartbeat has come: ArduPlane is up
    assert sigkill_when_ready(proc, out / "logs" / "companion_1.stderr", out,
                              lambda cmd: "--model plane" in cmd) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "child_died"
    assert s["reason"].startswith("arduplane_1 exited with code -9")
    assert wait_no_processes(str(out), timeout_s=10.0) == []
