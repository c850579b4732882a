"""One agent's side of the decentralized consensus on path parameters (Section III).

Equations (MATH.md):
- virtual target     γ̇_i = v_d + v_r,i                                           (12)
- coordination state θ_i = γ_i − s_i,  q_i = Σ_{j∈N_i} (θ_i − θ_j)
- control            v_r,i = sat(−k_c q_i(t_k^i), ±v_r,max), held on [t_k^i, t_{k+1}^i)  (14)/(18)
- trigger            mixed rule |q̃_i| ≤ β_i |q_i| + μ, lower bound b_i, refresh T_max
                     (see :mod:`cpf_guidance.core.trigger`).

Knowledge. v_d is the same constant for the whole team and known to all (every aircraft
flies the same mission file), so agent i reconstructs a neighbour's θ_j(t) exactly from the
last (stamp, θ_j, v_r,j) it received (the predictive broadcast). Its own γ_i is anchored the
same way at its own last event, γ_i(t) = γ_i(t_k) + (v_d + v_r,i)(t − t_k), so the value a
neighbour predicts for i is bit-for-bit the value i uses.

Modes: ``periodic`` (an update at every guidance step, the paper's baseline), ``event``
(rule checked at every step), ``self`` (the next event time computed in advance, exactly, and
recomputed whenever what i knows changes). Protocols: ``broadcast`` (an event sends one
time-stamped update to each neighbour) and ``query`` (the paper's: at its event i asks each
neighbour for its θ_j, and completes the event when all have replied: 2|N_i| + 1 data
exchanges).

Robustness: a neighbour not heard from for ``silence_timeout_s`` is dropped from the local
Laplacian and re-admitted when it speaks again; a neighbour that announces LEAVING is left out
until it rejoins. Every outcome is counted in :class:`CoordinationCounters`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from cpf_guidance.core.trigger import rule_margin, time_to_violation
from cpf_guidance.core.types import (
    CoordMessage, CoordUpdate, MessageKind, Outbound, StateQuery, StateReply, inbox_order,
)

__all__ = [
    "Mode",
    "ProtocolKind",
    "CoordinationParams",
    "CoordinationCounters",
    "NeighbourView",
    "Coordinator",
    "EventRecord",
]

TIME_TOL_S = 1e-9


class Mode(enum.Enum):
    PERIODIC = "periodic"
    EVENT = "event"
    SELF = "self"


class ProtocolKind(enum.Enum):
    BROADCAST = "broadcast"
    QUERY = "query"


@dataclass(frozen=True, slots=True)
class CoordinationParams:
    """Frozen parameters of one agent's coordination.

    Attributes
    ----------
    agent_id, neighbours : this aircraft's id and its neighbours' ids in the graph.
    n_agents : N, the team size (for the lower bound).
    vd_mps : v_d, the reference speed along the reference path (γ per second).
    along_m : s_i, the along-track offset; θ_i = γ_i − s_i.
    beta, mu_m : the mixed rule's β_i ∈ (0, 1) and absolute floor μ ≥ 0 (m).
    lower_bound_s : b_i (s); refresh_s : T_max (s, ``inf`` for none).
    gain : k_c (1/s); vr_max_mps : saturation of v_r.
    silence_timeout_s : drop a neighbour silent for longer than this (``inf``: never).
    query_timeout_s : in the query protocol, complete an event after this long with the
        replies that came (the others predicted from what is known).
    """

    agent_id: int
    neighbours: tuple[int, ...]
    n_agents: int
    vd_mps: float
    along_m: float = 0.0
    mode: Mode = Mode.SELF
    protocol: ProtocolKind = ProtocolKind.BROADCAST
    beta: float = 0.3
    mu_m: float = 0.0
    lower_bound_s: float = 0.0
    refresh_s: float = math.inf
    gain: float = 1.0
    vr_max_mps: float = math.inf
    silence_timeout_s: float = math.inf
    query_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.beta < 1.0:
            raise ValueError(f"beta must lie in (0, 1), got {self.beta}")
        if self.mu_m < 0.0:
            raise ValueError(f"mu_m must be ≥ 0, got {self.mu_m}")
        if self.agent_id in self.neighbours:
            raise ValueError("an agent cannot be its own neighbour")


@dataclass(slots=True)
class NeighbourView:
    """What agent i knows of neighbour j: its last (stamp, θ, v_r), and whether it counts."""

    theta_m: float
    vr_mps: float
    stamp_s: float
    seq: int = -1
    heard_s: float = -math.inf  # i's time when j was last heard from
    active: bool = True  # counted in q_i and ξ_i
    left: bool = False  # j announced LEAVING
    known: bool = True  # False until a prior or a message gives its state

    def theta_at(self, t_s: float, vd_mps: float) -> float:
        return self.theta_m + (vd_mps + self.vr_mps) * (t_s - self.stamp_s)


@dataclass(slots=True)
class CoordinationCounters:
    events: int = 0
    refreshes: int = 0
    messages_sent: int = 0
    exchanges: int = 0  # the paper's accounting: queries + replies + one broadcast per event
    messages_received: int = 0
    ignored: dict[str, int] = field(default_factory=dict)
    vr_saturated_s: float = 0.0
    dropped: list[tuple[float, int, str]] = field(default_factory=list)  # (t, neighbour, why)

    def ignore(self, reason: str) -> None:
        self.ignored[reason] = self.ignored.get(reason, 0) + 1


@dataclass(frozen=True, slots=True)
class EventRecord:
    """One completed event of this agent."""

    t_s: float
    kind: MessageKind
    q_m: float
    vr_mps: float
    theta_m: float


class Coordinator:
    """The stateful runner of one agent's coordination; all laws are the pure functions of
    :mod:`cpf_guidance.core.trigger`. Call :meth:`start` once, then :meth:`step` every frame."""

    def __init__(self, params: CoordinationParams) -> None:
        self.p = params
        self.views: dict[int, NeighbourView] = {}
        self._view_ids: tuple[int, ...] = ()  # sorted keys of views (set by start() only)
        self._views_by_id: tuple[NeighbourView, ...] = ()  # views[j] for j in _view_ids
        self.counters = CoordinationCounters()
        self.events: list[EventRecord] = []
        self.started = False
        # own state, anchored at the last event
        self.gamma_k = 0.0
        self.t_k = 0.0
        self.vr = 0.0
        self.q_ref = 0.0
        self.seq = 0
        self.next_event_s = math.inf
        self._schedule_dirty = True
        self._pending_query: dict | None = None
        self._rule_time = math.inf
        self._query_seq = 0
        self._reply_seq = 0
        self._outbox: list[Outbound] = []
        self._engaged = True
        self._t_last = None
        # which per-step checks can ever apply (the parameters are frozen)
        self._vr_capped = math.isfinite(params.vr_max_mps)
        self._silence_checked = math.isfinite(params.silence_timeout_s)

    # ----------------------------------------------------------------- state
    def gamma(self, t_s: float) -> float:
        return self.gamma_k + (self.p.vd_mps + self.vr) * (t_s - self.t_k)

    def theta(self, t_s: float) -> float:
        return self.gamma(t_s) - self.p.along_m

    def active_views(self) -> list[tuple[int, NeighbourView]]:
        """The neighbours counted in q_i and ξ_i, by id."""
        views = self.views
        return [(j, v) for j in self._view_ids if (v := views[j]).active and v.known]

    def q(self, t_s: float) -> float:
        """q_i(t) from what i knows now: Σ_j (θ_i(t) − θ_j(t)) over the active views, in id
        order (each term as :meth:`NeighbourView.theta_at` writes θ_j)."""
        return self.q_of_theta(t_s, self.theta(t_s))

    def q_of_theta(self, t_s: float, th: float) -> float:
        """:meth:`q` for a caller that has θ_i(t) = :meth:`theta` already."""
        vd = self.p.vd_mps
        q = 0  # summed from the left from 0, as sum() does (the same float additions)
        for v in self._views_by_id:
            if v.active and v.known:
                q += th - (v.theta_m + (vd + v.vr_mps) * (t_s - v.stamp_s))
        return q

    def xi(self) -> float:
        """ξ_i = Σ_j (v_r,i − v_r,j): the slope of q_i until the next change of knowledge."""
        return sum(self.vr - v.vr_mps for _, v in self.active_views())

    # ----------------------------------------------------------------- life cycle
    def start(self, t_s: float, gamma0_m: float, priors: dict[int, float] | None = None,
              inbox: list[CoordMessage] = ()) -> list[Outbound]:
        """Engage at ``t_s`` with γ_i = ``gamma0_m``. ``priors`` maps neighbour ids to their θ at
        ``t_s`` when the mission states it (all start together, v_r = 0); unknown neighbours
        are left out of q_i until heard from. The first event happens now."""
        self.started = True
        self.gamma_k, self.t_k, self.vr = gamma0_m, t_s, 0.0
        self._t_last = t_s
        for j in self.p.neighbours:
            if priors is not None and j in priors:
                self.views[j] = NeighbourView(priors[j], 0.0, t_s, heard_s=t_s)
            else:
                self.views[j] = NeighbourView(0.0, 0.0, t_s, heard_s=t_s, known=False)
        self._view_ids = tuple(sorted(self.views))
        self._views_by_id = tuple(self.views[j] for j in self._view_ids)
        for msg in sorted(inbox, key=inbox_order):
            self._receive(t_s, msg)
        self._event(t_s, MessageKind.EVENT | MessageKind.INITIAL)
        return self._flush()

    def leave(self, t_s: float) -> list[Outbound]:
        """Announce that this aircraft stops coordinating (out of GUIDED, autopilot lost)."""
        if self._engaged and self.started:
            self._engaged = False
            self._pending_query = None
            self.seq += 1  # every announcement has its own sequence number
            self._broadcast(t_s, MessageKind.LEAVING)
        return self._flush()

    def rejoin(self, t_s: float) -> list[Outbound]:
        """Back in coordination: a fresh event, announced as REJOIN."""
        if not self._engaged:
            self._engaged = True
            self._advance_clock(t_s)
            for v in self.views.values():  # we were not listening: nobody was silent to us
                v.heard_s = max(v.heard_s, t_s)
            self._event(t_s, MessageKind.EVENT | MessageKind.REJOIN)
        return self._flush()

    # ----------------------------------------------------------------- one frame
    def step(self, t_s: float, inbox: list[CoordMessage]) -> list[Outbound]:
        """Take the frame's messages (in :func:`~cpf_guidance.core.types.inbox_order`), decide
        whether an event is due, and return the messages to send."""
        if not self.started:
            raise RuntimeError("Coordinator.start() must be called before step()")
        if self._vr_capped:
            self._advance_clock(t_s)
        else:  # no saturation time to accumulate
            self._t_last = t_s
        if inbox:
            for msg in sorted(inbox, key=inbox_order):
                self._receive(t_s, msg)
        if self._silence_checked:
            self._check_silence(t_s)
        if not self._engaged:
            return self._flush()
        if self._pending_query is not None:
            self._progress_query(t_s)
        elif self._due(t_s):
            kind = MessageKind.EVENT
            if self.p.mode is not Mode.PERIODIC and not self._rule_due(t_s) and \
                    t_s - self.t_k >= self.p.refresh_s - TIME_TOL_S:
                kind = MessageKind.REFRESH
            self._begin_event(t_s, kind)
        return self._flush()

    def _advance_clock(self, t_s: float) -> None:
        if self._t_last is not None and self._vr_capped:
            dt = t_s - self._t_last
            if abs(self.vr) >= self.p.vr_max_mps:
                self.counters.vr_saturated_s += max(dt, 0.0)
        self._t_last = t_s

    # ----------------------------------------------------------------- triggering
    def rule_margin(self, t_s: float) -> float:
        """|q̃_i| − (β|q_i| + μ) now (positive: the rule is violated)."""
        return rule_margin(self.q_ref, self.q(t_s), self.p.beta, self.p.mu_m)

    def _rule_due(self, t_s: float) -> bool:
        """Self mode: the time scheduled in advance has come. Event mode: the rule holds no
        longer at this instant, with the same 1 ns timing tolerance (a root that falls on a
        frame boundary up to roundoff counts as reached in both modes)."""
        if self.p.mode is Mode.SELF:
            return t_s >= self._scheduled_rule_time(t_s) - TIME_TOL_S
        margin = self.rule_margin(t_s)
        if margin > 0.0:
            return True
        slope = (1.0 + self.p.beta) * abs(self.xi())  # |d margin / dt| can be no larger
        return margin > -slope * TIME_TOL_S and time_to_violation(
            self.q_ref, self.q(t_s), self.xi(), self.p.beta, self.p.mu_m) <= TIME_TOL_S

    def _scheduled_rule_time(self, t_s: float) -> float:
        """The first time at or after max(now, t_k + b_i) at which the rule is violated, from
        what is known now (q is linear in t until the knowledge changes). Searching from the
        end of the lower bound, rather than from now, makes the schedule fire exactly where a
        check of the rule at every step after b_i would (the ``event`` mode)."""
        if self._schedule_dirty:
            xi = self.xi()
            # what is known now fixes q back to the newest stamp it rests on, so search from
            # there: a violation that began between a neighbour's stamp and the arrival of its
            # news is due now
            since = min(t_s, max([self.t_k, *(v.stamp_s for _, v in self.active_views())]))
            start = max(since, self.t_k + self.p.lower_bound_s)
            q_start = self.q(t_s) + xi * (start - t_s)
            y = time_to_violation(self.q_ref, q_start, xi, self.p.beta, self.p.mu_m)
            self._rule_time = start + y
            self._schedule_dirty = False
        return self._rule_time

    def _due(self, t_s: float) -> bool:
        p = self.p
        mode = p.mode
        if mode is Mode.PERIODIC:
            return True
        since = t_s - self.t_k
        if since >= p.refresh_s - TIME_TOL_S:
            return True
        if mode is Mode.SELF:  # the schedule kept current inside the lower bound too
            rule_time = self._scheduled_rule_time(t_s)
            return since >= p.lower_bound_s - TIME_TOL_S and t_s >= rule_time - TIME_TOL_S
        if since < p.lower_bound_s - TIME_TOL_S:
            return False
        return self._rule_due(t_s)

    # ----------------------------------------------------------------- events
    def _begin_event(self, t_s: float, kind: MessageKind) -> None:
        if self.p.protocol is ProtocolKind.QUERY and self.active_views():
            self._query_seq += 1
            self._pending_query = {"seq": self._query_seq, "t0": t_s, "kind": kind,
                                   "waiting": {j for j, _ in self.active_views()}}
            for j, _ in self.active_views():
                self._send(j, StateQuery(self.p.agent_id, t_s, self._query_seq))
            self.counters.exchanges += len(self._pending_query["waiting"])
        else:
            self._event(t_s, kind)

    def _progress_query(self, t_s: float) -> None:
        pq = self._pending_query
        assert pq is not None
        pq["waiting"] = {j for j in pq["waiting"] if j in self.views and self.views[j].active}
        if not pq["waiting"] or t_s - pq["t0"] >= self.p.query_timeout_s - TIME_TOL_S:
            self._pending_query = None
            self._event(t_s, pq["kind"])

    def _event(self, t_s: float, kind: MessageKind) -> None:
        """Sample q_i, set the held correction, announce it."""
        self.gamma_k = self.gamma(t_s)
        self.t_k = t_s
        q_now = self.q(t_s)
        self.q_ref = q_now
        vr = -self.p.gain * q_now
        self.vr = max(-self.p.vr_max_mps, min(self.p.vr_max_mps, vr))
        self.seq += 1
        self.counters.events += 1
        if kind & MessageKind.REFRESH:
            self.counters.refreshes += 1
        self.events.append(EventRecord(t_s, kind, q_now, self.vr, self.theta(t_s)))
        self._broadcast(t_s, kind)
        self.counters.exchanges += 1 if self.active_views() or self.p.neighbours else 0
        self._schedule_dirty = True

    def _broadcast(self, t_s: float, kind: MessageKind) -> None:
        msg = CoordUpdate(self.p.agent_id, t_s, self.theta(t_s), self.vr, self.q_ref,
                          self.seq, kind)
        for j in self.p.neighbours:
            v = self.views.get(j)
            if v is not None and v.left:
                continue
            self._send(j, msg)

    def _send(self, dest: int, msg: CoordMessage) -> None:
        self._outbox.append(Outbound(dest, msg))
        self.counters.messages_sent += 1

    def _flush(self) -> list[Outbound]:
        out, self._outbox = self._outbox, []
        return out

    # ----------------------------------------------------------------- receiving
    def _receive(self, t_s: float, msg: CoordMessage) -> None:
        j = msg.sender
        if j not in self.p.neighbours:
            self.counters.ignore("not_a_neighbour")
            return
        self.counters.messages_received += 1
        view = self.views[j]
        if isinstance(msg, StateQuery):
            self._mark_heard(t_s, j, view)
            if self._engaged:
                self._reply_seq += 1
                self._send(j, StateReply(self.p.agent_id, t_s, self.theta(t_s), self.vr,
                                         msg.seq, self._reply_seq))
                self.counters.exchanges += 1
            return
        if isinstance(msg, StateReply):
            self._mark_heard(t_s, j, view)
            if msg.stamp_s >= view.stamp_s:
                view.theta_m, view.vr_mps, view.stamp_s = msg.theta_m, msg.vr_mps, msg.stamp_s
                view.known = True
                self._schedule_dirty = True
            pq = self._pending_query
            if pq is not None and msg.query_seq == pq["seq"]:
                pq["waiting"].discard(j)
            return
        # CoordUpdate
        if msg.seq <= view.seq:
            self.counters.ignore("old_sequence")
            return
        view.seq = msg.seq
        if msg.kind & MessageKind.LEAVING:
            view.heard_s = t_s
            if view.active:
                self.counters.dropped.append((t_s, j, "left"))
            view.left, view.active = True, False
            self._schedule_dirty = True
            return
        view.left = False
        self._mark_heard(t_s, j, view)
        if msg.stamp_s >= view.stamp_s or not view.known:
            view.theta_m, view.vr_mps, view.stamp_s = msg.theta_m, msg.vr_mps, msg.stamp_s
        view.known = True
        self._schedule_dirty = True

    def _mark_heard(self, t_s: float, j: int, view: NeighbourView) -> None:
        view.heard_s = t_s
        if not view.active and not view.left:
            view.active = True
            self.counters.dropped.append((t_s, j, "readmitted"))
            self._schedule_dirty = True

    def _check_silence(self, t_s: float) -> None:
        # away from coordination, neighbours rightly stop talking to us
        if not self._silence_checked or not self._engaged:
            return
        for j, v in self.views.items():
            if v.active and t_s - v.heard_s > self.p.silence_timeout_s + TIME_TOL_S:
                v.active = False
                self.counters.dropped.append((t_s, j, "silent"))
                self._schedule_dirty = True
