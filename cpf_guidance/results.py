"""What a run and its processes report at the end: why the run ended, and each aircraft's
counters (the in-process road, the SITL's companions and the ArduPlane session read an
agent's counters the same way, :func:`agent_totals`)."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from cpf_guidance.core.agent import Agent
from cpf_guidance.core.coordination import EventRecord

__all__ = ["RunOutcome", "AircraftTotals", "agent_totals"]


class RunOutcome(enum.Enum):
    """Why a run ended."""

    COMPLETED = "completed"
    CRASH = "crash"
    STALL = "stall"
    ENVELOPE = "left_envelope"
    NUMERICAL_FAILURE = "numerical_failure"
    TRIM_FAILED = "trim_failed"
    INTERRUPTED = "interrupted"
    CHILD_DIED = "child_died"
    TIMEOUT = "timeout"
    INCOMPLETE = "incomplete"  # reported as completed, but the logs stop before the end
    NO_CLOCK = "no_clock"  # clock unix and no UNIX (GPS) time for the whole run: no flight
    LOCKSTEP_MISMATCH = "lockstep_mismatch"  # a stand-in and its companion disagree on lockstep

    @property
    def ok(self) -> bool:
        return self is RunOutcome.COMPLETED

    @classmethod
    def of(cls, summary: Mapping[str, Any]) -> RunOutcome | None:
        """The outcome a summary (or a process's result) records; None when it has none
        this version knows (a folder from elsewhere, a broken file)."""
        try:
            return cls(summary.get("outcome"))
        except ValueError:
            return None


@dataclass
class AircraftTotals:
    """Counters of one aircraft at the end of a run."""

    events: int = 0
    refreshes: int = 0
    messages_sent: int = 0
    messages_received: int = 0
    messages_rejected: int = 0
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    exchanges: int = 0
    roll_saturated_s: float = 0.0
    airspeed_saturated_s: float = 0.0
    vr_saturated_s: float = 0.0
    dropped: list[tuple[float, int, str]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


def agent_totals(agent: Agent, shift_us: int = 0) -> tuple[AircraftTotals, list[EventRecord]]:
    """An agent's counters and events; the agent's times (its guidance clock) moved back by
    ``shift_us`` into session time. ``extra`` is left empty for the caller."""
    c = agent.coord.counters
    rejected = agent.rejected
    tot = AircraftTotals(
        events=c.events, refreshes=c.refreshes, messages_sent=c.messages_sent,
        messages_received=c.messages_received, messages_rejected=sum(rejected.values()),
        rejected_by_reason=rejected, exchanges=c.exchanges,
        roll_saturated_s=agent.roll_saturated_s, airspeed_saturated_s=agent.airspeed_saturated_s,
        vr_saturated_s=c.vr_saturated_s, dropped=list(c.dropped))
    events = list(agent.coord.events)
    if shift_us:
        shift_s = shift_us / 1e6
        tot.dropped = [(t - shift_s, j, why) for t, j, why in tot.dropped]
        events = [replace(e, t_s=e.t_s - shift_s) for e in events]
    return tot, events
