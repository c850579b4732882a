"""MAVLink codec for one link: bytes ⇄ messages, core coordination types ⇄ the CPF dialect.

Sans-IO: a :class:`LinkCodec` turns messages into bytes (:meth:`LinkCodec.encode`) and
datagrams into messages (:meth:`LinkCodec.decode_datagram`), or the bytes of a stream (TCP,
a serial port) as they arrive (:meth:`LinkCodec.decode_stream`, the same splitter keeping
an unfinished frame for the next read); it never touches a socket or a clock. It wraps two generated ``MAVLink`` objects of the project's dialect
(:mod:`cpf_guidance.wire.cpfmav`): one that packs (sequence numbers, outgoing signature) and
one that only decodes single, already delimited frames.

Robust parsing (docs/FACTS.md, MAVLink): a datagram is parsed on its own, from a fresh state, so a
forged header claiming a long payload cannot swallow the next datagram. Inside a datagram the
frame splitter is ours: it finds a start marker, takes the length from the header, has
pymavlink decode exactly that frame (CRC with CRC_EXTRA), and on any structural failure
resynchronises one byte further on, so good frames behind a bad one are still found.
:meth:`LinkCodec.decode_datagram` never raises; every rejected region is counted once, by
:class:`RejectReason` reason.

Signing (MAVLink 2): with a :class:`SigningConfig` the codec signs what it sends and accepts
only correctly signed frames. The check is ours, not pymavlink's: pymavlink's
``check_signature`` records a stream's time stamp before it verifies the signature, so one
forged frame with a far-future time stamp would make every genuine frame after it a
"replay". Here the signature is verified first and the stream's time stamp advances only on
an authentic frame. Time stamps (10 µs units since 2015-01-01) start at an explicit initial
value and follow the simulation clock through :meth:`LinkCodec.advance_signing_clock`, so a
lockstep run signs bit-identically run after run.

Coordination messages: ``CoordUpdate ⇄ CPF_EVENT``, ``StateQuery ⇄ CPF_QUERY``,
``StateReply ⇄ CPF_REPLY``; the sender is the MAVLink header's system id, times travel as
integer microseconds (:func:`~cpf_guidance.core.types.micros` / ``seconds``), θ, v_r and q as
doubles: every finite value round-trips bit-exactly. Non-finite values are rejected on
decode (:attr:`RejectReason.NOT_FINITE`).

Telemetry field sets of :mod:`cpf_guidance.wire.telemetry` ⇄ MAVLink messages:
:func:`telemetry_to_mavlink`, :func:`telemetry_from_mavlink` (exact both ways).

Speed: unsigned MAVLink 2 frames are packed and unpacked by
:mod:`cpf_guidance.wire.fastframe` (precomputed plans, byte for byte as pymavlink); signed and
MAVLink 1 frames go through pymavlink.

Caveat: the generated module reads the environment variable ``MAV_IGNORE_CRC`` at import;
never set it.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import operator
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields

from cpf_guidance.core.frozen import builder
from cpf_guidance.core.rejects import RejectReason
from cpf_guidance.core.types import (
    CoordMessage,
    CoordUpdate,
    MessageKind,
    Outbound,
    StateQuery,
    StateReply,
    micros,
    seconds,
)
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire import fastframe as _fast
from cpf_guidance.wire.fastframe import frame_unsigned as _frame_unsigned
from cpf_guidance.wire.telemetry import (
    Attitude,
    GlobalPositionInt,
    LocalPositionNed,
    SystemTime,
    TelemetryFrame,
    TelemetryPart,
    VfrHud,
    Wind,
)

__all__ = [
    "RejectReason",
    "SigningConfig",
    "DecodeResult",
    "CoordDecodeResult",
    "LinkCounters",
    "LinkCodec",
    "coord_to_mavlink",
    "coord_from_mavlink",
    "is_coordination",
    "telemetry_to_mavlink",
    "telemetry_from_mavlink",
    "signing_timestamp_from_unix_us",
    "frame_size",
    "SIGNING_EPOCH_UNIX_US",
    "ROLL_ONLY_TYPE_MASK",
    "set_attitude_target_roll",
    "guided_change_speed",
    "guided_change_altitude",
    "set_message_interval",
    "set_mode",
]

MAVLinkMessage = cpfmav.MAVLink_message

_V2 = 0xFD
_V1 = 0xFE
_V2_OVERHEAD = 12  # 10 header + 2 CRC
_V1_OVERHEAD = 8  # 6 header + 2 CRC
_SIG_LEN = 13
_IFLAG_SIGNED = 0x01


def frame_size(data: bytes | bytearray | memoryview, i: int) -> int | None:
    """Bytes of the MAVLink frame whose start marker is ``data[i]``, from its header: MAVLink 2
    (0xFD) 12 + payload length, + 13 when signed; MAVLink 1 (0xFE) 8 + payload length. More
    than ``data`` holds from ``i`` when the header itself is cut; None when ``data[i]`` is no
    start marker."""
    marker = data[i]
    left = len(data) - i
    if marker == _V2:
        if left < 3:
            return left + 1  # not even the length and flags: truncated
        return _V2_OVERHEAD + data[i + 1] + (_SIG_LEN if data[i + 2] & _IFLAG_SIGNED else 0)
    if marker == _V1:
        return (_V1_OVERHEAD + data[i + 1]) if left >= 2 else left + 1
    return None


#: 2015-01-01T00:00:00Z in UNIX µs, the origin of MAVLink signing time stamps.
SIGNING_EPOCH_UNIX_US = 1_420_070_400_000_000


def signing_timestamp_from_unix_us(unix_us: int) -> int:
    """MAVLink signing time stamp (10 µs units since 2015-01-01) of a UNIX time in µs."""
    return max(0, (unix_us - SIGNING_EPOCH_UNIX_US) // 10)


_STRUCTURAL = frozenset(
    {RejectReason.TRUNCATED, RejectReason.BAD_FLAGS, RejectReason.UNKNOWN_MESSAGE,
     RejectReason.BAD_CRC, RejectReason.MALFORMED}
)


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """MAVLink 2 signing of one link.

    Attributes
    ----------
    secret_key : 32 bytes shared by both ends.
    initial_timestamp : first signing time stamp (10 µs units since 2015-01-01); pass it
        explicitly (e.g. from the session clock) so runs are reproducible.
    link_id : this end's link id (0..255), part of the stream key.
    sign_outgoing : sign what this codec encodes.
    accept_unsigned_ids : message ids accepted even unsigned (e.g. RADIO_STATUS); empty:
        every unsigned frame is rejected.
    stale_window : how far (10 µs units) a new stream may lag our time stamp; 60 s as the
        MAVLink spec.
    adopt_peer_time : MAVLink's rule that our time stamp never falls behind an authentic
        one received; off in lockstep, where the time stamp follows the simulated clock only
        (what is signed must not depend on when a datagram arrived).
    """

    secret_key: bytes
    initial_timestamp: int
    link_id: int = 0
    sign_outgoing: bool = True
    accept_unsigned_ids: frozenset[int] = frozenset()
    stale_window: int = 6_000_000
    adopt_peer_time: bool = True

    def __post_init__(self) -> None:
        if len(self.secret_key) != 32:
            raise ValueError("secret_key must be 32 bytes")
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must be in 0..255")
        if not 0 <= self.initial_timestamp < 2**48:
            raise ValueError("initial_timestamp must fit in 48 bits")


@dataclass(frozen=True, slots=True)
class DecodeResult:
    """Messages decoded from one datagram, in order, and the reasons of what was dropped."""

    messages: tuple[MAVLinkMessage, ...]
    rejects: tuple[RejectReason, ...]


_decode_result = builder(DecodeResult)  # one per datagram: without the frozen __init__'s cost


@dataclass(frozen=True, slots=True)
class CoordDecodeResult:
    """Coordination messages of one datagram, the datagram's other messages, and rejects."""

    messages: tuple[CoordMessage, ...]
    other: tuple[MAVLinkMessage, ...]
    rejects: tuple[RejectReason, ...]


