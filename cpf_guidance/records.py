"""What the SITL's processes log for the session: per-frame rows and end-of-run results.

- A *record file* holds one row of float64 per guidance frame, bit-exact (the session
  rebuilds the in-process :class:`~cpf_guidance.session.runfolder.TeamLog` from them, so a SITL run
  and an in-process run feed :func:`~cpf_guidance.session.runfolder.summarize` the same numbers).
  Layout: ``CPFREC1\\n``, a 4-byte little-endian header length, a JSON header
  ``{"columns": [...], ...}``, then rows. A process killed mid-write leaves a partial last
  row, which :func:`read_records` drops.
- The vehicle process writes ``truth_<id>.rec`` (t_us, altitude_cmd_m, the vehicle's truth
  dict) for each aircraft and ``vehicle.json``; each companion writes ``status_<id>.rec``
  (t_us, engaged, the :class:`~cpf_guidance.core.agent.AgentStatus` fields) and
  ``companion_<id>.json`` (counters, events), results whose types are in
  :mod:`cpf_guidance.process_results`.
"""

from __future__ import annotations

import json
import math
import operator
import os
import struct
import time
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from cpf_guidance.core.agent import AgentStatus
from cpf_guidance.core.coordination import EventRecord
from cpf_guidance.core.types import MessageKind

__all__ = [
    "STATUS_COLUMNS",
    "RecordWriter",
    "events_from_json",
    "events_to_json",
    "read_json",
    "read_records",
    "status_from_row",
    "status_row",
    "write_json",
]

_MAGIC = b"CPFREC1\n"
_LEN = struct.Struct("<I")

_STATUS_FIELDS = tuple(f.name for f in fields(AgentStatus))
_BOOL_FIELDS = frozenset({"roll_saturated", "airspeed_saturated", "event"})
STATUS_COLUMNS = ("t_us", "engaged", *_STATUS_FIELDS)


class RecordWriter:
    """Appends float64 rows to a record file; flushed every ``flush_s`` of wall time."""

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str],
                 meta: dict[str, Any] | None = None, flush_s: float = 0.5) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._pack = struct.Struct(f"<{len(self.columns)}d").pack
        header = json.dumps({"columns": list(self.columns), **(meta or {})}).encode()
        self._f = open(self.path, "wb")  # noqa: SIM115 - open for the run, closed by close()
        self._f.write(_MAGIC + _LEN.pack(len(header)) + header)
        self._f.flush()  # a process killed before its first flush still leaves a header
        self._flush_s = flush_s
        self._next_flush = time.monotonic() + flush_s
        self.rows = 0

    def write(self, values: Sequence[float]) -> None:
        self._f.write(self._pack(*values))
        self.rows += 1
        if self._flush_s >= 0:
            now = time.monotonic()
            if now >= self._next_flush:
                self._next_flush = now + self._flush_s
                self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def read_records(path: str | os.PathLike[str]) -> tuple[dict[str, Any], np.ndarray]:
    """(header, rows) of a record file; rows is (n, len(columns)) float64."""
    data = Path(path).read_bytes()
    start = len(_MAGIC) + _LEN.size
    if not data.startswith(_MAGIC) or len(data) < start:
        raise ValueError(f"{path}: not a record file")
    (n,) = _LEN.unpack_from(data, len(_MAGIC))
    try:
        header = json.loads(data[start:start + n])
    except ValueError:
        raise ValueError(f"{path}: truncated header") from None
    width = len(header["columns"])
    body = data[start + n:]
    whole = len(body) // (8 * width) * 8 * width
    rows = np.frombuffer(body[:whole], dtype="<f8").reshape(-1, width)
    return header, rows


def status_row(t_us: int, status: AgentStatus | None) -> list[float]:
    if status is None:
        return [float(t_us), 0.0] + [math.nan] * len(_STATUS_FIELDS)
    return [float(t_us), 1.0, *map(float, _status_values(status))]


_status_values = operator.attrgetter(*_STATUS_FIELDS)  # every field, in column order


def status_from_row(row: Sequence[float]) -> AgentStatus | None:
    if row[1] == 0.0:
        return None
    vals = {}
    for f, v in zip(_STATUS_FIELDS, row[2:], strict=True):
        vals[f] = bool(v) if f in _BOOL_FIELDS else float(v)
    return AgentStatus(**vals)


# ---------------------------------------------------------------------------- results
def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> None:
    """Write atomically (a reader never sees half a result); floats round-trip exactly."""
    p = Path(path)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_default) + "\n")
    os.replace(tmp, p)


def read_json(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, (set, frozenset, tuple)):
        return list(x)
    return str(x)


def events_to_json(events: Sequence[EventRecord]) -> list[list[float]]:
    return [[e.t_s, int(e.kind), e.q_m, e.vr_mps, e.theta_m] for e in events]


def events_from_json(rows: Sequence[Sequence[float]]) -> list[EventRecord]:
    return [EventRecord(float(t), MessageKind(int(k)), float(q), float(vr), float(th))
            for t, k, q, vr, th in rows]
