"""Hostile input to the cpf command: one line on stderr naming the input, exit 2, no traceback,
and nothing of the user's lost; run folders that are reused; Ctrl-C and SIGTERM on a run."""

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
import yaml

from cpf_guidance.cli import main
from cpf_guidance.wire.udp import find_free_udp_ports

ROOT = Path(__file__).resolve().parents[1]
FIG3 = str(ROOT / "mission_configs" / "paper_fig3.yaml")


def run_cli(argv: list[str], capsys) -> tuple[int, list[str]]:
    """(exit status, non-empty stderr lines) of one in-process ``cpf`` command."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return rc, err


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The hostile files: a file where a folder goes, a folder nobody can write, a mission in
    Latin-1, a mission with every port set, run folders that are not."""
    t = tmp_path_factory.mktemp("hostile")
    (t / "afile").write_text("not a folder")
    if os.geteuid() == 0:  # root writes anywhere the permission bits say no: sysfs refuses
        ro = Path("/sys/cpf-test-unwritable")
    else:
        ro = t / "ro"
        ro.mkdir()
        ro.chmod(0o500)
    raw = Path(FIG3).read_bytes()
    (t / "latin1.yaml").write_bytes(raw.replace(b"name:", b"# caf\xe9\nname:", 1))
    data = yaml.safe_load(raw)
    ports = find_free_udp_ports(6)
    for k, a in enumerate(data["aircraft"]):
        a["link"] = {"autopilot_port": ports[2 * k], "coordination_port": ports[2 * k + 1]}
    (t / "ported.yaml").write_text(yaml.safe_dump(data))
    data["aircraft"][0]["link"]["coordination_port"] = None
    (t / "no_coord_port.yaml").write_text(yaml.safe_dump(data))
    (t / "camp.yaml").write_text(f"name: c\nmission: {FIG3}\nmodel: unicycle\nduration_s: 1\n"
                                 f"grid:\n  coordination.mode: [self]\n")
    (t / "empty").mkdir()
    (t / "broken").mkdir()
    (t / "broken" / "summary.json").write_text("{broken")
    (t / "no_series").mkdir()
    (t / "no_series" / "summary.json").write_text(
        '{"mission": "x", "formation": {}, "aircraft": []}')
    (t / "notes").mkdir()
    (t / "notes" / "thesis.tex").write_text("mine")
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    yield {"t": t, "ro": ro, "busy": busy.getsockname()[1], "ported": str(t / "ported.yaml")}
    busy.close()
    if os.geteuid() != 0:
        ro.chmod(0o700)