@dataclass(slots=True)
class LinkCounters:
    """Running totals of one codec (mutable, owned by it; read them, don't write them)."""

    datagrams_in: int = 0
    bytes_in: int = 0
    frames_in: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    rejects: Counter = field(default_factory=Counter)

    @property
    def rejected(self) -> int:
        return sum(self.rejects.values())

    def rejects_by_reason(self, extra: Iterable[tuple[RejectReason, int]] = ()
                          ) -> dict[str, int]:
        """The codec's rejects by reason, then a link's own (``extra``: reason, count; a
        reason already counted adds up), zero counts left out, in that order."""
        out = {r.value: n for r, n in self.rejects.items() if n}
        for k, n in extra:
            if n:
                k = str(k)  # a RejectReason's value, or the string itself
                out[k] = out.get(k, 0) + n
        return out


class LinkCodec:
    """Encoder/decoder of one MAVLink link, with optional MAVLink 2 signing.

    Parameters
    ----------
    system_id, component_id : this end's identity, written into every frame sent.
    signing : sign outgoing frames and require signed incoming ones; None: no signing
        (signed incoming frames are then accepted without a check, as MAVLink specifies).
    """

    def __init__(
        self, system_id: int, component_id: int = 1, signing: SigningConfig | None = None
    ) -> None:
        if not 0 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise ValueError("system_id and component_id must be in 0..255")
        self.system_id = system_id
        self.component_id = component_id
        self.signing = signing
        self.counters = LinkCounters()
        self._tx = cpfmav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._rx = cpfmav.MAVLink(None)
        self._streams: dict[tuple[int, int, int], int] = {}
        self._stream_buf = b""  # decode_stream: the start of a frame still arriving
        self._stream_bad = False  # decode_stream: the buffer starts inside a rejected region
        self._fast_tx = signing is None and _fast.AVAILABLE  # encode through fastframe
        if signing is not None:
            self._tx.signing.secret_key = signing.secret_key
            self._tx.signing.link_id = signing.link_id
            self._tx.signing.timestamp = signing.initial_timestamp
            self._tx.signing.sign_outgoing = signing.sign_outgoing

    # -- signing clock ---------------------------------------------------------------------
    @property
    def signing_timestamp(self) -> int:
        """The time stamp the next signed frame will carry (10 µs units since 2015)."""
        return self._tx.signing.timestamp

    def advance_signing_clock(self, t_us: int) -> None:
        """Move the signing time stamp to at least ``initial_timestamp + t_us / 10``.

        Call it with the session's (simulated) time; the time stamp never goes backwards and
        still increases by one per signed frame in between.
        """
        if self.signing is None:
            return
        ts = self.signing.initial_timestamp + t_us // 10
        if ts > self._tx.signing.timestamp:
            self._tx.signing.timestamp = ts

    # -- encoding --------------------------------------------------------------------------
    def encode(self, msg: MAVLinkMessage) -> bytes:
        """Bytes of one frame carrying ``msg`` (signed if configured); advances the sequence.
        Unsigned, ``msg`` is left as it was (:func:`~cpf_guidance.wire.fastframe.frame_unsigned`);
        signed, pymavlink's ``pack`` sets its header and buffer."""
        tx = self._tx
        seq = tx.seq
        if self._fast_tx:
            buf = _frame_unsigned(msg, seq, self.system_id, self.component_id)
        else:
            buf = msg.pack(tx)
        tx.seq = (seq + 1) & 0xFF
        c = self.counters
        c.frames_out += 1
        c.bytes_out += len(buf)
        return buf

    def encode_coord(self, message: CoordMessage, dest: int = 0, dest_component: int = 0) -> bytes:
        """Bytes of a coordination message from this system to ``dest`` (0: broadcast)."""
        if message.sender != self.system_id:
            raise ValueError(
                f"message.sender {message.sender} is not this link's system id {self.system_id}"
            )
        return self.encode(coord_to_mavlink(message, dest, dest_component))

    def encode_outbound(self, out: Outbound) -> bytes:
        """Bytes of an :class:`~cpf_guidance.core.types.Outbound` (addressed to out.dest)."""
        return self.encode_coord(out.message, out.dest)

    # -- decoding --------------------------------------------------------------------------
    def decode_datagram(self, data: bytes | bytearray | memoryview) -> DecodeResult:
        """Every valid frame of one datagram, in order; never raises.

        Rejected regions are returned and added to :attr:`counters` (one count per region:
        the bytes between two accepted frames count once, by the first failure's reason).
        """
        data = bytes(data)
        c = self.counters
        c.datagrams_in += 1
        c.bytes_in += len(data)
        messages, rejects, _, _ = self._split(data, False, False)
        return self._count(messages, rejects)

    def decode_stream(self, data: bytes | bytearray | memoryview) -> DecodeResult:
        """Every valid frame completed by ``data``, the next bytes of a byte stream (TCP, a
        serial port); never raises.

        The same splitter as :meth:`decode_datagram`, except that a frame cut off by the end
        of what has arrived waits for the rest (at most one frame, 280 bytes, is kept): frames
        split across reads are decoded once whole, garbage between frames is skipped and
        counted, and a forged length field costs only the bytes up to the next good frame
        (its CRC fails once the claimed bytes are in, and the search resumes one byte on).
        """
        buf = self._stream_buf + bytes(data)
        self.counters.bytes_in += len(data)
        messages, rejects, used, self._stream_bad = self._split(buf, True, self._stream_bad)
        self._stream_buf = buf[used:]
        return self._count(messages, rejects)

    def _count(self, messages: list[MAVLinkMessage], rejects: list[RejectReason]) -> DecodeResult:
        c = self.counters
        c.frames_in += len(messages)
        for r in rejects:
            c.rejects[r] += 1
        return _decode_result(tuple(messages), tuple(rejects))

    def _split(self, data: bytes, stream: bool, bad: bool
               ) -> tuple[list[MAVLinkMessage], list[RejectReason], int, bool]:
        """Frames of ``data`` from its start: (messages, rejects, bytes used, inside a
        rejected region). ``stream``: stop before a frame the data ends inside of."""
        n = len(data)
        messages: list[MAVLinkMessage] = []
        rejects: list[RejectReason] = []
        i = 0
        # the common frame (unsigned MAVLink 2 of a known type, whole) straight to fastframe,
        # as _decode_frame takes it; anything else, or a failure, goes the general way below
        fast = self.signing is None and _fast.AVAILABLE
        known, unpack, frame_error = cpfmav.mavlink_map, _fast.unpack_unsigned, _fast.FrameError
        while i < n:
            if fast and data[i] == _V2 and i + 2 < n and data[i + 2] == 0:
                end = i + _V2_OVERHEAD + data[i + 1]
                if end <= n:
                    msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
                    if msgid in known:
                        try:
                            messages.append(unpack(data[i:end], msgid))
                        except frame_error:
                            pass
                        else:
                            bad = False
                            i = end
                            continue
            size = frame_size(data, i)
            if size is None:
                if not bad:
                    rejects.append(RejectReason.JUNK)
                    bad = True
                i += 1
                continue
            if i + size > n:
                if stream:
                    break  # the rest of this frame has not arrived yet
                outcome: MAVLinkMessage | RejectReason = RejectReason.TRUNCATED
            else:
                outcome = self._decode_frame(data[i : i + size])
            if isinstance(outcome, RejectReason):
                if outcome in _STRUCTURAL:
                    if not bad:
                        rejects.append(outcome)
                        bad = True
                    i += 1  # resynchronise inside the candidate
                    continue
                rejects.append(outcome)  # authentic-looking frame refused: skip it whole
                bad = False
                i += size
                continue
            messages.append(outcome)
            bad = False
            i += size
        return messages, rejects, i, bad

    def _decode_frame(self, frame: bytes) -> MAVLinkMessage | RejectReason:
        if frame[0] == _V2:
            flags = frame[2]
            if flags & ~_IFLAG_SIGNED:
                return RejectReason.BAD_FLAGS
            msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
            signed = bool(flags & _IFLAG_SIGNED)
        else:
            msgid = frame[5]
            signed = False
        if msgid not in cpfmav.mavlink_map:
            return RejectReason.UNKNOWN_MESSAGE
        if not signed and frame[0] == _V2 and _fast.AVAILABLE:
            try:
                msg = _fast.unpack_unsigned(frame, msgid)
            except _fast.FrameError as exc:
                return RejectReason.BAD_CRC if exc.crc else RejectReason.MALFORMED
            if self.signing is not None and msgid not in self.signing.accept_unsigned_ids:
                return RejectReason.UNSIGNED
            return msg
        try:
            msg = self._rx.decode(bytearray(frame))
        except cpfmav.MAVError as exc:
            return RejectReason.BAD_CRC if "CRC" in str(exc.message) else RejectReason.MALFORMED
        except Exception:  # noqa: BLE001 - nothing from the network may raise out of here
            return RejectReason.MALFORMED
        if self.signing is not None:
            if not signed:
                if msgid not in self.signing.accept_unsigned_ids:
                    return RejectReason.UNSIGNED
            else:
                verdict = self._check_signature(frame)
                if verdict is not None:
                    return verdict
                msg._signed = True
                msg._link_id = frame[-13]
        return msg

    def _check_signature(self, frame: bytes) -> RejectReason | None:
        assert self.signing is not None
        expected = hashlib.sha256(self.signing.secret_key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, frame[-6:]):
            return RejectReason.BAD_SIGNATURE
        link_id = frame[-13]
        timestamp = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, frame[5], frame[6])
        last = self._streams.get(key)
        if last is not None:
            if timestamp <= last:
                return RejectReason.REPLAY
        elif timestamp + self.signing.stale_window < self._tx.signing.timestamp:
            return RejectReason.STALE_STREAM
        self._streams[key] = timestamp
        if self.signing.adopt_peer_time and timestamp > self._tx.signing.timestamp:
            # MAVLink: a system's time stamp never falls behind any authentic one it has seen.
            self._tx.signing.timestamp = timestamp
        return None

    def decode_coordination(self, data: bytes | bytearray | memoryview) -> CoordDecodeResult:
        """Coordination messages of a datagram for this system (target 0 or ours), as core types.

        Coordination messages addressed elsewhere (:attr:`RejectReason.WRONG_TARGET`) or holding a
        non-finite value (:attr:`RejectReason.NOT_FINITE`) are rejected and counted; other MAVLink
        messages are returned apart, untouched.
        """
        res = self.decode_datagram(data)
        coord: list[CoordMessage] = []
        other: list[MAVLinkMessage] = []
        rejects = list(res.rejects)
        for m in res.messages:
            if not is_coordination(m):
                other.append(m)
                continue
            outcome = self.coordination_of(m)
            if isinstance(outcome, RejectReason):
                rejects.append(outcome)
            else:
                coord.append(outcome)
        return CoordDecodeResult(tuple(coord), tuple(other), tuple(rejects))

    def coordination_of(self, m: MAVLinkMessage) -> CoordMessage | RejectReason:
        """One decoded coordination message (:func:`is_coordination`) as a core type, or why
        it is refused, counted: addressed elsewhere than this system or broadcast
        (WRONG_TARGET), or a non-finite value (NOT_FINITE)."""
        if m.target_system not in (0, self.system_id):
            outcome: CoordMessage | RejectReason = RejectReason.WRONG_TARGET
        else:
            outcome = coord_from_mavlink(m)
        if isinstance(outcome, RejectReason):
            self.counters.rejects[outcome] += 1
        return outcome


