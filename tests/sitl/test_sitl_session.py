"""The multi-process SITL session: same numbers as in-process, deterministic, complete run folder."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from sitl_helpers import FIG3, ROOT, processes_mentioning, read_tlog

from cpf_guidance.mission import load_mission
from cpf_guidance.session.runfolder import read_events
from cpf_guidance.session.inprocess import run_inprocess
from cpf_guidance.session.sitl import SessionOptions, run_session

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share the two lockstep sessions and their reference (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_sitl_session")

FIG3_6S = ["coordination.mu_m=0.01", "session.duration_s=6"]


@pytest.fixture(scope="module")
def fig3_sessions(tmp_path_factory):
    """Two lockstep sessions and the in-process autopilot road, same mission and seed (and
    the same signing key and epoch: the signatures are in the tlogs)."""
    from cpf_guidance.wire.signing import write_key

    base = tmp_path_factory.mktemp("fig3")
    write_key(base / "mission.key")
    m = load_mission(FIG3, [*FIG3_6S, f"security.key_file={base / 'mission.key'}",
                            "security.signing_epoch_unix_s=1750000000"])
    runs = [run_session(SessionOptions(m, base / f"sitl{k}", plots=k == 0)) for k in (0, 1)]
    ref, _ = run_inprocess(m, "unicycle", base / "inproc", plots=False, road="autopilot")
    return base, runs, ref


def test_sitl_converges_and_equals_the_inprocess_autopilot_road(fig3_sessions):
    base, (s, _), ref = fig3_sessions
    assert s["outcome"] == "completed" and s["transport"] == "udp" and ref["transport"] == "inproc"
    assert s["formation"]["theta_spread_m"] < 0.05  # the team converged
    assert s["formation"]["theta_settle_time_s"] is not None
    # bit-identical: same aircraft entries, formation figures, events, time series
    assert s["aircraft"] == ref["aircraft"]
    assert s["formation"] == ref["formation"]
    assert s["periodic_equivalent_updates"] == ref["periodic_equivalent_updates"] == 600
    assert read_events(base / "sitl0") == read_events(base / "inproc")
    assert (base / "sitl0" / "events.csv").read_text() == (base / "inproc" / "events.csv").read_text()
    assert (base / "sitl0" / "timeseries.csv").read_bytes() == \
        (base / "inproc" / "timeseries.csv").read_bytes()
    sess = s["session"]
    assert sess["late_coordination"] == 0 and sess["missing"] == {}
    assert set(sess["exit_codes"].values()) == {0}
    assert all(a["messages_received"] > 0 for a in s["aircraft"])


def test_lockstep_is_deterministic(fig3_sessions):
    base, (a, b), _ = fig3_sessions
    strip = ("wall_s", "real_time_factor", "session")
    assert {k: v for k, v in a.items() if k not in strip} == \
        {k: v for k, v in b.items() if k not in strip}
    for name in ("events.csv", "timeseries.csv"):
        assert (base / "sitl0" / name).read_bytes() == (base / "sitl1" / name).read_bytes()
    # every link's log too, frame for frame (sim-time stamps, ports aside: none in frames)
    for t in sorted((base / "sitl0" / "tlogs").glob("*.tlog")):
        assert t.read_bytes() == (base / "sitl1" / "tlogs" / t.name).read_bytes(), t.name


def test_run_folder_holds_plots_tlogs_and_the_session_mission(fig3_sessions):
    base, _, _ = fig3_sessions
    run = base / "sitl0"
    assert {"trajectories.png", "coordination.png", "events.png"} <= {
        p.name for p in (run / "plots").iterdir()}
    names = {p.name for p in (run / "tlogs").iterdir()}
    assert names == {f"{k}_{i}.tlog" for k in ("autopilot", "coord") for i in (1, 2, 3)}
    sm = load_mission(run / "session_mission.yaml")
    ports = [p for a in sm.aircraft for p in (a.link.autopilot_port, a.link.coordination_port)]
    assert len(set(ports)) == 6 and all(ports)
    # the autopilot link of aircraft 1: its telemetry, the companion's commands and acks
    msgs = read_tlog(run / "tlogs" / "autopilot_1.tlog")
    types = {m.get_type() for _, m in msgs}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SET_ATTITUDE_TARGET",
            "COMMAND_LONG", "COMMAND_INT", "COMMAND_ACK", "CPF_LOCKSTEP_ACK"} <= types
    stamps = [t for t, _ in msgs]
    assert stamps == sorted(stamps) and stamps[-1] < 6_000_000
    coord = read_tlog(run / "tlogs" / "coord_2.tlog")
    assert {m.get_type() for _, m in coord} == {"CPF_EVENT", "CPF_COORD_SEQ"}
    assert {m.get_srcSystem() for _, m in coord} == {1, 2}  # 2's neighbour is 1 only


def test_mavlogdump_reads_every_tlog_of_a_run(fig3_sessions):
    base, _, _ = fig3_sessions
    tlogs = sorted((base / "sitl0" / "tlogs").glob("*.tlog"))
    tool = str(ROOT / "tools" / "mavlogdump_cpf.py")
    # every reader at once (each is a process of its own): the project's wrapper for each
    # tlog, and pymavlink's own mavlogdump (no dialect), which reads them too
    cmds = [[sys.executable, tool, "--types", "CPF_EVENT,CPF_LOCKSTEP_ACK,GLOBAL_POSITION_INT",
             str(t)] for t in tlogs]
    cmds.append([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                 "GLOBAL_POSITION_INT", str(tlogs[0])])
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for c in cmds]
    outs = []
    try:
        for p in procs:
            out, err = p.communicate(timeout=120)
            outs.append((p.returncode, out, err))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for t, (code, out, err) in zip(tlogs, outs):
        assert code == 0, err
        if t.name.startswith("autopilot"):
            assert "GLOBAL_POSITION_INT" in out and "CPF_LOCKSTEP_ACK" in out
        else:
            assert "CPF_EVENT {time_usec" in out and "theta" in out
    code, out, err = outs[-1]
    assert code == 0 and "GLOBAL_POSITION_INT" in out, err


def test_no_process_left_after_a_session(fig3_sessions):
    base, _, _ = fig3_sessions
    assert processes_mentioning(str(base)) == []


def test_cli_sitl_exit_codes_and_summary(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out", str(out),
                        "--duration", "1", "--seed", "5", "--no-plots", "--progress"],
                       capture_output=True, text=True, check=False, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "sitl: t =" in r.stderr and "real time" in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["seed"] == 5 and s["transport"] == "udp" and s["duration_s"] == pytest.approx(1.0)
    bad = subprocess.run([sys.executable, "-m", "cpf_guidance", "sitl", FIG3, "--out",
                          str(tmp_path / "x"), "--set", "guidance.rate_hz=-1"],
                         capture_output=True, text=True, check=False, timeout=60, cwd=ROOT)
    assert bad.returncode == 2 and "guidance.rate_hz" in bad.stderr


def test_jsbsim_session_on_the_default_mission_equals_cpf_simulate(tmp_path):
    """The shipped default mission (three cpfuav on JSBSim, 20 Hz): the SITL session and the
    in-process run (autopilot road, cpf simulate's default for JSBSim) agree bit for bit."""
    from cpf_guidance.mission import default_mission_path

    m = load_mission(default_mission_path(), ["session.duration_s=5"])
    s = run_session(SessionOptions(m, tmp_path / "sitl", plots=False))
    ref, _ = run_inprocess(m, None, tmp_path / "inproc", plots=False)
    assert s["model"] == ref["model"] == "jsbsim" and ref["road"] == "autopilot"
    assert s["outcome"] == "completed"
    assert s["aircraft"] == ref["aircraft"] and s["formation"] == ref["formation"]
    assert (tmp_path / "sitl" / "timeseries.csv").read_bytes() == \
        (tmp_path / "inproc" / "timeseries.csv").read_bytes()
