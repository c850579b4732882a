"""LinkCodec: exact coordination round trips, robust datagram parsing, signing."""

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cpf_guidance.core.types import (
    CoordUpdate,
    MessageKind,
    Outbound,
    StateQuery,
    StateReply,
    micros,
    seconds,
)
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import (
    LinkCodec,
    RejectReason,
    SigningConfig,
    coord_from_mavlink,
    coord_to_mavlink,
    set_attitude_target_roll,
    signing_timestamp_from_unix_us,
    telemetry_from_mavlink,
    telemetry_to_mavlink,
    ROLL_ONLY_TYPE_MASK,
)
from cpf_guidance.standin.endpoint import roll_from_quaternion_rad
from cpf_guidance.wire.telemetry import TelemetryInput, quantize

KEY = bytes(range(32))
T0 = signing_timestamp_from_unix_us(1_700_000_000_000_000)

finite = st.floats(allow_nan=False, allow_infinity=False)
stamps = st.integers(0, 2**48).map(seconds)
sysids = st.integers(1, 255)
u32 = st.integers(0, 2**32 - 1)


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def same(a, b) -> bool:
    """Dataclass equality that also tells -0.0 from 0.0."""
    if type(a) is not type(b):
        return False
    for name in a.__slots__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float):
            if bits(x) != bits(y):
                return False
        elif x != y:
            return False
    return True


def roundtrip(message, dest=0):
    tx, rx = LinkCodec(message.sender, 191), LinkCodec(dest or 200, 191)
    res = rx.decode_coordination(tx.encode_coord(message, dest))
    assert res.rejects == ()
    assert len(res.messages) == 1
    return res.messages[0]


@settings(max_examples=300, deadline=None)
@given(sysids, stamps, finite, finite, finite, u32, st.integers(0, 31))
def test_coord_update_round_trips_bit_exactly(sender, stamp, theta, vr, q, seq, kind):
    m = CoordUpdate(sender, stamp, theta, vr, q, seq, MessageKind(kind))
    assert same(roundtrip(m), m)


@settings(max_examples=200, deadline=None)
@given(sysids, stamps, finite, finite, u32, u32)
def test_query_and_reply_round_trip_bit_exactly(sender, stamp, theta, vr, qseq, seq):
    q = StateQuery(sender, stamp, seq)
    r = StateReply(sender, stamp, theta, vr, qseq, seq)
    assert same(roundtrip(q, 7), q)
    assert same(roundtrip(r, 7), r)


@given(st.integers(0, 2**50))
def test_time_goes_through_integer_microseconds(t_us):
    assert micros(seconds(t_us)) == t_us


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_coordination_values_are_rejected(bad):
    tx, rx = LinkCodec(3), LinkCodec(4)
    for m in (
        CoordUpdate(3, 1.0, bad, 0.0, 0.0, 1),
        CoordUpdate(3, 1.0, 0.0, 0.0, bad, 1),
        StateReply(3, 1.0, 0.0, bad, 1, 2),
    ):
        res = rx.decode_coordination(tx.encode_coord(m))
        assert res.messages == () and res.rejects == (RejectReason.NOT_FINITE,)
    assert rx.counters.rejects[RejectReason.NOT_FINITE] == 3


def test_addressing_broadcast_ours_and_others():
    tx, rx = LinkCodec(3), LinkCodec(4)
    m = CoordUpdate(3, 1.0, 2.0, 0.1, -0.5, 9)
    assert rx.decode_coordination(tx.encode_coord(m, 0)).messages == (m,)
    assert rx.decode_coordination(tx.encode_outbound(Outbound(4, m))).messages == (m,)
    res = rx.decode_coordination(tx.encode_coord(m, 5))
    assert res.messages == () and res.rejects == (RejectReason.WRONG_TARGET,)
    with pytest.raises(ValueError):
        tx.encode_coord(CoordUpdate(9, 1.0, 2.0, 0.1, -0.5, 9))


def test_other_messages_pass_through_apart():
    tx, rx = LinkCodec(3), LinkCodec(4)
    hb = cpfmav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    m = CoordUpdate(3, 1.0, 2.0, 0.1, -0.5, 9)
    res = rx.decode_coordination(tx.encode(hb) + tx.encode_coord(m))
    assert res.messages == (m,) and [x.get_type() for x in res.other] == ["HEARTBEAT"]


