"""Helpers of the SITL tests: processes of a run folder, tlog reading."""

from __future__ import annotations

import os
import select
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

from cpf_guidance.wire.codec import LinkCodec, frame_size

ROOT = Path(__file__).resolve().parents[2]
FIG3 = str(ROOT / "mission_configs" / "paper_fig3.yaml")


def processes_mentioning(marker: str) -> list[tuple[int, str]]:
    """(pid, command line) of every live process whose command line contains ``marker``."""
    out = []
    me = os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().split(") ", 1)[1][0]
        except OSError:
            continue
        if marker in cmd and state != "Z":
            out.append((int(d.name), cmd))
    return out


def wait_no_processes(marker: str, timeout_s: float = 5.0) -> list[tuple[int, str]]:
    deadline = time.monotonic() + timeout_s
    while True:
        left = processes_mentioning(marker)
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


def sigkill_when_ready(proc: subprocess.Popen, ready: Path, out: Path, match,
                       timeout_s: float = 120.0) -> int:
    """Once ``ready`` exists, SIGKILL the one process of run folder ``out`` whose command line
    ``match`` accepts; then the exit code of ``proc`` (the session). ``proc`` is killed if
    anything fails on the way."""
    try:
        deadline = time.monotonic() + timeout_s
        while not ready.exists():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.02)
        victims = [pid for pid, cmd in processes_mentioning(str(out)) if match(cmd)]
        assert len(victims) == 1, victims
        os.kill(victims[0], signal.SIGKILL)
        return proc.wait(timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def start_fuzzer(out: Path, *args: str, timeout_s: float = 120.0) -> subprocess.Popen:
    """tools/fuzz_session.py on the run folder ``out`` (not started yet), returned once it
    is loaded and waits for the session (its first line on stderr). Start the session
    after this: the fuzzer then sends from the moment the companions are up, however busy
    the machine is (started together, a loaded machine could let the session fly its
    frames while the fuzzer was still importing)."""
    fz = subprocess.Popen([sys.executable, str(ROOT / "tools" / "fuzz_session.py"), str(out),
                           *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout_s
    said = []  # what it wrote before (a warning of an import, say)
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fz.stderr], [], [], max(0.0, deadline - time.monotonic()))
        line = fz.stderr.readline() if ready else ""
        if line.startswith("fuzz_session: waiting for a session"):
            return fz
        if not line:  # it ended, or the deadline passed
            break
        said.append(line)
    fz.kill()
    fz.wait()
    raise AssertionError(f"fuzz_session did not start: {''.join(said)}{fz.stderr.read()}")


def read_tlog(path: Path) -> list[tuple[int, object]]:
    """(stamp µs, decoded message) of every frame of a .tlog, with the project's dialect."""
    data = path.read_bytes()
    codec = LinkCodec(255, 0)
    out, i = [], 0
    while i + 8 < len(data):
        (stamp,) = struct.unpack_from(">Q", data, i)
        i += 8
        size = frame_size(data, i)
        assert size is not None, f"{path}: no MAVLink frame at byte {i}"
        for m in codec.decode_datagram(data[i:i + size]).messages:
            out.append((stamp, m))
        i += size
    return out
