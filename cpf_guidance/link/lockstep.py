"""The lockstep contract between autopilot stand-ins and companions (DESIGN.md, "Time").

A lockstep SITL session is deterministic because every hand-off between processes is an
explicit, ordered message, never a race against the wall clock. With frame k at simulated
time t_k = k · frame_us:

1. Start. A companion sends its start-up requests (MAV_CMD_SET_MESSAGE_INTERVAL, ...) and
   then ``CPF_LOCKSTEP_ACK(time_usec=0, flags=START)``. The stand-in takes the messages up to
   the first START as the start-up batch (anything from the companion after it and before
   frame 0 is a retry and is dropped), hands the batch to its endpoint at t = 0, and waits
   until every companion of the session has started.
2. Telemetry. For each aircraft, the stand-in sends ONE datagram: the replies to the
   companion's messages of the previous frame (COMMAND_ACK, STATUSTEXT, requested
   messages), then the telemetry due at t_k, in the endpoint's order. The same bytes go to
   every mirror (a GCS).
3. Companion. On that datagram the companion feeds every message to its core, then (its
   GLOBAL_POSITION_INT has a new time_boot_ms) drains its coordination socket, keeps aside
   every message stamped t ≥ t_k (a faster neighbour already working on frame k), sorts the
   rest by (stamp, sender) and steps the guidance. It then sends, in this order: each
   coordination datagram to its neighbour's address; ONE datagram to the autopilot holding
   its commands (and its 1 Hz HEARTBEAT) followed by ``CPF_LOCKSTEP_ACK(time_usec=t_k)``.
4. Barrier. The stand-in applies every companion's commands only when all acks for t_k are
   in, then logs the frame and advances every vehicle by one frame.

Why coordination is complete at step 3 of frame k+1: companion i sent its frame-k
coordination datagrams before its frame-k ack; the stand-in sends telemetry k+1 only after
that ack; on loopback a datagram is in the receiver's queue when ``sendto`` returns, so
companion j sees i's frame-k messages before telemetry k+1. The hold-back rule makes the
other direction exact. This is the in-process bus's rule (delivered at k+1, sorted by
(stamp, sender)), so a lockstep session and ``run_inprocess(road="autopilot")`` give the
same events bit for bit. A message arriving late (stamped before t_{k−1} without any
injected delay) is counted as ``late`` by the receiver.

Without lockstep (a real ArduPlane, or ``cpf vehicle --realtime``) no ack is ever sent, and
the companion uses coordination messages as they arrive.
"""

from __future__ import annotations

from cpf_guidance.link import cpfmav

__all__ = ["LOCKSTEP_ACK_ID", "START", "is_lockstep_ack", "lockstep_ack"]

START = cpfmav.CPF_LOCKSTEP_FLAGS_START
LOCKSTEP_ACK_ID = cpfmav.MAVLINK_MSG_ID_CPF_LOCKSTEP_ACK


def lockstep_ack(t_us: int, target_system: int, target_component: int = 1, *,
                 coord_sent: int = 0, start: bool = False) -> cpfmav.MAVLink_message:
    """``CPF_LOCKSTEP_ACK``: done with the frame at ``t_us`` (or, with ``start``, started)."""
    return cpfmav.MAVLink_cpf_lockstep_ack_message(
        0 if start else t_us, coord_sent & 0xFFFFFFFF, target_system, target_component,
        START if start else 0)


def is_lockstep_ack(msg: cpfmav.MAVLink_message) -> bool:
    return msg.get_msgId() == LOCKSTEP_ACK_ID