# ---------------------------------------------------------------------------------------------
# Core coordination types ⇄ CPF dialect
# ---------------------------------------------------------------------------------------------
_COORD_IDS = frozenset(
    {
        cpfmav.MAVLINK_MSG_ID_CPF_EVENT,
        cpfmav.MAVLINK_MSG_ID_CPF_QUERY,
        cpfmav.MAVLINK_MSG_ID_CPF_REPLY,
    }
)


def is_coordination(msg: MAVLinkMessage) -> bool:
    """True for CPF_EVENT, CPF_QUERY and CPF_REPLY."""
    return msg.get_msgId() in _COORD_IDS


def coord_to_mavlink(
    message: CoordMessage, dest: int = 0, dest_component: int = 0
) -> MAVLinkMessage:
    """The CPF dialect message for a core coordination message addressed to ``dest``.

    The sender travels in the frame header (the encoding codec's system id).
    Raises TypeError for anything else.
    """
    t_us = micros(message.stamp_s)
    if isinstance(message, CoordUpdate):
        return cpfmav.MAVLink_cpf_event_message(
            t_us,
            message.theta_m,
            message.vr_mps,
            message.q_m,
            message.seq,
            int(message.kind),
            dest,
            dest_component,
        )
    if isinstance(message, StateQuery):
        return cpfmav.MAVLink_cpf_query_message(t_us, message.seq, dest, dest_component)
    if isinstance(message, StateReply):
        return cpfmav.MAVLink_cpf_reply_message(
            t_us,
            message.theta_m,
            message.vr_mps,
            message.query_seq,
            message.seq,
            dest,
            dest_component,
        )
    raise TypeError(f"not a coordination message: {type(message).__name__}")


