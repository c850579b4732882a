"""Why something that arrived from outside was refused: one enum for every link and check.

A :class:`RejectReason` is a ``str`` (:class:`enum.StrEnum`): its value is the key under
which run summaries, ``cpf companion`` status lines and the SITL's totals count it, so
``RejectReason.BAD_CRC == "bad_crc"`` and a counter keyed by the enum reads as one keyed by
the strings. Who refuses what:

- the codec (:class:`cpf_guidance.wire.codec.LinkCodec`): bytes and frames;
- the coordination guard (:class:`cpf_guidance.core.guard.MessageGuard`): what a decoded
  coordination message says;
- the neighbour link (:class:`cpf_guidance.companion.neighbours.NeighbourLink`): its own
  numbering and addressing;
- the autopilot link and the stand-in's companion link: who may speak on them.
"""

from __future__ import annotations

import enum

__all__ = ["RejectReason"]


class RejectReason(enum.StrEnum):
    # the codec: bytes and frames of a datagram or stream
    JUNK = "junk"  # bytes that start no frame
    TRUNCATED = "truncated"  # a header claims more bytes than the datagram holds
    BAD_FLAGS = "bad_flags"  # unknown MAVLink 2 incompatibility flags
    UNKNOWN_MESSAGE = "unknown_message"  # message id not in the dialect (CRC unverifiable)
    BAD_CRC = "bad_crc"
    MALFORMED = "malformed"  # any other decoding failure
    UNSIGNED = "unsigned"  # signing required, frame unsigned (MAVLink 1 included)
    BAD_SIGNATURE = "bad_signature"
    REPLAY = "replay"  # signing time stamp not newer than the stream's last
    STALE_STREAM = "stale_stream"  # a new stream more than 60 s behind our time stamp
    NOT_FINITE = "not_finite"  # a coordination value is NaN or infinite (codec and guard)
    WRONG_TARGET = "wrong_target"  # addressed to another system

    # the coordination guard: what a message says
    UNKNOWN_SENDER = "unknown_sender"  # guard: not in the roster; neighbour link: no neighbour
    NOT_A_NEIGHBOUR = "not_a_neighbour"  # in the roster, but not linked to us
    FROM_SELF = "from_self"  # claims our own id
    OUT_OF_BOUNDS = "out_of_bounds"
    FROM_THE_FUTURE = "from_the_future"
    TOO_OLD = "too_old"
    SEQUENCE_BACKWARDS = "sequence_backwards"

    # the neighbour link: its numbering and addressing
    NO_ADDRESS = "no_address"  # an outbound message to an aircraft without an address
    NOT_COORDINATION = "not_coordination"  # a MAVLink message that is not CPF_*
    SEQ_OUT_OF_WINDOW = "seq_out_of_window"  # a link number too far ahead of the last in order
    RESEND_REQUEST_REFUSED = "resend_request_refused"  # from a non-neighbour, or not to us

    # who may speak on a link (the autopilot link, the stand-in's companion link)
    WRONG_ADDRESS = "wrong_address"  # the expected identity from an unexpected address
    NOT_COMPANION = "not_companion"  # another system than the companion (heartbeats aside)
    BEFORE_START = "before_start"  # the companion's identity before the session started
    OTHER_LOCKSTEP_KIND = "other_lockstep_kind"  # the companion's identity, of the other
    # lockstep kind (a stand-in answers it with the mismatch text, wire/lockstep.py)
