"""Garbage in: decode_datagram never raises, counts what it drops, keeps what is good."""

from hypothesis import given, settings
from hypothesis import strategies as st

from cpf_guidance.core.types import CoordUpdate, seconds
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, RejectReason, SigningConfig

KEY = bytes(range(1, 33))
SETTINGS = settings(max_examples=300, deadline=None)


def good_frames(codec: LinkCodec, n: int) -> list[bytes]:
    out = []
    for k in range(n):
        if k % 3 == 2:
            out.append(codec.encode(cpfmav.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3)))
        else:
            out.append(
                codec.encode_coord(CoordUpdate(codec.system_id, seconds(k), k * 0.5, -0.1, 2.0, k))
            )
    return out


def check_invariants(rx: LinkCodec, data: bytes):
    before = rx.counters.rejected
    res = rx.decode_datagram(data)  # must not raise
    assert rx.counters.rejected - before == len(res.rejects)
    for m in res.messages:
        assert m.get_msgId() in cpfmav.mavlink_map
    if data and not res.messages:
        assert res.rejects, "bytes vanished without a reject"
    return res


@SETTINGS
@given(st.binary(max_size=600))
def test_random_bytes(data):
    check_invariants(LinkCodec(4), data)
    check_invariants(LinkCodec(4, signing=SigningConfig(KEY, 0)), data)


@SETTINGS
@given(st.binary(max_size=40), st.binary(max_size=40))
def test_random_bytes_behind_a_marker(head, body):
    for marker in (0xFD, 0xFE):
        check_invariants(LinkCodec(4), head + bytes([marker]) + body)


@SETTINGS
@given(st.integers(1, 6), st.data())
def test_single_bit_flip_loses_exactly_the_damaged_frame(n, data):
    frames = good_frames(LinkCodec(3, 191), n)
    blob = bytearray(b"".join(frames))
    pos = data.draw(st.integers(0, len(blob) - 1))
    blob[pos] ^= 1 << data.draw(st.integers(0, 7))
    res = check_invariants(LinkCodec(4), bytes(blob))
    damaged = next(k for k in range(n) if pos < sum(map(len, frames[: k + 1])))
    assert res.rejects
    assert [bytes(m.get_msgbuf()) for m in res.messages] == [
        f for k, f in enumerate(frames) if k != damaged
    ]


@SETTINGS
@given(st.integers(1, 6), st.data())
def test_truncated_datagram(n, data):
    frames = good_frames(LinkCodec(3, 191), n)
    blob = b"".join(frames)
    ends = {sum(map(len, frames[: k + 1])) for k in range(n)}
    cut = data.draw(st.integers(1, len(blob) - 1).filter(lambda c: c not in ends))
    res = check_invariants(LinkCodec(4), blob[:cut])
    assert res.rejects and len(res.messages) == sum(e <= cut for e in ends)


@SETTINGS
@given(st.lists(st.binary(max_size=30), min_size=4, max_size=4))
def test_junk_between_frames_keeps_every_frame(junks):
    frames = good_frames(LinkCodec(3, 191), 3)
    blob = junks[0] + frames[0] + junks[1] + frames[1] + junks[2] + frames[2] + junks[3]
    res = check_invariants(LinkCodec(4), blob)
    got = [bytes(m.get_msgbuf()) for m in res.messages]
    it = iter(got)
    assert all(any(g == f for g in it) for f in frames), "a good frame was lost"


@SETTINGS
@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 2**24 - 1), st.binary(max_size=255))
def test_forged_headers(length, flags, msgid, payload):
    """Headers with arbitrary length, flags and message id, CRC bytes arbitrary too."""
    hdr = bytes([0xFD, length, flags, 0, 0, 3, 191, msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
    good = good_frames(LinkCodec(3, 191), 2)
    res = check_invariants(LinkCodec(4), hdr + payload + b"".join(good))
    assert res.rejects
    assert [bytes(m.get_msgbuf()) for m in res.messages][-2:] == good


def test_wrong_dialect_message_is_counted_unknown():
    """A frame with a correct layout but an id the dialect lacks (e.g. another vendor's)."""
    other = cpfmav.MAVLink(None, srcSystem=3)
    msg = cpfmav.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3)
    buf = bytearray(msg.pack(other))
    buf[7:10] = (60_123).to_bytes(3, "little")  # an id nobody defines
    res = LinkCodec(4).decode_datagram(bytes(buf))
    assert res.messages == () and res.rejects == (RejectReason.UNKNOWN_MESSAGE,)


def test_oversized_claim_is_truncated():
    f = good_frames(LinkCodec(3, 191), 1)[0]
    forged = bytes([f[0], 255]) + f[2:]
    assert LinkCodec(4).decode_datagram(forged).rejects == (RejectReason.TRUNCATED,)


@SETTINGS
@given(st.integers(1, 4), st.data())
def test_signed_link_mutations_are_never_accepted(n, data):
    tx = LinkCodec(3, 191, SigningConfig(KEY, 1000))
    frames = good_frames(tx, n)
    blob = bytearray(b"".join(frames))
    pos = data.draw(st.integers(0, len(blob) - 1))
    blob[pos] ^= 1 << data.draw(st.integers(0, 7))
    rx = LinkCodec(4, 191, SigningConfig(KEY, 1000))
    res = check_invariants(rx, bytes(blob))
    assert res.rejects
    assert set(bytes(m.get_msgbuf()) for m in res.messages) <= set(frames)
    assert len(res.messages) == n - 1
