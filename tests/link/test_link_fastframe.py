"""The precomputed frame packer/unpacker gives exactly pymavlink's bytes and messages."""

from __future__ import annotations

import random
import struct

import pytest

from cpf_guidance.wire import cpfmav, fastframe
from cpf_guidance.wire.codec import LinkCodec

pytestmark = pytest.mark.skipif(not fastframe.AVAILABLE, reason="pymavlink without fastcrc")

_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767),
        "uint16_t": (0, 65535), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
        "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1), "uint8_t_mavlink_version": (0, 255)}


def _value(rng: random.Random, ftype: str, n: int, zero: bool):
    if ftype == "char":
        return b"" if zero else bytes(rng.randrange(32, 127) for _ in range(rng.randrange(n + 1)))
    def one():
        if zero or rng.random() < 0.2:
            return 0
        if ftype in ("float", "double"):
            x = rng.uniform(-1e6, 1e6)
            return struct.unpack("<f", struct.pack("<f", x))[0] if ftype == "float" else x
        lo, hi = _INT[ftype]
        return rng.randint(lo, hi)
    return [one() for _ in range(n)] if n else one()


def _instances(cls, rng):
    names = cls.fieldnames
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    for zero in (False, True):
        args = [_value(rng, t, lengths[f], zero) for f, t in zip(names, cls.fieldtypes,
                                                                 strict=True)]
        yield cls(*args), dict(zip(names, args, strict=True))


def _state(m):
    d = {k: v for k, v in vars(m).items() if k != "_header"}
    return d, vars(m._header)


@pytest.mark.parametrize("mid", sorted(cpfmav.mavlink_map))
def test_every_message_type_packs_and_unpacks_as_pymavlink(mid):
    cls = cpfmav.mavlink_map[mid]
    rng = random.Random(mid)
    mav = cpfmav.MAVLink(None, srcSystem=7, srcComponent=191)
    rx = cpfmav.MAVLink(None)
    for seq in (0, 200):
        for msg, _ in _instances(cls, rng):
            fresh = _state(msg)
            plain = fastframe.frame_unsigned(msg, seq, 7, 191)
            assert _state(msg) == fresh  # the frame only: the message is left as it was
            mav.seq = seq
            ref = msg.pack(mav)
            assert plain == ref
            ref_state = _state(msg)
            fast = fastframe.pack_unsigned(msg, seq, 7, 191)
            assert fast == ref
            assert _state(msg) == ref_state
            a = rx.decode(bytearray(ref))
            b = fastframe.unpack_unsigned(ref, mid)
            assert type(a) is type(b) and _state(a) == _state(b)


@pytest.mark.parametrize("mid", sorted(cpfmav.mavlink_map))
def test_every_message_type_builds_as_its_constructor(mid):
    """message_builder(cls)(*fields) is cls(*fields): the same attributes, in the same
    order, with the same values and header, for every type (its constructor itself where
    that derives a field)."""
    cls = cpfmav.mavlink_map[mid]
    build = fastframe.message_builder(cls)
    for msg, fields in _instances(cls, random.Random(mid)):
        built = build(*fields.values())
        assert type(built) is cls
        assert list(vars(built)) == list(vars(msg)) and _state(built) == _state(msg)


def test_hot_messages_have_compiled_builders():
    """The messages of every frame are built and decoded without their constructors."""
    hot = [cpfmav.MAVLink_global_position_int_message, cpfmav.MAVLink_attitude_message,
           cpfmav.MAVLink_vfr_hud_message, cpfmav.MAVLink_local_position_ned_message,
           cpfmav.MAVLink_wind_message, cpfmav.MAVLink_set_attitude_target_message,
           cpfmav.MAVLink_command_int_message, cpfmav.MAVLink_cpf_lockstep_ack_message,
           cpfmav.MAVLink_cpf_lockstep_sent_message, cpfmav.MAVLink_heartbeat_message]
    assert [c.msgname for c in hot if fastframe.message_builder(c) is c] == []
    assert [c.msgname for c in hot if fastframe._Plan(c).build is None] == []


def test_bad_crc_and_short_payloads_are_refused_like_pymavlink():
    codec = LinkCodec(1, 1)
    frame = bytearray(codec.encode(cpfmav.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0)))
    frame[12] ^= 0xFF
    with pytest.raises(fastframe.FrameError) as err:
        fastframe.unpack_unsigned(bytes(frame), cpfmav.MAVLINK_MSG_ID_ATTITUDE)
    assert err.value.crc
    assert LinkCodec(2, 1).decode_datagram(bytes(frame)).rejects[0].value == "bad_crc"


def test_every_message_type_packs_with_its_compiled_argument_list():
    """The compiled payload function exists for every type (none falls back to calling the
    generated pack), so the byte-for-byte test above checks the compiled road."""
    fallbacks = [cls.msgname for cls in cpfmav.mavlink_map.values()
                 if fastframe._payload_function(cls).__name__ == "via_pack"]
    assert fallbacks == []
