"""What ``cpf sitl --autopilot arduplane`` refuses before it starts anything (no ArduPlane
needed: these always run), and the set-up it derives from the mission."""

from __future__ import annotations

import math
import stat

import pytest
from arduplane_helpers import DEFAULT, mission_file

from cpf_guidance.cli import EXIT_BAD_INPUT, main
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.mission import airframe_limits, load_mission
from cpf_guidance.session.arduplane import home_of, parameter_text


def _fake_binary(tmp_path, mode: int):
    p = tmp_path / "arduplane"
    p.write_text("#!/bin/sh\nexit 0\n")
    p.chmod(mode)
    return p


def _refused(capsys, argv) -> str:
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_no_binary_named(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("CPF_ARDUPLANE", raising=False)
    err = _refused(capsys, ["sitl", str(DEFAULT), "--autopilot", "arduplane",
                            "--out", str(tmp_path / "run")])
    assert "--arduplane PATH" in err and "CPF_ARDUPLANE" in err
    assert not (tmp_path / "run").exists()  # nothing started, nothing written


@pytest.mark.parametrize("make, says", [
    (lambda d: d / "missing", "no such file"),
    (lambda d: d, "not a file"),
    (lambda d: _fake_binary(d, stat.S_IRUSR | stat.S_IWUSR), "not executable"),
])
def test_bad_binary(tmp_path, capsys, monkeypatch, make, says):
    monkeypatch.delenv("CPF_ARDUPLANE", raising=False)
    binary = make(tmp_path)
    err = _refused(capsys, ["sitl", str(DEFAULT), "--autopilot", "arduplane", "--arduplane",
                            str(binary), "--out", str(tmp_path / "run")])
    assert says in err and str(binary) in err


def test_binary_from_the_environment(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CPF_ARDUPLANE", str(tmp_path / "nowhere"))
    err = _refused(capsys, ["sitl", str(DEFAULT), "--autopilot", "arduplane",
                            "--out", str(tmp_path / "run")])
    assert "nowhere: no such file" in err


def test_jsbsim_physics_needs_the_airframes_parameter_file(tmp_path, capsys, monkeypatch):
    """--physics jsbsim flies an airframe only with the ArduPlane parameter file the project
    ships for it (aircraft/<name>/arduplane.parm: cpfuav has one, c172p none)."""
    from cpf_guidance.session import arduplane as A
    assert A.airframe_parameter_file("cpfuav") is not None
    assert A.airframe_parameter_file("c172p") is None
    assert A.arduplane_problems(load_mission(DEFAULT), A.Physics.JSBSIM) == []
    monkeypatch.setattr(A, "airframe_parameter_file", lambda name: None)
    binary = _fake_binary(tmp_path, stat.S_IRWXU)
    err = _refused(capsys, ["sitl", str(DEFAULT), "--autopilot", "arduplane", "--arduplane",
                            str(binary), "--physics", "jsbsim", "--out", str(tmp_path / "run")])
    assert "aircraft[0].airframe: airframe 'cpfuav' ships no ArduPlane parameter file " \
           "(aircraft/cpfuav/arduplane.parm; --physics jsbsim)" in err


def test_faults_other_than_leave_guided(tmp_path, capsys):
    binary = _fake_binary(tmp_path, stat.S_IRWXU)
    m = mission_file(tmp_path, faults=[{"t_s": 5.0, "kind": "kill_companion", "aircraft": 2}])
    err = _refused(capsys, ["sitl", str(m), "--autopilot", "arduplane", "--arduplane",
                            str(binary), "--out", str(tmp_path / "run")])
    assert "kill_companion" in err and "leave_guided" in err


def test_home_is_the_start_on_the_ground():
    m = load_mission(DEFAULT)
    o = m.origin
    plane = tangent_plane(o.lat_deg, o.lon_deg, o.alt_m)
    for a in m.aircraft:
        lat, lon, alt, hdg = home_of(m, a.id)
        n, e, h = plane.geodetic_to_local(lat, lon, alt)
        assert n == pytest.approx(a.start.north_m, abs=1e-6)
        assert e == pytest.approx(a.start.east_m, abs=1e-6)
        assert h == pytest.approx(0.0, abs=1e-6) and alt == pytest.approx(o.alt_m, abs=1e-6)
        assert 0.0 <= hdg < 360.0 and math.isclose(hdg % 360, a.start.heading_deg % 360)


def test_parameters_of_each_aircraft():
    m = load_mission(DEFAULT)
    for a in m.aircraft:
        values = {}
        for line in parameter_text(m, a.id).splitlines():
            body = line.split("#", 1)[0].split()
            if body:
                values[body[0]] = float(body[1])
        assert values["SYSID_THISMAV"] == a.id
        assert values["AIRSPEED_CRUISE"] == m.speed.vd_mps
        assert values["TKOFF_ALT"] == a.altitude_m
        assert values["ARSPD_USE"] == 1
        lim = airframe_limits(m, a.id)  # the envelope the companion commands within
        assert values["AIRSPEED_MIN"] == lim.airspeed_min_mps
        assert values["AIRSPEED_MAX"] == lim.airspeed_max_mps
        assert values["ROLL_LIMIT_DEG"] == pytest.approx(math.degrees(lim.bank_limit_rad))


def test_instances_held_by_one_process_are_not_picked_by_another(tmp_path):
    """Two sessions started at the same moment both saw instance 0's ports free and both
    started an ArduPlane on it ("bind failed on port 5760"): an instance number is locked
    for the process that picked it until it releases it, whatever the ports say. Another
    process picks around the held ones, and picks them once they are released."""
    import subprocess
    import sys

    from cpf_guidance.session.arduplane import pick_instances

    def picked_elsewhere(count: int) -> list[int]:
        code = ("import json; from cpf_guidance.session.arduplane import pick_instances; "
                f"print(json.dumps(list(pick_instances({count}).numbers)))")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, timeout=120)
        return [int(n) for n in out.stdout.strip().strip("[]").split(",")]

    lease = pick_instances(2)
    try:
        assert len(lease.numbers) == 2
        other = picked_elsewhere(2)
        assert not set(other) & set(lease.numbers), (other, lease.numbers)
        # in this process too: a second pick does not take what the first holds
        second = pick_instances(1)
        assert second.numbers[0] not in lease.numbers
        second.release()
    finally:
        lease.release()
    assert set(lease.numbers) <= set(picked_elsewhere(len(lease.numbers) + len(other)))