def coord_from_mavlink(msg: MAVLinkMessage) -> CoordMessage | RejectReason:
    """The core message of a decoded CPF message, or :attr:`RejectReason.NOT_FINITE`.

    Raises TypeError for a message that is not CPF_EVENT/QUERY/REPLY (see
    :func:`is_coordination`).
    """
    msgid = msg.get_msgId()
    sender = msg.get_srcSystem()
    stamp_s = seconds(msg.time_usec)
    if msgid == cpfmav.MAVLINK_MSG_ID_CPF_EVENT:
        if not (math.isfinite(msg.theta) and math.isfinite(msg.v_r) and math.isfinite(msg.q)):
            return RejectReason.NOT_FINITE
        return CoordUpdate(
            sender=sender,
            stamp_s=stamp_s,
            theta_m=msg.theta,
            vr_mps=msg.v_r,
            q_m=msg.q,
            seq=msg.seq,
            kind=MessageKind(msg.flags),
        )
    if msgid == cpfmav.MAVLINK_MSG_ID_CPF_QUERY:
        return StateQuery(sender=sender, stamp_s=stamp_s, seq=msg.seq)
    if msgid == cpfmav.MAVLINK_MSG_ID_CPF_REPLY:
        if not (math.isfinite(msg.theta) and math.isfinite(msg.v_r)):
            return RejectReason.NOT_FINITE
        return StateReply(
            sender=sender,
            stamp_s=stamp_s,
            theta_m=msg.theta,
            vr_mps=msg.v_r,
            query_seq=msg.query_seq,
            seq=msg.seq,
        )
    raise TypeError(f"not a coordination message: {msg.get_type()}")


