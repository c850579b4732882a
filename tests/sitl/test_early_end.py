"""Every early end of a lockstep session still writes summary.json with its outcome and
reason: the vehicle's lockstep timeout before the first frame and after one frame (a
companion link that dies for good, made by the test hook of wire/drops.py), the session's
own wall-time limit, and a companion process that dies."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from sitl_helpers import FIG3, ROOT, sigkill_when_ready, wait_no_processes

from cpf_guidance.wire.drops import ENV
from cpf_guidance.mission import load_mission, parse_mission
from cpf_guidance.session.sitl import SessionOptions, run_session

SHORT = ["coordination.mu_m=0.01", "session.duration_s=2"]
#: the vehicle's lockstep timeout here (default 10 s): long enough for eight resends
LOCKSTEP_TIMEOUT_S = 5.0


@pytest.mark.parametrize(("plan", "frames"), [("telemetry:1:1+", 0), ("telemetry:1:2+", 1)])
def test_a_companion_link_that_dies_ends_in_a_timeout_with_a_summary(tmp_path, monkeypatch,
                                                                     plan, frames):
    monkeypatch.setenv(ENV, plan)
    s = run_session(SessionOptions(load_mission(FIG3, SHORT), tmp_path / "run", plots=False,
                                   lockstep_timeout_s=LOCKSTEP_TIMEOUT_S))
    t_s = frames * 0.01
    assert s["outcome"] == "timeout", s["reason"]  # the reason names a child that died
    assert s["reason"] == f"aircraft [1]: no lockstep ack for t = {t_s:g} s within 5 s"
    on_disk = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert on_disk["outcome"] == "timeout" and on_disk["reason"] == s["reason"]
    sess = s["session"]
    assert sess["frames"] == frames
    assert sess["test_drops"]["telemetry:1"] == sess["vehicle"]["1"]["retransmissions"] + 1
    # 50 ms doubling to 1 s: resent at 0.05, 0.15, 0.35, 0.75, 1.55, 2.55, 3.55, 4.55 s;
    # a busy machine may wake the stand-in late for the last ones
    assert sess["vehicle"]["1"]["retransmissions"] >= 6


def test_the_sessions_wall_time_limit_writes_a_summary(tmp_path, monkeypatch):
    monkeypatch.setenv(ENV, "telemetry:2:1+")
    s = run_session(SessionOptions(load_mission(FIG3, SHORT), tmp_path / "run", plots=False,
                                   timeout_s=3.0))
    assert s["outcome"] == "timeout" and s["reason"] == "session wall-time limit of 3 s"
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["outcome"] == "timeout"


def test_a_companion_that_dies_writes_a_summary(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out",
                             str(out), "--no-plots", "--quiet", "--set", "coordination.mu_m=0.01",
                             "--set", "session.duration_s=600"], cwd=ROOT,
                            env={k: v for k, v in os.environ.items() if k != ENV})
    assert sigkill_when_ready(proc, out / "logs" / "status_2.rec", out,
                              lambda cmd: " companion " in cmd and "--aircraft 2 " in cmd) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "child_died"
    assert s["reason"].startswith("companion_2 exited with code -9")


def test_a_vehicle_that_dies_before_it_is_ready_ends_the_session_and_its_waiting_companions(
        tmp_path):
    """The companions start with the vehicle process and wait for its readiness: a vehicle
    that exits first (here: a model it does not know) ends the session (child_died, with a
    summary), and no companion ever bound a port or outlives it."""
    out = tmp_path / "run"
    s = run_session(SessionOptions(load_mission(FIG3, SHORT), out, plots=False,
                                   model="no_such_model"))
    assert s["outcome"] == "child_died"
    assert s["reason"].startswith("vehicle process exited with code 2 before it was ready")
    assert json.loads((out / "summary.json").read_text())["outcome"] == "child_died"
    assert not list((out / "logs").glob("status_*.rec"))
    assert set(s["session"]["exit_codes"]) == {"vehicle", "companion_1", "companion_2",
                                               "companion_3"}
    assert wait_no_processes(str(out)) == []


@pytest.mark.parametrize("which", ["link.autopilot_port", "link.coordination_port"])
def test_a_port_taken_before_its_child_binds_it_starts_the_session_again(tmp_path, monkeypatch,
                                                                         capfd, which):
    """A port the session picked, taken by another program before the vehicle (autopilot
    port) or a companion (coordination port) binds it: that child exits, the session stops
    the others and starts again on fresh ports; the run completes and says why it started
    twice. (The test makes the first pick hand out a port it holds itself.)"""
    import socket

    from cpf_guidance.session import sitl

    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 0))
    held = holder.getsockname()[1]
    real = sitl.assign_ports
    calls = []

    def first_pick_hands_out_the_held_port(mission, host="127.0.0.1"):
        picked = real(mission, host)
        calls.append(picked)
        if len(calls) > 1:
            return picked
        data = picked.model_dump(mode="json", by_alias=True)
        data["aircraft"][0]["link"][which.split(".")[1]] = held
        return parse_mission(data, "session mission")

    monkeypatch.setattr(sitl, "assign_ports", first_pick_hands_out_the_held_port)
    try:
        s = run_session(SessionOptions(load_mission(FIG3, SHORT), tmp_path / "run", plots=False))
    finally:
        holder.close()
    assert s["outcome"] == "completed", s["reason"]
    assert len(calls) == 2  # picked twice: the second start's ports are fresh ones
    ports = s["session"]["ports"]
    assert held not in {p for a in ports.values() for p in a.values()}
    assert f"sitl: UDP port {held} was taken by another program" in capfd.readouterr().err
    assert s["session"]["frames"] == 200  # 2 s at 100 Hz: the second start flew it all
