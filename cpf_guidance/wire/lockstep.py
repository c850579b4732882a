"""The lockstep contract between autopilot stand-ins and companions (DESIGN.md, "Time").

A lockstep SITL session is deterministic because every hand-off between processes is an
explicit, ordered message, never a race against the wall clock. With frame k at simulated
time t_k = k · frame_us, a stand-in's own clock reads a_k = t_k + its boot time
(``aircraft[].standin.boot_s``, 0 by default): that is its telemetry's time_boot_ms, and
the protocol names frame k by a_k (the stand-in's clock, never a companion's guidance
clock). A companion's guidance time of frame k is g_k = a_k + its clock's offset
(:mod:`cpf_guidance.companion.clock`: 0 on the autopilot clock; with the unix clock
UNIX(t_k) − the team epoch, the same for every aircraft).

1. Start. A companion sends its start-up requests (MAV_CMD_SET_MESSAGE_INTERVAL, ...) and
   then ``CPF_LOCKSTEP_ACK(time_usec=0, flags=START)``. The stand-in takes the messages up to
   the first START as the start-up batch (anything from the companion after it and before
   frame 0 is a retry and is dropped), hands the batch to its endpoint at t = 0, and waits
   until every companion of the session has started.
2. Telemetry. For each aircraft, the stand-in sends ONE datagram: the replies to the
   companion's messages of the previous frame (COMMAND_ACK, STATUSTEXT, requested
   messages), the telemetry due at t_k in the endpoint's order, then its neighbours'
   coordination counts that changed (``CPF_LOCKSTEP_SENT``, see "Recovery"; last, because
   they are known only at the barrier, when the rest may be encoded already). The
   telemetry's bytes go to every mirror (a GCS).
3. Companion. On that datagram the companion feeds every message to its core, then (its
   GLOBAL_POSITION_INT has a new time_boot_ms) drains its coordination socket, keeps aside
   every message stamped t ≥ g_k (a faster neighbour already working on frame k), sorts the
   rest by (stamp, sender) and steps the guidance. It then sends, in this order: each
   coordination datagram to its neighbour's address; ONE datagram to the autopilot holding
   its commands (and its 1 Hz HEARTBEAT) and its links' changed coordination counts,
   followed by ``CPF_LOCKSTEP_ACK(time_usec=a_k)``.
   A companion with no time base yet (unix clock, no GPS time) runs no guidance and sends
   the ack alone.
4. Barrier. The stand-in takes a companion's commands once its ack for t_k is in, logs that
   aircraft's frame, advances its vehicle by one frame and draws (and encodes) its frame
   k+1, while the other companions still compute (aircraft share nothing, so the order does
   not change a bit; a frame k+1 that brings the aircraft a pilot's mode change or its
   companion's kill waits for the barrier). Frame k+1's datagrams go out only when every
   ack for t_k is in and every aircraft has advanced: a vehicle lost in frame k ends the
   run before any companion sees frame k+1.

Why coordination is complete at step 3 of frame k+1: companion i sent its frame-k
coordination datagrams before its frame-k ack; the stand-in sends telemetry k+1 only after
that ack; on loopback a datagram is in the receiver's queue when ``sendto`` returns, so
companion j sees i's frame-k messages before telemetry k+1. The hold-back rule makes the
other direction exact. This is the in-process bus's rule (delivered at k+1, sorted by
(stamp, sender)), so a lockstep session and ``run_inprocess(road="autopilot")`` give the
same events bit for bit. A message arriving late (stamped before g_{k−1} without any
injected delay) is counted as ``late`` by the receiver.

The hold-back rule needs the team on one time base (g_k − t_k the same for every
aircraft): one shared boot clock, or the unix clock. Stand-ins with different boot clocks
flown on the autopilot clock break it, as they break the coordination itself: a message
from an aircraft whose clock is ahead is held back until this one's clock catches up, one
whose clock is behind may be used in the frame it was sent or in the next, as the
processes happen to be scheduled (such a session is no longer deterministic).

Faults of the mission's timeline (:class:`~cpf_guidance.mission.faults.FaultTimeline`), as the
in-process autopilot road flies them:

- ``kill_companion`` at frame K: from K on the stand-in sends that companion nothing, waits
  for no ack of it and flies on with no commands (lapsing to its GUIDED loiter after 3 s);
  it reports the kill to the session, which stops the process (SIGTERM: from the others'
  side a crash, but the process still writes its logs). The companion's last step is K − 1.
- ``autopilot_link_cut`` on [S, E): the stand-in sends the companion no telemetry and
  applies none of its commands. Without telemetry a lockstep companion has no clock, so
  instead the stand-in sends it ``CPF_LOCKSTEP_TICK(time_usec=a_k)`` (with the replies it
  still owed from frame S − 1, on the first cut frame): a lockstep artefact that carries
  no telemetry. On a tick the companion declares its autopilot lost once
  ``a_k − (its last telemetry) ≥ 1 s`` (sending LEAVING to its neighbours first, like a
  frame's coordination), then acknowledges the frame with ``CPF_LOCKSTEP_ACK(a_k)`` alone.
  From E on telemetry flows again and the companion resumes.
- ``silence``: the companion sends no coordination datagram in the span (counted).

Without lockstep (a real ArduPlane, or ``cpf vehicle --realtime``) no ack or tick is ever
sent, and the companion uses coordination messages as they arrive; a cut link is silence,
and the companion's own wall clock declares the autopilot lost.

Recovery: no lost datagram stops or changes a lockstep session. On loopback datagrams are
lost only to full receive buffers (the sockets ask for :data:`RCVBUF_BYTES`), across hosts
anyway; every hand-off above is therefore recovered, and the run is the same bit for bit.

- Frame datagrams (telemetry, tick) and acks. A stand-in still waiting for a companion's
  ack re-sends that companion the frame's datagram after :data:`RESEND` (first after
  ``first_s``, the interval doubling up to ``cap_s``; all within the lockstep timeout),
  counted per aircraft as ``retransmissions``. A companion recognises a frame it has
  already answered by its frame time (the GLOBAL_POSITION_INT's time_boot_ms, or the
  tick's time_usec) and re-sends the same answer without stepping again: the same bytes,
  or, on a signed link, the same messages signed anew (the stand-in's replay check would
  refuse a copy of a frame it already had); a stand-in takes an answer once and drops its
  copies (counted, ``duplicate_answers``). START is re-sent every ``startup_retry_s``
  until telemetry flows (the stand-in takes the first, ``start_retries``).
- Coordination. Every coordination message is preceded, in its datagram, by
  ``CPF_COORD_SEQ``: its number on the link (sender → receiver, from 1). A companion puts,
  in its ack datagram, one ``CPF_LOCKSTEP_SENT(sender, receiver, count)`` per neighbour
  whose count changed in the frame; the stand-in passes each on in the receiver's next
  frame datagram (the ack and the frame datagram are each one datagram: the counts arrive
  with them or not at all). The receiver hands messages over in the sender's numbering
  (an early one waits for the gap to fill; a copy is dropped), so the mission's injected
  faults draw on each link in the sender's order as in process; and it takes a frame (feeds
  it, steps, acknowledges) only once it holds messages 1..count of every link announced.
  Missing ones it asks the sender for with ``CPF_COORD_RESEND(first, last)`` (again on
  the :data:`RESEND` schedule, giving up after :data:`COORD_GIVE_UP_S`, counted); the
  sender sends them again from what it keeps of each link. A ``kill_companion`` is
  reported to the session only after the barrier of its frame: every message the killed
  companion sent has been received by then.
- Real time keeps UDP's semantics: nothing waits, nothing is asked again; a gap in a link's
  numbering is counted as ``wire_lost``.
- Logs. A .tlog records each lockstep datagram once: a retransmission (a frame datagram, an
  answer, a coordination message sent again) is not written again when sent, nor a copy
  when received; so a clean run's tlogs stay the same run after run, even when a slow
  machine made a stand-in re-send a frame whose answer was merely late.

A mismatch (one side in lockstep, the other not) shows in the companion's first datagram:
a lockstep companion's every datagram ends with a ``CPF_LOCKSTEP_ACK`` (its first with
START), a real-time companion's never holds one. A stand-in that sees the other kind
answers that address with one ``STATUSTEXT`` (severity ERROR) that starts with
:data:`MISMATCH_PREFIX` (:func:`mismatch_text`: which side it is on). Anyone can send a
companion's identity, or an autopilot's text (a forger, a stray datagram), and no datagram
from the network ends a run or stops a companion: each side ends only if, within
:data:`MISMATCH_GRACE_S` of wall time, nothing has shown the other to be of its kind after
all:

- a lockstep stand-in, if no START has come from the companion since the datagram without
  an ack;
- a real-time stand-in, if no datagram of its kind (no ack) has come from the companion
  since the one with an ack;
- a companion, if it has taken no telemetry from its autopilot (a GLOBAL_POSITION_INT its
  core took, a lockstep tick) since the first text, and the text came more than once. A
  genuine mismatched stand-in sends it no telemetry (it never learns the address of a
  companion of the other kind) and answers each of its datagrams with the text (START or
  stream requests re-sent every ``startup_retry_s``, heartbeats); one text alone never
  stops a companion. A text followed by telemetry is ignored, counted
  (``mismatch_texts_ignored``) and said once on stderr.

The stand-in then says so on its stderr and ends its run (outcome ``lockstep_mismatch``,
exit status 2); the companion says so and stops (exit status 2). A genuine mismatch so ends
both about :data:`MISMATCH_GRACE_S` after the companion's first datagram; neither waits at
frame 0 (nor for the start timeout).
"""