# ---------------------------------------------------------------------------------------------
# Telemetry field sets ⇄ MAVLink messages
# ---------------------------------------------------------------------------------------------
_PART_TO_CLASS: dict[type, type] = {
    GlobalPositionInt: cpfmav.MAVLink_global_position_int_message,
    LocalPositionNed: cpfmav.MAVLink_local_position_ned_message,
    Attitude: cpfmav.MAVLink_attitude_message,
    VfrHud: cpfmav.MAVLink_vfr_hud_message,
    Wind: cpfmav.MAVLink_wind_message,
    SystemTime: cpfmav.MAVLink_system_time_message,
}
_PART_FIELDS: dict[type, tuple[str, ...]] = {
    t: tuple(f.name for f in fields(t)) for t in _PART_TO_CLASS
}
_ID_TO_PART: dict[int, type] = {cls.id: part for part, cls in _PART_TO_CLASS.items()}
# field getters (operator.attrgetter: one C call for all fields, in MAVLink's order)
# (and the message's builder: its constructor without the constructors' calls)
_TO_MAVLINK: dict[type, tuple[Callable[..., MAVLinkMessage], operator.attrgetter]] = {
    t: (_fast.message_builder(cls), operator.attrgetter(*_PART_FIELDS[t]))
    for t, cls in _PART_TO_CLASS.items()
}
# (the field set's builder: its constructor without the frozen __init__'s per-field cost)
_FROM_MAVLINK: dict[int, tuple[Callable[..., TelemetryPart], operator.attrgetter]] = {
    cls.id: (builder(t), operator.attrgetter(*_PART_FIELDS[t]))
    for t, cls in _PART_TO_CLASS.items()
}


