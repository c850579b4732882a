"""Process plumbing shared by the long-running commands (``cpf vehicle``, ``companion``, ``sitl``).

- :class:`StopSignals`: SIGINT and SIGTERM set a flag and write a byte to a wake-up pipe
  that a ``select`` loop watches, so a process blocked on its sockets stops at once, finishes
  the frame it is in and writes its logs (no exception thrown into the middle of a frame).
- :func:`spawn`: a child in its own process group (a terminal's Ctrl-C reaches only the
  session, which then stops its children in order), killed by the kernel if its parent dies
  (``PR_SET_PDEATHSIG``; the child also watches its parent id, see :class:`ParentWatch`).
- :func:`stop`: SIGTERM to a child's process group, SIGKILL after a timeout; reaps it.
- :class:`JsonLines`: a child's one-line JSON reports to its parent on stdout.

Wall-clock time appears here and in the I/O loops only, never in guidance logic.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import IO, Any

__all__ = ["JsonLines", "ParentWatch", "StopSignals", "alive", "log_to_stderr", "spawn", "stop"]

_PR_SET_PDEATHSIG = 1


class StopSignals:
    """SIGINT/SIGTERM → :attr:`stopped` and a readable :meth:`fileno` (for ``select``)."""

    def __init__(self, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self.signum: int | None = None
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self._previous_wakeup = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        self._previous = {s: signal.signal(s, self._handler) for s in signals}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum

    @property
    def stopped(self) -> bool:
        return self.signum is not None

    def fileno(self) -> int:
        return self._r

    def restore(self) -> None:
        """Put back the handlers (and wake-up fd) that were there before; close the pipe."""
        signal.set_wakeup_fd(self._previous_wakeup)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        os.close(self._r)
        os.close(self._w)

    def drain(self) -> None:
        try:
            while os.read(self._r, 512):
                pass
        except BlockingIOError:
            pass


class ParentWatch:
    """True from :meth:`orphaned` once the process that started this one is gone; always
    False when not ``enabled`` (a process started by a person, systemd or a script outlives
    its launcher; ``--exit-with-parent`` enables it, as ``cpf sitl`` asks of its children)."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._ppid = os.getppid()
        self._next = 0.0

    def orphaned(self, every_s: float = 0.5) -> bool:
        if not self.enabled:
            return False
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + every_s
        return os.getppid() != self._ppid


def _die_with_parent(parent_pid: int, batch: bool = False) -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: ParentWatch still applies
        pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)
    if batch:
        try:  # no wake-up preemption: a sender finishes its burst of datagrams first
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except (AttributeError, OSError):
            pass


def spawn(argv: Sequence[str], *, stderr_path: str | os.PathLike[str],
          cwd: str | os.PathLike[str] | None = None, batch: bool = False,
          stdout_path: str | os.PathLike[str] | None = None,
          stdin_pipe: bool = False) -> subprocess.Popen:
    """Start ``argv`` in its own process group, stdout a pipe (its :class:`JsonLines`; or the
    file ``stdout_path``, for a program that prints no such lines), stderr into
    ``stderr_path``, stdin nothing (``stdin_pipe``: a pipe, its ``proc.stdin``); it gets
    SIGTERM if this process dies. ``batch``: Linux SCHED_BATCH (measured a few per cent
    faster for lockstep sessions on 2 cores; not for real time, where it would delay
    wake-ups)."""
    me = os.getpid()
    err = open(stderr_path, "wb")  # noqa: SIM115 - handed to the child, closed here after
    out = open(stdout_path, "wb") if stdout_path is not None else None  # noqa: SIM115
    try:
        return subprocess.Popen(
            list(argv), stdin=subprocess.PIPE if stdin_pipe else subprocess.DEVNULL,
            stdout=subprocess.PIPE if out is None else out, stderr=err,
            cwd=cwd, start_new_session=True, preexec_fn=lambda: _die_with_parent(me, batch),  # noqa: PLW1509 - no threads
            close_fds=True)
    finally:
        err.close()
        if out is not None:
            out.close()


def alive(proc: subprocess.Popen) -> bool:
    return proc.poll() is None


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> int:
    """Stop a child started by :func:`spawn` and its group: SIGTERM, then SIGKILL after
    ``timeout_s`` (0: SIGKILL at once). Returns its exit code (negative: the signal)."""
    if proc.poll() is None:
        if timeout_s > 0:
            _signal_group(proc, signal.SIGTERM)
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                pass
        if proc.poll() is None:
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
    for pipe in (proc.stdin, proc.stdout):
        if pipe is not None:
            try:
                pipe.close()
            except OSError:  # a stdin pipe whose reader is gone
                pass
    return proc.returncode


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)  # the child leads its own group (start_new_session)
    except (ProcessLookupError, PermissionError):
        pass


class JsonLines:
    """Writes one JSON object per line to a stream (stdout), at most every ``every_s``
    for :meth:`maybe`; :meth:`now` writes at once."""

    def __init__(self, stream: IO[str] | None = None, every_s: float = 0.25) -> None:
        self.stream = stream if stream is not None else sys.stdout
        self.every_s = every_s
        self._next = 0.0

    def now(self, **fields: Any) -> None:
        try:
            self.stream.write(json.dumps(fields) + "\n")
            self.stream.flush()
        except (BrokenPipeError, ValueError):  # parent gone or closed the pipe
            pass

    def due(self) -> bool:
        """True at most every ``every_s`` (the next one then scheduled): for a caller that
        builds the fields of a line only when it is written (:meth:`now`)."""
        t = time.monotonic()
        if t < self._next:
            return False
        self._next = t + self.every_s
        return True

    def maybe(self, **fields: Any) -> None:
        if self.due():
            self.now(**fields)


def log_to_stderr(logger_name: str, prefix: str) -> None:
    """INFO and above of one logger (and its children), one line each on stderr after
    ``prefix``: how the long-running processes report what they decide."""
    logger = logging.getLogger(logger_name)
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(prefix + "%(message)s"))
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