# (name, argv from the files, what the one line must say)
HOSTILE = [
    ("simulate --out a file", lambda f: ["simulate", FIG3, "--out", f"{f['t']}/afile"],
     "exists and is not a folder"),
    ("simulate --out under a file", lambda f: ["simulate", FIG3, "--out", f"{f['t']}/afile/run"],
     "afile is a file, not a folder"),
    ("simulate --out unwritable", lambda f: ["simulate", FIG3, "--out", f"{f['ro']}/run"],
     "cannot write there"),
    ("simulate --out a folder of the user's", lambda f: ["simulate", FIG3, "--out",
                                                         f"{f['t']}/notes"],
     "not empty and is not a run folder (it holds thesis.tex)"),
    ("sitl --out a file", lambda f: ["sitl", FIG3, "--out", f"{f['t']}/afile"],
     "exists and is not a folder"),
    ("sitl --out unwritable", lambda f: ["sitl", FIG3, "--out", f"{f['ro']}/run"],
     "cannot write there"),
    ("campaign --out a file", lambda f: ["campaign", f"{f['t']}/camp.yaml", "--out",
                                         f"{f['t']}/afile"], "exists and is not a folder"),
    ("campaign --dry-run --out under a file",
     lambda f: ["campaign", f"{f['t']}/camp.yaml", "--out", f"{f['t']}/afile/c", "--dry-run"],
     "afile is a file, not a folder"),
    ("campaign --dry-run --out unwritable",
     lambda f: ["campaign", f"{f['t']}/camp.yaml", "--out", f"{f['ro']}/c", "--dry-run"],
     "cannot write there"),
    ("check a mission not in UTF-8", lambda f: ["check", f"{f['t']}/latin1.yaml"],
     "line 6: not UTF-8 text (byte 0xe9"),
    ("simulate a mission not in UTF-8", lambda f: ["simulate", f"{f['t']}/latin1.yaml",
                                                   "--out", f"{f['t']}/r_latin1"],
     "not UTF-8 text"),
    ("--set a value that is not YAML", lambda f: ["check", FIG3, "--set", "speed.vd_mps=[1,"],
     "speed.vd_mps: the value '[1,' is not YAML"),
    ("--set NaN", lambda f: ["check", FIG3, "--set", "coordination.beta=.nan"],
     "coordination.beta: not a number (NaN)"),
    ("--set NaN in a fraction", lambda f: ["check", FIG3, "--set", "network.loss=nan"],
     "network.loss: not a number (NaN)"),
    ("--set an infinity", lambda f: ["check", FIG3, "--set", "speed.vd_mps=.inf"],
     "speed.vd_mps: must be a finite number"),
    ("vehicle on a mission whose ports are null", lambda f: ["vehicle", FIG3],
     "link.autopilot_port is null in the mission: set it there or with --set "
     "'aircraft[0].link.autopilot_port="),
    ("vehicle --aircraft 9", lambda f: ["vehicle", f["ported"], "--aircraft", "9"],
     "--aircraft 9: no aircraft with that id in the mission (its aircraft: 1, 2, 3)"),
    ("companion --aircraft 9", lambda f: ["companion", "--mission", f["ported"], "--aircraft",
                                          "9", "--autopilot", "udpout://127.0.0.1:14999"],
     "--aircraft 9: no aircraft with that id"),
    ("simulate --model jsbsim on unicycles", lambda f: ["simulate", FIG3, "--model", "jsbsim",
                                                        "--out", f"{f['t']}/r_jsb"],
     "--model jsbsim: airframe 'unicycle' (aircraft 1, 2, 3) has no JSBSim model"),
    ("sitl --model jsbsim on unicycles", lambda f: ["sitl", FIG3, "--model", "jsbsim", "--out",
                                                    f"{f['t']}/r_jsb2"],
     "has no JSBSim model"),
    ("report an empty folder", lambda f: ["report", f"{f['t']}/empty"],
     "not a run folder (no summary.json)"),
    ("report a folder without time series", lambda f: ["report", f"{f['t']}/no_series"],
     "no timeseries.csv: nothing to draw"),
    ("report a broken summary.json", lambda f: ["report", f"{f['t']}/broken"],
     "summary.json: not a readable summary"),
    ("sitl --gcs foo", lambda f: ["sitl", FIG3, "--out", f"{f['t']}/r_gcs", "--gcs", "foo"],
     "argument --gcs: 'foo': expected scheme://host:port"),
    ("sitl --gcs an unresolvable host",
     lambda f: ["sitl", FIG3, "--out", f"{f['t']}/r_gcs", "--gcs",
                "udpout:no.such.host.invalid:14550"],
     "cannot resolve host 'no.such.host.invalid'"),
    ("vehicle --gcs udpin", lambda f: ["vehicle", f["ported"], "--gcs", "udpin://0.0.0.0:1"],
     "a GCS output (e.g. udpout://127.0.0.1:14550) is a udpout URL"),
    ("sitl --timeout -1", lambda f: ["sitl", FIG3, "--out", f"{f['t']}/r", "--timeout", "-1"],
     "argument --timeout: -1 must be greater than 0"),
    ("simulate --duration 0", lambda f: ["simulate", FIG3, "--out", f"{f['t']}/r",
                                         "--duration", "0"],
     "argument --duration: 0 must be greater than 0"),
    ("simulate --duration nan", lambda f: ["simulate", FIG3, "--out", f"{f['t']}/r",
                                           "--duration", "nan"], "is not a number (NaN)"),
    ("simulate --seed -3", lambda f: ["simulate", FIG3, "--out", f"{f['t']}/r", "--seed", "-3"],
     "argument --seed: -3 must be a whole number"),
    ("vehicle --lockstep-timeout 0", lambda f: ["vehicle", f["ported"], "--lockstep-timeout",
                                                "0"], "must be greater than 0"),
    ("campaign --workers 0", lambda f: ["campaign", f"{f['t']}/camp.yaml", "--out",
                                        f"{f['t']}/c0", "--workers", "0"],
     "argument --workers: 0 must be at least 1"),
    ("companion --autopilot-sysid 300",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "udpout://127.0.0.1:14999", "--autopilot-sysid", "300"],
     "300 is not a MAVLink id (1 to 255)"),
    ("companion --autopilot foo", lambda f: ["companion", "--mission", f["ported"],
                                             "--aircraft", "1", "--autopilot", "foo"],
     "argument --autopilot: 'foo'"),
    ("companion --autopilot serial without a baud rate",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "serial:///dev/ttyUSB0"], "argument --autopilot: 'serial:///dev/ttyUSB0': "
                                          "expected serial:///dev/ttyX:BAUD"),
    ("companion --autopilot serial at an odd baud rate",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "serial:///dev/ttyUSB0:12345"], "baud rate 12345 is not one of"),
    ("companion --autopilot tcpin",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "tcpin://0.0.0.0:5760"], "is a udpin or udpout or tcp URL"),
    ("companion whose neighbour has no port",
     lambda f: ["companion", "--mission", f"{f['t']}/no_coord_port.yaml", "--aircraft", "2",
                "--autopilot", "udpout://127.0.0.1:14999"],
     "set aircraft[0].link.coordination_port in the mission"),
    ("vehicle on a port in use",
     lambda f: ["vehicle", f["ported"], "--set", f"aircraft[1].link.autopilot_port={f['busy']}"],
     f"aircraft[1].link.autopilot_port: cannot listen on UDP 127.0.0.1:"),
    ("sitl on a port in use",
     lambda f: ["sitl", FIG3, "--out", f"{f['t']}/r_busy", "--set",
                f"aircraft[2].link.coordination_port={f['busy']}"],
     "aircraft[2].link.coordination_port: cannot use UDP port"),
    ("companion udpin on a port in use",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                f"udpin://127.0.0.1:{f['busy']}"], "cannot listen on UDP 127.0.0.1:"),
    ("companion coordination on a port in use",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "udpout://127.0.0.1:14999", "--set",
                f"aircraft[0].link.coordination_port={f['busy']}"],
     "aircraft[0].link.coordination_port: cannot listen on UDP"),
    ("companion --log-dir a file",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "udpout://127.0.0.1:14999", "--log-dir", f"{f['t']}/afile"],
     "--log-dir"),
    ("vehicle --tlog-dir under a file",
     lambda f: ["vehicle", f["ported"], "--tlog-dir", f"{f['t']}/afile/tlogs"],
     "--tlog-dir"),
    ("campaign --out a folder of other files",
     lambda f: ["campaign", f"{f['t']}/camp.yaml", "--out", f"{f['t']}/notes"],
     "not empty and not a campaign folder (no campaign.json; it holds thesis.tex)"),
    ("vehicle --profile under a file",
     lambda f: ["vehicle", f["ported"], "--profile", f"{f['t']}/afile/v.prof"],
     "afile/v.prof: cannot write it"),
    ("companion --profile in a folder nobody can write",
     lambda f: ["companion", "--mission", f["ported"], "--aircraft", "1", "--autopilot",
                "udpout://127.0.0.1:14999", "--profile", f"{f['ro']}/c.prof"],
     "cannot write it"),
]


