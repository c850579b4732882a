"""The SITL processes' end-of-run results as frozen dataclasses, and their JSON files.

``cpf vehicle`` writes ``vehicle.json`` (a :class:`VehicleResult`: how its world's run
ended, and per aircraft a :class:`StandInLinkResult`, the counters of the stand-in's MAVLink
face); each ``cpf companion`` writes ``companion_<id>.json`` (a :class:`CompanionResult`:
its state, totals, events, and the counters of its core and of its two links). The
sessions read these back as attributes; the parts of them that a session copies into
``summary.json`` (``session.vehicle``, ``session.companions``) are the files' own JSON.

The JSON of a result is its fields by name, in order: a nested result is an object, a
mapping an object (integer keys written as strings), a tuple a list, an enum its value, and
a field with a ``codec`` in its metadata what that codec writes (the events: rows of
numbers, :func:`~cpf_guidance.records.events_to_json`). :meth:`from_json` is the inverse
for every field, and checks each one against its annotation: a run folder may come from
another machine or version, so a field missing or of the wrong type is a
:class:`ResultError` naming it (``companion_2.json: totals.events: expected an integer,
got 'x'``), never a ``KeyError`` later on.

Times, each on its clock and in its unit: ``t_autopilot_us`` is the companion's autopilot's
clock (its time_boot_ms · 1000, the stand-in's boot time included); ``killed_at_s``, the
events' ``t_s`` and the totals' drop times are session seconds (the companion's shifted by
the boot time it was given; see :class:`CompanionResult`); ``frame_us`` is a duration.
"""

from __future__ import annotations

import enum
import json
import os
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

from cpf_guidance.core.coordination import EventRecord
from cpf_guidance.records import events_from_json, events_to_json
from cpf_guidance.results import AircraftTotals, RunOutcome

__all__ = [
    "AutopilotLinkResult",
    "CompanionCounts",
    "CompanionResult",
    "CompanionStop",
    "CoordinationLinkResult",
    "ResultError",
    "StandInLinkResult",
    "StopCause",
    "StreamCounts",
    "VehicleResult",
    "read_result",
]

T = TypeVar("T")


class ResultError(ValueError):
    """A result file (or its JSON) that is not a result: ``str(exc)`` is one line naming
    the file and the field."""


# ---------------------------------------------------------------------------- JSON
def _to_json(value: Any) -> Any:
    """A result's value as JSON (see the module)."""
    if is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in fields(value):
            v = getattr(value, f.name)
            codec = f.metadata.get("codec")
            out[f.name] = codec[0](v) if codec else _to_json(v)
        return out
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Mapping):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_to_json(v) for v in value]
    return value


def _where(path: str) -> str:
    return path or "the result"


def _fail(path: str, expected: str, got: Any) -> ResultError:
    text = repr(got)
    text = text if len(text) <= 40 else text[:37] + "..."
    return ResultError(f"{_where(path)}: expected {expected}, got {text}")


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _from_fields(cls: type[T], d: Any, path: str) -> T:
    """A dataclass from its JSON object: every field must be there."""
    if not isinstance(d, dict):
        raise _fail(path, "an object", d)
    hints = _hints(cls)
    vals = {}
    for f in fields(cls):  # type: ignore[arg-type]
        sub = f"{path}.{f.name}" if path else f.name
        if f.name not in d:
            raise ResultError(f"{sub}: missing")
        codec = f.metadata.get("codec")
        if codec:
            try:
                vals[f.name] = codec[1](d[f.name])
            except (TypeError, ValueError, KeyError) as exc:
                raise ResultError(f"{sub}: unreadable ({exc})") from None
        else:
            vals[f.name] = _from(d[f.name], hints[f.name], sub)
    return cls(**vals)


def _from(v: Any, hint: Any, path: str) -> Any:
    """``v`` (parsed JSON) as the annotation ``hint`` says, or a :class:`ResultError`."""
    if hint is Any:
        return v
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        (only,) = [a for a in args if a is not type(None)]
        return _from(v, only, path)
    if hint is bool:
        if isinstance(v, bool):
            return v
        raise _fail(path, "true or false", v)
    if hint is int:
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        raise _fail(path, "an integer", v)
    if hint is float:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return float(v)
        raise _fail(path, "a number", v)
    if hint is str:
        if isinstance(v, str):
            return v
        raise _fail(path, "a string", v)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(v)
        except ValueError:
            raise _fail(path, f"one of {', '.join(repr(m.value) for m in hint)}", v) from None
    if isinstance(hint, type) and is_dataclass(hint):
        return _from_fields(hint, v, path)
    if origin in (dict, Mapping):
        if not isinstance(v, dict):
            raise _fail(path, "an object", v)
        key_t, val_t = args
        out = {}
        for k, x in v.items():
            key = k
            if key_t is int:
                try:
                    key = int(k)
                except ValueError:
                    raise _fail(f"{path}.{k}", "an integer key", k) from None
            out[key] = _from(x, val_t, f"{path}.{k}")
        return out
    if origin in (tuple, list):
        if not isinstance(v, list):
            raise _fail(path, "a list", v)
        if origin is list or (len(args) == 2 and args[1] is Ellipsis):
            items = [_from(x, args[0], f"{path}[{i}]") for i, x in enumerate(v)]
        elif len(v) != len(args):
            raise _fail(path, f"a list of {len(args)}", v)
        else:
            items = [_from(x, t, f"{path}[{i}]") for i, (x, t) in enumerate(zip(v, args))]
        return items if origin is list else tuple(items)
    raise TypeError(f"{path}: no JSON reading for {hint!r}")  # a bug of this module