from __future__ import annotations

from dataclasses import dataclass

from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.fastframe import message_builder

__all__ = ["COORD_GIVE_UP_S", "COORD_RESEND_ID", "COORD_SEQ_ID", "LOCKSTEP_ACK_ID",
           "LOCKSTEP_SENT_ID", "LOCKSTEP_TICK_ID", "MISMATCH_GRACE_S", "MISMATCH_PREFIX",
           "RCVBUF_BYTES", "RESEND",
           "START", "Backoff", "Retry", "coord_resend", "coord_seq", "frame_time_us",
           "is_lockstep_ack", "lockstep_ack", "lockstep_sent",
           "lockstep_tick", "mismatch_from", "mismatch_text"]

#: how a stand-in's STATUSTEXT tells a companion that their lockstep settings differ
MISMATCH_PREFIX = "CPF lockstep mismatch: "
#: wall time (s) a sign of a mismatch waits for its answer before it ends anything: on a
#: stand-in, a datagram of the other kind for its companion's START (lockstep) or for a
#: datagram of its own kind (real time); on a companion, a mismatch text for telemetry
MISMATCH_GRACE_S = 5.0

START = cpfmav.CPF_LOCKSTEP_FLAGS_START
LOCKSTEP_ACK_ID = cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_ACK
LOCKSTEP_TICK_ID = cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_TICK
LOCKSTEP_SENT_ID = cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_SENT
COORD_SEQ_ID = cpfmav.MAVLINK_MSG_ID_CPF_COORD_SEQ
COORD_RESEND_ID = cpfmav.MAVLINK_MSG_ID_CPF_COORD_RESEND
_Gpi = cpfmav.mavlink_map[cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT]
_Tick = cpfmav.mavlink_map[LOCKSTEP_TICK_ID]

