"""Helpers of the ArduPlane tests: the skip marks, missions cut from the default one, a run.

The tests that fly fly real ArduPlane SITL processes: they run only when CPF_ARDUPLANE names
an ArduPlane SITL binary (built outside the project; CI has none) and are marked ``slow``;
without it they are skipped at collection, before any process starts."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "mission_configs" / "default.yaml"
BINARY = os.environ.get("CPF_ARDUPLANE", "")

sys.path.insert(0, str(ROOT / "tests" / "sitl"))  # the SITL tests' process helpers
from sitl_helpers import wait_no_processes  # noqa: E402

__all__ = ["BINARY", "needs_arduplane", "mission_file", "run_cpf_sitl", "read_summary",
           "read_rows", "wait_no_processes"]

needs_arduplane = [
    pytest.mark.slow,
    pytest.mark.skipif(not BINARY, reason="CPF_ARDUPLANE is not set (no ArduPlane SITL binary)"),
]


def mission_file(tmp_path: Path, *, aircraft: int = 3, duration_s: float = 60.0,
                 faults: list | None = None) -> Path:
    """default.yaml with its first ``aircraft`` aircraft (topology cut to them), flown for
    ``duration_s`` after engagement, with ``faults``."""
    m = yaml.safe_load(DEFAULT.read_text())
    m["aircraft"] = m["aircraft"][:aircraft]
    ids = {a["id"] for a in m["aircraft"]}
    m["coordination"]["topology"]["edges"] = [
        e for e in m["coordination"]["topology"]["edges"] if set(e) <= ids]
    m["session"]["duration_s"] = duration_s
    if faults:
        m["faults"] = faults
    p = tmp_path / "mission.yaml"
    p.write_text(yaml.safe_dump(m, sort_keys=False))
    return p


def run_cpf_sitl(mission: Path, out: Path, *extra: str, timeout_s: float = 600.0
                 ) -> subprocess.CompletedProcess:
    """``cpf sitl MISSION --autopilot arduplane`` as a user runs it (a subprocess)."""
    return subprocess.run(
        [sys.executable, "-m", "cpf_guidance", "sitl", str(mission), "--autopilot", "arduplane",
         "--out", str(out), "--no-plots", "--quiet", *extra],
        capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)


def read_summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def read_rows(out: Path, aid: int) -> list[dict[str, float]]:
    """timeseries.csv rows of aircraft ``aid`` as floats."""
    with open(out / "timeseries.csv", newline="") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)
                if int(r["aircraft"]) == aid]
