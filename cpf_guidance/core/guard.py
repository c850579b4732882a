"""Validation of coordination messages before they touch the guidance.

Everything a neighbour sends arrives from the network, so it is checked field by field before
the coordinator sees it (issue 5): the sender must be in the mission's roster and a neighbour
in the graph; numbers must be finite and physically possible for this mission (θ within the
distance the team can have flown, |v_r| within the saturation, |q| within what the roster can
disagree by); the time stamp may be neither in the future (beyond a clock tolerance) nor
older than ``max_age_s``; sequence numbers must increase per sender and per kind. A rejected
message is counted by :class:`RejectReason` and dropped; nothing raises.

The guard is sans-IO and owns no clock: ``now_s`` is the receiving agent's guidance time
(its companion's clock: the autopilot's time, or the team's UNIX time; the stamps must be on
the same time base for the window to mean anything).
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from dataclasses import dataclass, field

from cpf_guidance.core.types import CoordMessage, CoordUpdate, StateReply

__all__ = ["RejectReason", "GuardLimits", "MessageGuard", "limits_for"]


class RejectReason(enum.Enum):
    UNKNOWN_SENDER = "unknown_sender"  # not in the mission's roster
    NOT_A_NEIGHBOUR = "not_a_neighbour"  # in the roster, but not linked to us
    FROM_SELF = "from_self"  # claims our own id
    NOT_FINITE = "not_finite"
    OUT_OF_BOUNDS = "out_of_bounds"
    FROM_THE_FUTURE = "from_the_future"
    TOO_OLD = "too_old"
    SEQUENCE_BACKWARDS = "sequence_backwards"


@dataclass(frozen=True, slots=True)
class GuardLimits:
    """Bounds of a mission on what a coordination message may say.

    Attributes
    ----------
    theta_max_m : largest |θ| any aircraft can report (start spread plus the distance flown
        at the highest speed over the mission, with margin).
    vr_max_mps : largest |v_r| (the saturation, or the envelope width when unsaturated).
    q_max_m : largest |q| (|N| times the largest disagreement).
    future_tolerance_s : how far ahead of our clock a stamp may be (clock offsets, jitter).
    max_age_s : how old a stamp may be.
    """

    theta_max_m: float
    vr_max_mps: float
    q_max_m: float
    future_tolerance_s: float = 0.5
    max_age_s: float = 10.0


@dataclass
class MessageGuard:
    """Per-agent validator: ``accept(msg, now_s)`` → the message, or None (counted)."""

    own_id: int
    roster: frozenset[int]
    neighbours: frozenset[int]
    limits: GuardLimits
    rejected: Counter = field(default_factory=Counter)
    _last_seq: dict[tuple[int, str], int] = field(default_factory=dict)

    def _reject(self, reason: RejectReason) -> None:
        self.rejected[reason.value] += 1

    def accept(self, msg: CoordMessage, now_s: float) -> CoordMessage | None:
        reason = self.check(msg, now_s)
        if reason is not None:
            self._reject(reason)
            return None
        key = (msg.sender, type(msg).__name__)
        self._last_seq[key] = msg.seq
        return msg

    def check(self, msg: CoordMessage, now_s: float) -> RejectReason | None:
        """Why ``msg`` would be rejected now, or None; changes nothing."""
        s = msg.sender
        if s == self.own_id:
            return RejectReason.FROM_SELF
        if s not in self.roster:
            return RejectReason.UNKNOWN_SENDER
        if s not in self.neighbours:
            return RejectReason.NOT_A_NEIGHBOUR
        nums = [msg.stamp_s]
        if isinstance(msg, (CoordUpdate, StateReply)):
            nums += [msg.theta_m, msg.vr_mps]
        if isinstance(msg, CoordUpdate):
            nums.append(msg.q_m)
        if not all(math.isfinite(x) for x in nums):
            return RejectReason.NOT_FINITE
        lim = self.limits
        if isinstance(msg, (CoordUpdate, StateReply)):
            if abs(msg.theta_m) > lim.theta_max_m or abs(msg.vr_mps) > lim.vr_max_mps:
                return RejectReason.OUT_OF_BOUNDS
        if isinstance(msg, CoordUpdate) and abs(msg.q_m) > lim.q_max_m:
            return RejectReason.OUT_OF_BOUNDS
        if msg.seq < 0:
            return RejectReason.OUT_OF_BOUNDS
        if msg.stamp_s > now_s + lim.future_tolerance_s:
            return RejectReason.FROM_THE_FUTURE
        if msg.stamp_s < now_s - lim.max_age_s:
            return RejectReason.TOO_OLD
        last = self._last_seq.get((s, type(msg).__name__))
        if last is not None and msg.seq <= last:
            return RejectReason.SEQUENCE_BACKWARDS
        return None

    def filter(self, inbox: list[CoordMessage], now_s: float) -> list[CoordMessage]:
        """The acceptable messages of an inbox, in stamp-then-sender order."""
        ordered = sorted(inbox, key=lambda m: (m.stamp_s if math.isfinite(m.stamp_s) else 0.0,
                                               m.sender))
        return [m for m in ordered if self.accept(m, now_s) is not None]


def limits_for(ids: tuple[int, ...], vd_mps: float, vr_max_mps: float, gain_per_s: float,
               airspeed_max_mps: float, duration_s: float, start_spread_m: float) -> GuardLimits:
    """Generous physical bounds for a mission: a message beyond them cannot be genuine.

    θ stays within twice (start spread + distance flown at the fastest speed) plus 1 km; q
    within |N| times that; v_r within its saturation, or k_c·q_max when unsaturated.
    """
    speed = max(vd_mps + (vr_max_mps if math.isfinite(vr_max_mps) else airspeed_max_mps),
                airspeed_max_mps)
    theta_max = 2.0 * (start_spread_m + speed * duration_s) + 1000.0
    q_max = len(ids) * 2.0 * theta_max
    vr = vr_max_mps if math.isfinite(vr_max_mps) else gain_per_s * q_max
    return GuardLimits(theta_max_m=theta_max, vr_max_mps=vr * (1.0 + 1e-9) + 1e-9,
                       q_max_m=q_max)