def telemetry_to_mavlink(
    part: TelemetryPart | TelemetryFrame,
) -> MAVLinkMessage | list[MAVLinkMessage]:
    """The MAVLink message of a telemetry field set (a list, in frame order, for a whole frame)."""
    if isinstance(part, TelemetryFrame):
        return [telemetry_to_mavlink(p) for p in part.parts()]  # type: ignore[misc]
    cls, get = _TO_MAVLINK[type(part)]
    return cls(*get(part))


def telemetry_from_mavlink(msg: MAVLinkMessage) -> TelemetryPart | None:
    """The telemetry field set of a decoded message, or None if it is not telemetry."""
    entry = _FROM_MAVLINK.get(msg.get_msgId())
    if entry is None:
        return None
    t, get = entry
    return t(*get(msg))


# ---------------------------------------------------------------------------------------------
# Companion → autopilot: the commands a companion flies ArduPlane with (docs/FACTS.md)
# ---------------------------------------------------------------------------------------------
#: SET_ATTITUDE_TARGET type_mask for "roll only" on ArduPlane: bits 1, 2, 6, 7 set.
ROLL_ONLY_TYPE_MASK = 0b11000110


_new_set_attitude_target = _fast.message_builder(cpfmav.MAVLink_set_attitude_target_message)
_new_command_int = _fast.message_builder(cpfmav.MAVLink_command_int_message)


