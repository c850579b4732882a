"""Validation of coordination messages before they touch the guidance.

Everything a neighbour sends arrives from the network, so it is checked field by field before
the coordinator sees it: the sender must be in the mission's roster and a neighbour in the
graph; numbers must be finite and physically possible; the time stamp may be neither in the
future (beyond a clock tolerance) nor older than ``max_age_s``; sequence numbers must increase
per sender and per kind. A rejected message is counted by :class:`RejectReason` and dropped;
nothing raises.

What θ can be (the physics, never the planned duration). Every agent's coordination state
obeys θ̇_j = v_d + v_r,j with |v_r,j| ≤ B (``vr_max_mps``: the saturation, or k_c·q_max when
unsaturated), and v_d is the team's one constant. So:

- against the last θ accepted from the same neighbour, (s', θ'), a new (s, θ) is possible only if
  |θ − θ' − v_d (s − s')| ≤ B |s − s'| + slack. The bound grows with the time since that
  neighbour's previous stamp, not with flight time: after an hour at θ ≈ 50 km a genuine
  message 0.5 s after the last one may differ from the prediction by B·0.5 s + slack, and a
  forged jump of a kilometre is refused. (No reduction modulo a lap here: one coordinator's θ
  is continuous, and the receiving coordinator does not reduce θ either, so a neighbour
  claiming to be whole laps away is not a neighbour it could coordinate with.)
- the first θ heard from a neighbour is compared with the receiver's own θ_i (when it knows
  it): both started within ``spread_m`` of each other and their difference changes by at most
  2B per second, so |θ_j − θ_i| ≤ spread + 2B (s − t_own) + B |now − s| + slack, where t_own is
  when the receiver engaged. On a closed path (lap L) the difference is reduced modulo L
  before the comparison (a receiver that restarts takes the nearest point of the path on lap
  zero): the check then never admits more than L/2, however long the flight. Without its own θ
  the receiver takes the first message on trust (signing is what protects that first one).

The guard is sans-IO and owns no clock: ``now_s`` is the receiving agent's guidance time
(its companion's clock: the autopilot's time, or the team's UNIX time; the stamps must be on
the same time base for the window to mean anything).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from cpf_guidance.core.rejects import RejectReason
from cpf_guidance.core.types import CoordMessage, CoordUpdate, StateReply, inbox_order

__all__ = ["RejectReason", "GuardLimits", "OwnTheta", "MessageGuard", "limits_for"]

# relative rounding of θ: the sender anchors θ at each event, the receiver predicts it from the
# previous anchor; the two sums differ by a few ulps of |θ|
_THETA_RTOL = 1e-9


@dataclass(frozen=True, slots=True)
class GuardLimits:
    """Bounds of a mission on what a coordination message may say.

    Attributes
    ----------
    vd_mps : v_d, the team's reference speed (θ̇ = v_d + v_r), m/s.
    vr_max_mps : largest |v_r| B (the saturation, or k_c·q_max when unsaturated), m/s.
    q_max_m : largest |q| (inf when v_r saturates: the receiver does not use q, and with a
        saturated v_r the disagreement it measures can grow), m.
    spread_m : largest |θ_i − θ_j| when the team engages (twice the start spread plus a
        margin), m.
    lap_m : length of a closed reference path (θ differences are compared modulo it at first
        contact), inf for an open path, m.
    slack_m : allowance on every θ comparison (a neighbour's companion that restarts takes θ
        from its estimated position again), m.
    future_tolerance_s : how far ahead of our clock a stamp may be (clock offsets, jitter).
    max_age_s : how old a stamp may be.
    """

    vd_mps: float
    vr_max_mps: float
    q_max_m: float
    spread_m: float
    lap_m: float = math.inf
    slack_m: float = 10.0
    future_tolerance_s: float = 0.5
    max_age_s: float = 10.0


@dataclass(frozen=True, slots=True)
class OwnTheta:
    """What the receiver knows of itself: θ_i at ``now_s`` (m) and when it engaged (s)."""

    theta_m: float
    engaged_s: float


@dataclass
class MessageGuard:
    """Per-agent validator: ``accept(msg, now_s, own)`` → the message, or None (counted)."""

    own_id: int
    roster: frozenset[int]
    neighbours: frozenset[int]
    limits: GuardLimits
    rejected: Counter = field(default_factory=Counter)
    _last_seq: dict[tuple[int, str], int] = field(default_factory=dict)
    _last_theta: dict[int, tuple[float, float]] = field(default_factory=dict)  # (stamp, θ)

    def _reject(self, reason: RejectReason) -> None:
        self.rejected[reason.value] += 1

    def accept(self, msg: CoordMessage, now_s: float,
               own: OwnTheta | None = None) -> CoordMessage | None:
        reason = self.check(msg, now_s, own)
        if reason is not None:
            self._reject(reason)
            return None
        key = (msg.sender, type(msg).__name__)
        self._last_seq[key] = msg.seq
        if isinstance(msg, (CoordUpdate, StateReply)):
            last = self._last_theta.get(msg.sender)
            if last is None or msg.stamp_s >= last[0]:
                self._last_theta[msg.sender] = (msg.stamp_s, msg.theta_m)
        return msg

    def check(self, msg: CoordMessage, now_s: float,
              own: OwnTheta | None = None) -> RejectReason | None:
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
        for x in nums:
            if not math.isfinite(x):
                return RejectReason.NOT_FINITE
        lim = self.limits
        if isinstance(msg, (CoordUpdate, StateReply)):
            if abs(msg.vr_mps) > lim.vr_max_mps or not self.theta_possible(msg, now_s, own):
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

    def theta_possible(self, msg: CoordUpdate | StateReply, now_s: float,
                       own: OwnTheta | None = None) -> bool:
        """Whether the θ of ``msg`` is reachable (see the module docstring for the law)."""
        lim = self.limits
        b = lim.vr_max_mps
        last = self._last_theta.get(msg.sender)
        if last is not None:
            stamp0, theta0 = last
            dt = msg.stamp_s - stamp0
            miss = abs(msg.theta_m - theta0 - lim.vd_mps * dt)
            tol = b * abs(dt) + lim.slack_m + _THETA_RTOL * max(abs(msg.theta_m), abs(theta0))
            return miss <= tol
        if own is None:
            return True
        # own θ at the message's stamp, to within B·|now − stamp|
        mine = own.theta_m - lim.vd_mps * (now_s - msg.stamp_s)
        diff = msg.theta_m - mine
        if math.isfinite(lim.lap_m):
            diff -= lim.lap_m * round(diff / lim.lap_m)
        tol = (lim.spread_m + 2.0 * b * max(msg.stamp_s - own.engaged_s, 0.0)
               + b * abs(now_s - msg.stamp_s) + lim.slack_m
               + _THETA_RTOL * max(abs(msg.theta_m), abs(own.theta_m)))
        return abs(diff) <= tol

    def filter(self, inbox: list[CoordMessage], now_s: float,
               own: OwnTheta | None = None) -> list[CoordMessage]:
        """The acceptable messages of an inbox, in stamp-then-sender order."""
        ordered = sorted(inbox, key=inbox_order)
        return [m for m in ordered if self.accept(m, now_s, own) is not None]


def limits_for(ids: tuple[int, ...], vd_mps: float, vr_max_mps: float, gain_per_s: float,
               start_spread_m: float, lap_m: float = math.inf) -> GuardLimits:
    """Physical bounds for a mission: a message beyond them cannot be genuine.

    At engagement θ_i − θ_j lies within twice the start spread plus 1 km (``spread_m``). v_r
    within its saturation; unsaturated, within k_c·q_max with q_max = |N|·spread (the
    consensus does not widen the disagreement it starts from, Theorem 1). No bound depends on
    how long the flight lasts.
    """
    spread = 2.0 * start_spread_m + 1000.0
    if math.isfinite(vr_max_mps):
        vr, q_max = vr_max_mps, math.inf
    else:
        q_max = len(ids) * spread
        vr = gain_per_s * q_max
    return GuardLimits(vd_mps=vd_mps, vr_max_mps=vr * (1.0 + 1e-9) + 1e-9, q_max_m=q_max,
                       spread_m=spread, lap_m=lap_m)
