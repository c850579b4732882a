"""The mission's signing key: key files, their errors, paths, the session's own key."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cpf_guidance.wire.codec import signing_timestamp_from_unix_us
from cpf_guidance.mission import MissionError, load_mission
from cpf_guidance.wire.signing import KeyFileError, read_key, signing_config, write_key
from cpf_guidance.session.sitl import secure

ROOT = Path(__file__).resolve().parents[1]
FIG3 = ROOT / "mission_configs" / "paper_fig3.yaml"


def test_write_then_read_a_key(tmp_path):
    p = tmp_path / "k"
    key = write_key(p)
    assert len(key) == 32 and read_key(p) == key
    assert stat.S_IMODE(p.stat().st_mode) == 0o600
    assert p.read_text().strip() == key.hex()
    raw = tmp_path / "raw"
    raw.write_bytes(bytes(range(32)))
    raw.chmod(0o400)
    assert read_key(raw) == bytes(range(32))


@pytest.mark.parametrize("content, mode, why", [
    (None, 0o600, "No such file"),
    ("ab" * 32, 0o644, "chmod 600"),
    ("zz" * 32, 0o600, "64 hexadecimal digits"),
    ("abcd", 0o600, "found 4 bytes"),
])
def test_bad_key_files_are_clear_errors(tmp_path, content, mode, why):
    p = tmp_path / "k"
    if content is not None:
        p.write_text(content)
        p.chmod(mode)
    with pytest.raises(KeyFileError, match=why):
        read_key(p)


def test_the_mission_names_its_key_relative_to_itself(tmp_path):
    mdir = tmp_path / "m"
    mdir.mkdir()
    write_key(mdir / "team.key")
    data = yaml.safe_load(FIG3.read_text())
    data["security"] = {"key_file": "team.key"}
    (mdir / "mission.yaml").write_text(yaml.safe_dump(data))
    m = load_mission(mdir / "mission.yaml")
    assert m.security.key_file == str((mdir / "team.key").absolute())
    assert m.security.sign_autopilot_link is False
    # a bad key is a mission problem, named (cpf check exits 2)
    (mdir / "bad.key").write_text("nope")
    data["security"] = {"key_file": "bad.key"}
    (mdir / "bad.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(MissionError) as exc:
        load_mission(mdir / "bad.yaml")
    assert exc.value.problems[0].field == "security.key_file"
    r = subprocess.run([sys.executable, "-m", "cpf_guidance", "check", str(mdir / "bad.yaml")],
                       capture_output=True, text=True, check=False, cwd=ROOT)
    assert r.returncode == 2 and "security.key_file" in r.stderr and "bad.key" in r.stderr


def test_a_session_makes_its_own_key_and_epoch(tmp_path):
    m = secure(load_mission(FIG3), tmp_path)
    key_path = Path(m.security.key_file)
    assert key_path == (tmp_path / "session.key").resolve()
    assert stat.S_IMODE(os.stat(key_path).st_mode) == 0o600 and len(read_key(key_path)) == 32
    assert m.security.signing_epoch_unix_s > 1_700_000_000
    again = secure(m, tmp_path)  # given: kept
    assert again.security == m.security


def test_signing_time_stamps_follow_the_epoch():
    cfg = signing_config(bytes(32), 1_750_000_000, lockstep=True)
    assert cfg.initial_timestamp == signing_timestamp_from_unix_us(1_750_000_000 * 1_000_000)
    assert cfg.adopt_peer_time is False
    assert signing_config(bytes(32), None, lockstep=False, now_unix_us=1_420_070_400_000_010
                          ).initial_timestamp == 1