def test_frames_are_pymavlinks_frames():
    """Cross-check: pymavlink's own stream parser reads what the codec writes, and v.v."""
    tx = LinkCodec(3, 191)
    m = CoordUpdate(3, 12.5, 1.25, -0.5, 3.0, 77, MessageKind.REFRESH)
    frames = b"".join(tx.encode_coord(m, 4) for _ in range(3))
    plain = cpfmav.MAVLink(None)
    got = plain.parse_buffer(frames)
    assert [g.get_type() for g in got] == ["CPF_EVENT"] * 3
    assert [g.get_seq() for g in got] == [0, 1, 2]
    assert coord_from_mavlink(got[0]) == m
    other = cpfmav.MAVLink(None, srcSystem=3, srcComponent=191)
    buf = coord_to_mavlink(m, 4).pack(other)
    assert LinkCodec(4).decode_coordination(buf).messages == (m,)


def test_sequence_numbers_wrap():
    tx = LinkCodec(3)
    hb = cpfmav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    seqs = [tx.encode(hb)[4] for _ in range(258)]
    assert seqs[:3] == [0, 1, 2] and seqs[255:] == [255, 0, 1]


def test_forged_long_header_does_not_swallow_good_frames():
    """docs/FACTS.md: a header claiming 255 bytes swallowed 10 of 12 frames behind it."""
    tx, rx = LinkCodec(3), LinkCodec(4)
    good = [tx.encode_coord(CoordUpdate(3, 1.0, float(k), 0.0, 0.0, k)) for k in range(12)]
    forged = bytes([0xFD, 255, 0, 0, 0, 3, 191, 0xC0, 0x5D, 0x00])
    res = rx.decode_coordination(forged + b"".join(good))
    assert [m.seq for m in res.messages] == list(range(12))
    assert len(res.rejects) == 1
    assert res.rejects[0] in (RejectReason.BAD_CRC, RejectReason.TRUNCATED)
    # pymavlink's stream parser, for contrast, loses frames behind the forged header
    plain = cpfmav.MAVLink(None)
    plain.robust_parsing = True
    got = plain.parse_buffer(forged + b"".join(good)) or []
    assert sum(g.get_type() == "CPF_EVENT" for g in got) < 12


def test_telemetry_crosses_the_wire_unchanged():
    state = TelemetryInput(
        t_us=123_456_789,
        lat_deg=47.3977421,
        lon_deg=8.5455941,
        alt_msl_m=588.123,
        rel_alt_m=100.123,
        vn_mps=18.3,
        ve_mps=-7.77,
        vd_mps=0.41,
        roll_rad=0.3,
        pitch_rad=0.05,
        yaw_rad=-0.4,
        p_radps=0.01,
        q_radps=-0.02,
        r_radps=0.2,
        airspeed_mps=21.1,
        throttle_frac=0.61,
        wind_n_mps=-3.0,
        wind_e_mps=1.5,
        wind_d_mps=0.2,
        north_m=1234.5,
        east_m=-88.25,
        down_m=-100.123,
    )
    frame = quantize(state, unix_epoch_us=1_700_000_000_000_000)
    tx, rx = LinkCodec(1), LinkCodec(255)
    data = b"".join(tx.encode(m) for m in telemetry_to_mavlink(frame))
    parts = tuple(telemetry_from_mavlink(m) for m in rx.decode_datagram(data).messages)
    assert parts == frame.parts()


def test_roll_command_message():
    m = set_attitude_target_roll(math.radians(30.0), 1000, 1)
    assert m.type_mask == ROLL_ONLY_TYPE_MASK == 198
    rx = LinkCodec(1)
    (d,) = rx.decode_datagram(LinkCodec(191).encode(m)).messages
    assert abs(roll_from_quaternion_rad(tuple(d.q)) - math.radians(30.0)) < 1e-6  # float32 q


# -- signing -------------------------------------------------------------------------------
def signed_pair(**kw):
    return (
        LinkCodec(3, 191, SigningConfig(KEY, T0, link_id=1, **kw)),
        LinkCodec(4, 191, SigningConfig(KEY, T0, link_id=2, **kw)),
    )