class _Json:
    """``to_json`` and ``from_json`` of a result dataclass (see the module)."""

    def to_json(self) -> dict[str, Any]:
        return _to_json(self)

    @classmethod
    def from_json(cls: type[T], d: Any) -> T:
        """The result from its JSON object; a :class:`ResultError` naming the first field
        missing or of the wrong type."""
        return _from_fields(cls, d, "")


def read_result(path: str | os.PathLike[str], cls: type[T]) -> T | None:
    """The result in the file ``path``; None if there is no such file; a
    :class:`ResultError` naming the file (and the field) if it is not such a result."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultError(f"{p.name}: unreadable ({exc})") from None
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ResultError(f"{p.name}: not JSON ({exc})") from None
    try:
        return cls.from_json(data)  # type: ignore[attr-defined]
    except ResultError as exc:
        raise ResultError(f"{p.name}: {exc}") from None


# ---------------------------------------------------------------------------- vehicle.json
@dataclass(frozen=True)
class StandInLinkResult(_Json):
    """One aircraft of ``cpf vehicle``: its stand-in's MAVLink face at the end of the run.

    Counters are messages unless named otherwise; ``*rejects`` are counts by
    :class:`~cpf_guidance.core.rejects.RejectReason` value (``link_rejects``: the codec's
    alone; ``rejects``: the codec's and the link's own); ``commands`` counts COMMAND_LONG /
    SET_MODE by ``"command:result"``; ``killed_at_s`` is the session time of the
    companion's kill (None: never); ``kernel_drops`` is None where the kernel does not say.
    """

    port: int
    mode: str  # the endpoint's PlaneMode name
    mirrors: tuple[tuple[str, int], ...]
    attitude_targets: int
    ignored_outside_guided: int
    commands: Mapping[str, int]
    ignored_sender: Mapping[str, int]
    unhandled: Mapping[str, int]
    from_others: Mapping[str, int]
    start_retries: int
    stale_acks: int
    retransmissions: int  # frame datagrams sent again (lockstep recovery)
    duplicate_answers: int
    link_rejects: Mapping[str, int]
    rejects: Mapping[str, int]
    wrong_address: int
    dropped_by_faults: int
    ticks: int  # CPF_LOCKSTEP_TICK sent in place of telemetry
    killed_at_s: float | None
    signed: bool
    kernel_drops: int | None
    rcvbuf_bytes: int | None


@dataclass(frozen=True)
class VehicleResult(_Json):
    """What ``cpf vehicle`` writes at its end (``vehicle.json``): why its world's run ended,
    how far it got (``frames`` of ``frames_planned``, each ``frame_us`` long), the wall and
    CPU time of its loop and, in lockstep, the wall time of each phase of the frames
    (``phases_s``), the test hook's drops by ``"kind:aircraft"``, and each hosted aircraft's
    :class:`StandInLinkResult`."""

    outcome: RunOutcome
    reason: str
    model: str
    lockstep: bool
    frames: int
    frames_planned: int
    frame_us: int
    loop_wall_s: float
    loop_cpu_s: float  # the process's CPU time (user + system) in that loop
    overruns: int  # real time: frames that ended more than a frame late
    aircraft: Mapping[int, StandInLinkResult]
    phases_s: Mapping[str, float]
    test_drops: Mapping[str, int]


# ---------------------------------------------------------------------------- companion_<id>.json
@dataclass(frozen=True)
class CompanionCounts(_Json):
    """The companion's own counters: guidance steps and the commands they sent, the
    autopilot's COMMAND_ACKs by ``"command:result"``, frames it did not steer on and why,
    its side of the lockstep recovery, and the autopilot's lockstep mismatch texts it
    ignored because telemetry followed them (``mismatch_texts_ignored``)."""

    steps: int
    roll_commands: int
    speed_commands: int
    altitude_commands: int
    acks: Mapping[str, int]
    dropped_before_engage: int
    clock_backwards: int
    invalid_telemetry: int
    ticks: int
    waiting_clock: int
    clock_held: int
    answers_resent: int
    frame_copies: int
    held_frames: int
    mismatch_texts_ignored: int
    test_drops: Mapping[str, int]


@dataclass(frozen=True)
class StreamCounts(_Json):
    """A byte-stream autopilot link (TCP, serial): connections made, and lost or refused."""

    opens: int
    failures: int


@dataclass(frozen=True)
class AutopilotLinkResult(_Json):
    """The companion's link to its autopilot: frames, rejects by reason, the other
    systems' traffic it is not for (by message type), socket counters; ``stream`` only on
    a byte stream."""

    frames_in: int
    frames_out: int
    rejected: int
    rejects: Mapping[str, int]
    not_for_us: Mapping[str, int]
    send_errors: int
    signed: bool
    kernel_drops: int | None
    rcvbuf_bytes: int | None
    stream: StreamCounts | None


@dataclass(frozen=True)
class CoordinationLinkResult(_Json):
    """The companion's coordination link with its neighbours: messages sent, received,
    late, refused (``rejects`` by reason), what the mission's faults silenced, lost and
    duplicated, what the wire lost or repeated, and the lockstep recovery's requests."""

    sent: int
    received: int
    late: int
    overflow: int
    rejected: int
    rejects: Mapping[str, int]
    send_errors: int
    address: tuple[str, int]
    signed: bool
    silenced: int
    lost: int
    duplicated: int
    kernel_drops: int | None
    rcvbuf_bytes: int | None
    wire_lost: int
    wire_duplicates: int
    resend_requests: int
    resent: int
    unrecovered: int