def set_attitude_target_roll(
    roll_rad: float, time_boot_ms: int, target_system: int, target_component: int = 1
) -> MAVLinkMessage:
    """SET_ATTITUDE_TARGET commanding a bank angle only (type_mask 198, q = roll about x)."""
    half = 0.5 * roll_rad
    return _new_set_attitude_target(
        time_boot_ms % (2**32),
        target_system,
        target_component,
        ROLL_ONLY_TYPE_MASK,
        [math.cos(half), math.sin(half), 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        0.0,
    )


def _command_int(
    command: int,
    target_system: int,
    target_component: int,
    frame: int = 0,
    p1: float = 0.0,
    p2: float = 0.0,
    p3: float = 0.0,
    p4: float = 0.0,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
) -> MAVLinkMessage:
    return _new_command_int(
        target_system, target_component, frame, command, 0, 0, p1, p2, p3, p4, x, y, z
    )


def guided_change_speed(
    airspeed_mps: float, target_system: int, target_component: int = 1, accel_mps2: float = 0.0
) -> MAVLinkMessage:
    """COMMAND_INT MAV_CMD_GUIDED_CHANGE_SPEED (airspeed; accel 0 = as fast as possible)."""
    return _command_int(
        cpfmav.MAV_CMD_GUIDED_CHANGE_SPEED,
        target_system,
        target_component,
        p1=float(cpfmav.SPEED_TYPE_AIRSPEED),
        p2=airspeed_mps,
        p3=accel_mps2,
    )


def guided_change_altitude(
    altitude_m: float,
    target_system: int,
    target_component: int = 1,
    frame: int = cpfmav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    climb_rate_mps: float = 0.0,
) -> MAVLinkMessage:
    """COMMAND_INT MAV_CMD_GUIDED_CHANGE_ALTITUDE (above home by default; rate 0 = max)."""
    return _command_int(
        cpfmav.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
        target_system,
        target_component,
        frame=frame,
        p3=climb_rate_mps,
        z=altitude_m,
    )


def set_message_interval(
    message_id: int, interval_us: int, target_system: int, target_component: int = 1
) -> MAVLinkMessage:
    """COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL (−1: stop, 0: default rate)."""
    return cpfmav.MAVLink_command_long_message(
        target_system,
        target_component,
        cpfmav.MAV_CMD_SET_MESSAGE_INTERVAL,
        0,
        float(message_id),
        float(interval_us),
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    )


def set_mode(custom_mode: int, target_system: int) -> MAVLinkMessage:
    """SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (ArduPilot mode number)."""
    return cpfmav.MAVLink_set_mode_message(
        target_system, cpfmav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode
    )