#: SO_RCVBUF asked for by every socket of a session (bursts of hostile or genuine traffic);
#: Linux grants at most net.core.rmem_max (and reports twice what it grants).
RCVBUF_BYTES = 4 << 20


@dataclass(frozen=True, slots=True)
class Backoff:
    """A retransmission schedule: the first after ``first_s``, each next one after twice
    the previous interval, at most ``cap_s`` (wall seconds)."""

    first_s: float = 0.05
    cap_s: float = 1.0

    def start(self, now_s: float) -> Retry:
        return Retry(self, now_s + self.first_s, self.first_s)


class Retry:
    """One pending retransmission on a :class:`Backoff` schedule (``due_s``: when next)."""

    __slots__ = ("backoff", "due_s", "interval_s")

    def __init__(self, backoff: Backoff, due_s: float, interval_s: float) -> None:
        self.backoff, self.due_s, self.interval_s = backoff, due_s, interval_s

    def fire(self, now_s: float) -> bool:
        """True when due (and the next one is scheduled, the interval doubled)."""
        if now_s < self.due_s:
            return False
        self.interval_s = min(2 * self.interval_s, self.backoff.cap_s)
        self.due_s = now_s + self.interval_s
        return True


#: The schedule of every lockstep retransmission (frame datagrams, coordination requests).
RESEND = Backoff()
#: A receiver missing a neighbour's coordination message stops asking after this long and
#: takes the frame without it (counted as ``unrecovered``: the session then differs).
COORD_GIVE_UP_S = 5.0