@pytest.mark.parametrize("name,argv,says", HOSTILE, ids=[h[0] for h in HOSTILE])
def test_hostile_input_is_one_line_and_exit_2(name, argv, says, files, capsys):
    rc, err = run_cli(argv(files), capsys)
    assert rc == 2, err
    assert len(err) == 1, err
    assert says in err[0], err
    assert "Traceback" not in err[0]


def test_the_user_s_files_are_never_touched(files, capsys):
    notes = files["t"] / "notes"
    assert run_cli(["simulate", FIG3, "--out", str(notes), "--duration", "1"], capsys)[0] == 2
    assert sorted(p.name for p in notes.iterdir()) == ["thesis.tex"]
    assert run_cli(["campaign", f"{files['t']}/camp.yaml", "--out", f"{files['t']}/fresh",
                    "--dry-run"], capsys)[0] == 0
    assert not (files["t"] / "fresh").exists()  # a dry run checks, creates nothing


def test_check_prints_every_problem_schema_and_cross_field_together(tmp_path, capsys):
    text = Path(FIG3).read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("{id: 3, airframe", "{id: 1, airframe", 1)
                   .replace("beta: 0.3333333333333333", "beta: 1.5") + "bogus_key: 1\n")
    rc, err = run_cli(["check", str(bad), "--set", "path={type: circle, radius_m: 25}"], capsys)
    assert rc == 2
    assert err[0] == f"{bad}: 4 problems"
    got = {line.removeprefix("  - ").split(":")[0] for line in err[1:]}
    # the schema's (beta, the unknown key) beside the cross-field checks (the duplicate id
    # hides neither the offset inside the circle's turn)
    assert got == {"coordination.beta", "bogus_key", "aircraft[2].id", "aircraft[2].lateral_m"}