MSG = CoordUpdate(3, 5.0, 1.0, 0.25, -2.0, 1)


def test_signed_frames_are_accepted_and_marked():
    tx, rx = signed_pair()
    buf = tx.encode_coord(MSG)
    assert len(buf) == len(LinkCodec(3).encode_coord(MSG)) + 13
    res = rx.decode_datagram(buf)
    assert res.rejects == () and res.messages[0].get_signed()
    assert rx.decode_coordination(tx.encode_coord(MSG)).messages == (MSG,)


def test_pymavlinks_verifier_accepts_our_signatures():
    tx, _ = signed_pair()
    mav = cpfmav.MAVLink(None)
    mav.signing.secret_key = KEY
    mav.signing.timestamp = T0
    got = mav.parse_buffer(tx.encode_coord(MSG))
    assert got and got[0].get_type() == "CPF_EVENT" and got[0].get_signed()


def test_unsigned_wrong_key_and_replay_are_rejected_and_counted():
    tx, rx = signed_pair()
    unsigned = LinkCodec(3, 191).encode_coord(MSG)
    assert rx.decode_datagram(unsigned).rejects == (RejectReason.UNSIGNED,)
    intruder = LinkCodec(3, 191, SigningConfig(bytes(32), T0, link_id=1))
    assert rx.decode_datagram(intruder.encode_coord(MSG)).rejects == (RejectReason.BAD_SIGNATURE,)
    buf = tx.encode_coord(MSG)
    assert rx.decode_datagram(buf).rejects == ()
    assert rx.decode_datagram(buf).rejects == (RejectReason.REPLAY,)
    flipped = bytearray(tx.encode_coord(MSG))
    flipped[-1] ^= 0x01
    assert rx.decode_datagram(bytes(flipped)).rejects == (RejectReason.BAD_SIGNATURE,)
    assert rx.counters.rejects == {RejectReason.UNSIGNED: 1, RejectReason.BAD_SIGNATURE: 2,
                                   RejectReason.REPLAY: 1}


def test_forged_future_timestamp_does_not_lock_out_the_genuine_sender():
    """pymavlink records a stream's time stamp before checking the signature; we don't."""
    tx, rx = signed_pair()
    forger = LinkCodec(3, 191, SigningConfig(bytes(32), T0 + 10**12, link_id=1))
    assert rx.decode_datagram(forger.encode_coord(MSG)).rejects == (RejectReason.BAD_SIGNATURE,)
    assert rx.decode_coordination(tx.encode_coord(MSG)).messages == (MSG,)


def test_new_stream_far_behind_is_stale():
    tx, rx = signed_pair()
    rx.advance_signing_clock(120_000_000)  # receiver 120 s ahead of the sender's stamps
    assert rx.decode_datagram(tx.encode_coord(MSG)).rejects == (RejectReason.STALE_STREAM,)
    tx.advance_signing_clock(100_000_000)  # within 60 s now
    assert rx.decode_datagram(tx.encode_coord(MSG)).rejects == ()


def test_accept_unsigned_ids():
    _, rx = signed_pair(accept_unsigned_ids=frozenset({cpfmav.MAVLINK_MSG_ID_HEARTBEAT}))
    hb = cpfmav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    plain = LinkCodec(3, 191)
    assert rx.decode_datagram(plain.encode(hb)).rejects == ()
    assert rx.decode_datagram(plain.encode_coord(MSG)).rejects == (RejectReason.UNSIGNED,)


def test_signing_is_deterministic_and_follows_the_sim_clock():
    def run():
        tx, _ = signed_pair()
        out = []
        for k in range(5):
            tx.advance_signing_clock(k * 20_000)
            out.append(tx.encode_coord(CoordUpdate(3, seconds(k * 20_000), k, 0.0, 0.0, k)))
        return out, tx.signing_timestamp

    a, ts = run()
    b, _ = run()
    assert a == b
    assert ts == T0 + 4 * 20_000 // 10 + 1  # clock, plus one per frame since the last advance
    stamps = [int.from_bytes(f[-12:-6], "little") for f in a]
    assert stamps == sorted(set(stamps))


def test_signing_config_validation():
    with pytest.raises(ValueError):
        SigningConfig(b"short", T0)
    with pytest.raises(ValueError):
        SigningConfig(KEY, -1)