class StopCause(enum.Enum):
    """Why ``cpf companion`` stopped."""

    RUNNING = ""  # it has not (a status written while it runs)
    SIGNAL = "signal"  # SIGINT or SIGTERM
    PARENT_DIED = "parent_died"  # the process that started it exited (--exit-with-parent)
    LOCKSTEP_MISMATCH = "lockstep_mismatch"  # its stand-in's lockstep setting is not its own


@dataclass(frozen=True)
class CompanionStop:
    """Why a companion stopped, and for :attr:`StopCause.SIGNAL` which signal; written as
    one string: ``""``, ``"signal 15"``, ``"parent_died"``, ``"lockstep_mismatch"``."""

    cause: StopCause
    signum: int | None = None

    def __str__(self) -> str:
        if self.cause is StopCause.SIGNAL:
            return f"signal {self.signum}"
        return self.cause.value

    @classmethod
    def parse(cls, text: str) -> CompanionStop:
        """The stop a string written by :meth:`__str__` names; ValueError if none."""
        if not isinstance(text, str):
            raise ValueError(f"expected a string, got {text!r}")
        head, _, num = text.partition(" ")
        if head == StopCause.SIGNAL.value and num.isdigit():
            return cls(StopCause.SIGNAL, int(num))
        return cls(StopCause(text))


def _lost_back(extra: Mapping[str, Any], key: str) -> tuple[float, ...]:
    times = extra.get(key, [])
    if not isinstance(times, list) or not all(
            isinstance(t, (int, float)) and not isinstance(t, bool) for t in times):
        raise _fail(f"extra.{key}", "a list of numbers", times)
    return tuple(float(t) for t in times)


@dataclass(frozen=True)
class CompanionResult(_Json):
    """What ``cpf companion`` writes (``companion_<id>.json``): while it runs a status
    (``final`` false, rewritten as ``status_seq`` grows), at its end its result.

    ``t_autopilot_us`` is the last autopilot time it saw; ``loop_cpu_s`` the process's CPU
    time (user + system) in its loop so far (benchmarks: per frame, divided by
    ``companion.steps + companion.ticks``); ``stopped_by`` why it stopped; ``state`` its
    engagement state's value; ``totals`` and ``events`` its agent's, in
    session time; ``extra`` the per-aircraft summary entries its core reports (the same on
    both roads: ``autopilot_lost_s``, ``autopilot_back_s`` in session seconds, ...)."""

    aircraft: int
    t_autopilot_us: int
    final: bool
    status_seq: int
    loop_cpu_s: float
    stopped_by: CompanionStop = field(metadata={"codec": (str, CompanionStop.parse)})
    state: str
    totals: AircraftTotals
    extra: dict[str, Any]
    events: tuple[EventRecord, ...] = field(metadata={"codec": (
        events_to_json, lambda rows: tuple(events_from_json(rows)))})
    companion: CompanionCounts
    autopilot_link: AutopilotLinkResult
    coordination_link: CoordinationLinkResult

    def __post_init__(self) -> None:
        _lost_back(self.extra, "autopilot_lost_s")
        _lost_back(self.extra, "autopilot_back_s")

    @property
    def autopilot_lost_s(self) -> tuple[float, ...]:
        """Session times the companion declared its autopilot lost."""
        return _lost_back(self.extra, "autopilot_lost_s")

    @property
    def autopilot_back_s(self) -> tuple[float, ...]:
        """Session times the autopilot came back after a loss."""
        return _lost_back(self.extra, "autopilot_back_s")

    def session_entry(self) -> dict[str, Any]:
        """Its entry in ``summary.json``'s ``session.companions``: how it stopped, its
        state, its counters and its two links' counters."""
        return {"stopped_by": str(self.stopped_by), "state": self.state,
                "companion": self.companion.to_json(),
                "autopilot_link": self.autopilot_link.to_json(),
                "coordination_link": self.coordination_link.to_json()}