# the messages of every frame, built without their constructors' calls
_new_ack = message_builder(cpfmav.MAVLink_cpf_lockstep_ack_message)
_new_tick = message_builder(cpfmav.MAVLink_cpf_lockstep_tick_message)
_new_sent = message_builder(cpfmav.MAVLink_cpf_lockstep_sent_message)
_new_coord_seq = message_builder(cpfmav.MAVLink_cpf_coord_seq_message)


def lockstep_ack(t_us: int, target_system: int, target_component: int = 1, *,
                 coord_sent: int = 0, start: bool = False) -> cpfmav.MAVLink_message:
    """``CPF_LOCKSTEP_ACK``: done with the frame at ``t_us`` (or, with ``start``, started)."""
    return _new_ack(
        0 if start else t_us, coord_sent & 0xFFFFFFFF, target_system, target_component,
        START if start else 0)


def is_lockstep_ack(msg: cpfmav.MAVLink_message) -> bool:
    return msg.get_msgId() == LOCKSTEP_ACK_ID


def lockstep_tick(t_us: int, target_system: int, target_component: int = 191
                  ) -> cpfmav.MAVLink_message:
    """``CPF_LOCKSTEP_TICK``: frame ``t_us`` has begun (to a companion whose link is cut)."""
    return _new_tick(t_us, target_system, target_component)


def lockstep_sent(sender: int, receiver: int, count: int, target_system: int,
                  target_component: int = 0) -> cpfmav.MAVLink_message:
    """``CPF_LOCKSTEP_SENT``: ``sender`` has sent ``receiver`` ``count`` coordination
    messages so far."""
    return _new_sent(count & 0xFFFFFFFF, sender, receiver, target_system, target_component)


def coord_seq(seq: int, receiver: int) -> cpfmav.MAVLink_message:
    """``CPF_COORD_SEQ``: the coordination message that follows is number ``seq`` of the
    link to ``receiver``."""
    return _new_coord_seq(seq & 0xFFFFFFFF, receiver, 0)


def coord_resend(first_seq: int, last_seq: int, sender: int) -> cpfmav.MAVLink_message:
    """``CPF_COORD_RESEND``: ``sender``, send me your messages first..last again."""
    return cpfmav.MAVLink_cpf_coord_resend_message(first_seq & 0xFFFFFFFF,
                                                   last_seq & 0xFFFFFFFF, sender, 0)


def frame_time_us(msgs) -> int | None:
    """The stand-in's time of the frame a datagram from it belongs to: its
    GLOBAL_POSITION_INT's time_boot_ms · 1000, or its tick's time_usec; None for neither."""
    for m in msgs:
        cls = type(m)  # a message's class is its id's (cpfmav.mavlink_map)
        if cls is _Gpi:
            return int(m.time_boot_ms) * 1000
        if cls is _Tick:
            return int(m.time_usec)
    return None


def mismatch_text(autopilot_lockstep: bool) -> cpfmav.MAVLink_message:
    """The stand-in's ``STATUSTEXT`` to a companion whose lockstep setting is not its own
    (``autopilot_lockstep``: the stand-in's), within STATUSTEXT's 50 characters."""
    side = "autopilot is lockstep" if autopilot_lockstep else "autopilot is real time"
    return cpfmav.MAVLink_statustext_message(cpfmav.MAV_SEVERITY_ERROR,
                                             (MISMATCH_PREFIX + side).encode())


def mismatch_from(msg: cpfmav.MAVLink_message) -> bool | None:
    """For a stand-in's mismatch STATUSTEXT: whether the stand-in runs in lockstep; None for
    any other message."""
    if msg.get_msgId() != cpfmav.MAVLINK_MSG_ID_STATUSTEXT:
        return None
    text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
    text = text.split("\0", 1)[0]
    if not text.startswith(MISMATCH_PREFIX):
        return None
    return text.endswith("lockstep")