def test_a_reused_run_folder_keeps_no_file_of_the_earlier_run(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "logs").mkdir(parents=True)
    (out / "plots").mkdir()
    (out / "tlogs").mkdir()
    for stale in ("summary.json", "session_mission.yaml", "session.key", "logs/companion_9.json",
                  "logs/vehicle.stderr", "plots/airframe.png", "tlogs/autopilot_9.tlog"):
        (out / stale).write_text("from an earlier run")
    (out / "notes.txt").write_text("mine")
    (out / "plots" / "sketch.svg").write_text("mine too")
    rc, _ = run_cli(["simulate", FIG3, "--out", str(out), "--duration", "1", "--quiet"], capsys)
    assert rc == 0
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert left == ["events.csv", "mission.yaml", "notes.txt", "plots/coordination.png",
                    "plots/cross_track.png", "plots/events.png", "plots/sketch.svg",
                    "plots/speeds.png", "plots/trajectories.png", "plots/trigger.png",
                    "summary.json", "timeseries.csv"]
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(1.0)


def test_clock_unix_without_gps_time_is_not_completed(tmp_path, capsys):
    rc = main(["simulate", FIG3, "--out", str(tmp_path / "run"), "--duration", "1", "--road",
               "autopilot", "--set", "session.clock=unix", "--no-plots", "--quiet"])
    assert rc == 1
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["outcome"] == "no_clock"
    assert s["reason"].startswith("aircraft 1, 2, 3: clock unix, but no UNIX time")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_ends_cpf_simulate_with_its_run_folder_written(tmp_path, sig):
    """An hour of flight would take minutes: the signal comes as soon as the run folder exists
    (the handlers are in place before it is made), the run stops at a frame, and its folder
    says interrupted."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "cpf_guidance", "simulate", FIG3, "--out",
                          str(out), "--duration", "3600", "--no-plots"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not out.exists():
            assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()
            time.sleep(0.02)
        p.send_signal(sig)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, stderr
    assert "Traceback" not in stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "interrupted" and s["reason"].startswith("interrupted")
    assert 0 < s["duration_s"] < 3600
    assert "interrupted" in stdout.splitlines()[0]
    rows = (out / "timeseries.csv").read_text().count("\n") - 1
    assert rows == 3 * s["periodic_equivalent_updates"]
