"""Unsigned MAVLink 2 frames packed and unpacked with precomputed plans, byte for byte as pymavlink.

pymavlink's generated ``MAVLink_message._pack`` and ``MAVLink.decode`` rebuild the same
things for every frame (a header object, bytearray copies, a CRC object, the field order
of the message type); in a lockstep SITL that is a good part of a frame's cost. Here:

- :func:`frame_unsigned` packs the payload with the argument list of the message class's own
  generated ``pack`` (so field order, arrays, extensions and char fields are pymavlink's),
  compiled once per type into one function, and builds the header, the trailing-zero
  truncation and the CRC-16/MCRF4XX (with CRC_EXTRA) itself, in one ``bytes``: the frame
  only, the message left as it was; :func:`pack_unsigned` is that plus the message's
  ``_header``, ``_payload``, ``_msgbuf`` and ``_crc`` set as ``msg.pack(mav)`` sets them;
- :func:`unpack_unsigned` checks the CRC, unpacks the payload with the class's precompiled
  ``struct`` and a per-type plan of the field order (one ``itemgetter`` where no field is
  an array) and of its char fields, and builds the message object the way
  ``MAVLink.decode`` does (``_msgbuf``, ``_payload``, ``_crc``, ``_header``). (Its generated
  constructor is the quickest way to build it: an object whose attributes are set in its
  class's usual order keeps CPython's compact layout, one given a ``__dict__`` does not.)

Both produce exactly what pymavlink produces (a test compares them message type by message
type, field by field and byte by byte). Signed frames, MAVLink 1 frames and a pymavlink
without ``fastcrc`` take pymavlink's own road (:data:`AVAILABLE` is False then).
"""

from __future__ import annotations

import inspect
import operator
import re
import struct
import textwrap

from cpf_guidance.wire import cpfmav

__all__ = ["AVAILABLE", "FrameError", "frame_unsigned", "message_builder", "pack_unsigned",
           "unpack_unsigned"]

_crc16 = cpfmav.mcrf4xx
AVAILABLE = _crc16 is not None and float(cpfmav.WIRE_PROTOCOL_VERSION) == 2.0
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_Header = cpfmav.MAVLink_header


class FrameError(Exception):
    """A frame that pymavlink would refuse: bad CRC (``crc`` True) or anything else."""

    def __init__(self, crc: bool) -> None:
        super().__init__("bad CRC" if crc else "malformed")
        self.crc = crc


_PACK_CALL = re.compile(r"return self\._pack\(mav, self\.crc_extra, self\.unpacker\.pack\((.*)\), "
                        r"force_mavlink1=force_mavlink1\)\s*$", re.S)


def _capture(mav, crc_extra, payload, force_mavlink1=False):
    return payload


class _PackPlan:
    """How to pack one message type: its payload function, CRC_EXTRA byte and id."""

    __slots__ = ("crc_extra", "mid", "payload")

    def __init__(self, cls) -> None:
        self.mid = cls.id  # not msg.id: some messages have a field called id
        self.crc_extra = bytes((cls.crc_extra,))
        self.payload = _payload_function(cls)


def _payload_function(cls):
    """``msg -> payload bytes`` of a message class: the very argument list of its generated
    ``pack`` compiled into one function (no per-frame attribute juggling); a ``pack`` of
    another shape is called as it is, its payload captured."""
    try:
        src = textwrap.dedent(inspect.getsource(cls.pack)).splitlines()
    except (OSError, TypeError):
        src = []
    body = "\n".join(line for line in src[1:] if line.strip())
    match = _PACK_CALL.fullmatch(body.strip())
    if match is None or "\n" in match.group(1):

        def via_pack(msg):
            msg._pack = _capture  # the class's generated pack() hands over its payload
            try:
                return cls.pack(msg, None)
            finally:
                del msg._pack

        return via_pack
    code = f"lambda self, _p=_p: _p({match.group(1)})"
    return eval(code, {"_p": cls.unpacker.pack})  # noqa: S307 - pymavlink's own expression


_PACK_PLANS: dict[type, _PackPlan] = {}


def _pack_plan(cls) -> _PackPlan:
    plan = _PACK_PLANS.get(cls)
    if plan is None:
        plan = _PACK_PLANS[cls] = _PackPlan(cls)
    return plan


def frame_unsigned(msg: cpfmav.MAVLink_message, seq: int, src_system: int,
                   src_component: int) -> bytes:
    """The unsigned MAVLink 2 frame of ``msg``, as ``msg.pack(mav)`` with those header values
    would give; ``msg`` itself is left untouched."""
    plan = _PACK_PLANS.get(type(msg)) or _pack_plan(type(msg))
    payload = plan.payload(msg)
    body = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 truncation, at least 1 byte
    mid = plan.mid
    head = _HEADER.pack(253, len(body), 0, 0, seq, src_system, src_component, mid & 0xFFFF,
                        mid >> 16)
    # one pass over header (less the marker), payload and CRC_EXTRA
    crc = _crc16(plan.crc_extra, _crc16(body, _crc16(head[1:], 0xFFFF)))
    return b"".join((head, body, _CRC.pack(crc)))


def pack_unsigned(msg: cpfmav.MAVLink_message, seq: int, src_system: int,
                  src_component: int) -> bytes:
    """:func:`frame_unsigned`, with the message's ``_header``, ``_payload``, ``_msgbuf`` and
    ``_crc`` set as pymavlink's ``msg.pack(mav)`` sets them."""
    frame = frame_unsigned(msg, seq, src_system, src_component)
    n = frame[1]
    msg._header = _Header(_pack_plan(type(msg)).mid, 0, 0, n, seq, src_system, src_component)
    msg._payload = frame[10:10 + n]
    msg._msgbuf = bytearray(frame)
    msg._crc = frame[-2] | (frame[-1] << 8)
    return frame


class _Plan:
    """How to unpack one message type: its struct, the field order of its constructor (one
    C call where no field is an array), which fields are chars, and ``build``: the message
    from its frame attributes and field values (:func:`_builder`)."""

    __slots__ = ("arrays", "build", "chars", "cls", "crc_extra", "orders", "size", "unpacker")

    def __init__(self, cls) -> None:
        self.cls = cls
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        self.crc_extra = bytes((cls.crc_extra,))
        lens = cls.lengths
        if sum(lens) == len(lens):
            self.orders = operator.itemgetter(*cls.orders) if len(cls.orders) > 1 else None
            self.arrays = None
        else:
            self.orders = None
            self.arrays = tuple((sum(lens[:o]), lens[o]) for o in cls.orders)
        if self.orders is None and self.arrays is None:
            self.arrays = tuple((o, 1) for o in cls.orders)
        self.chars = tuple(i for i, t in enumerate(cls.fieldtypes) if t == "char")
        self.build = _builder(cls)


#: what the generated constructor and ``decode`` leave on a message besides its fields, in
#: the order they first set it: the frame's four, then the type's constants
_FRAME_ATTRS = ("_header", "_payload", "_msgbuf", "_crc")
_CONST_ATTRS = ("_fieldnames", "_type", "_signed", "_link_id", "_instances", "_instance_field",
                "_instance_offset")


def _compiled(name: str, params: list[str], sets: list[tuple[str, str]], env: dict):
    src = f"def {name}({', '.join(params)}):\n    m = _new(_cls)\n" + "".join(
        f"    m.{attr} = {value}\n" for attr, value in sets) + "    return m\n"
    exec(src, env)  # noqa: S102 - source made of pymavlink's own attribute names
    return env[name]


def _usual_layout(cls) -> bool:
    """Whether a message ``cls``'s generated constructor builds holds its fields as given and
    the usual attributes besides, set in the usual order (:data:`_FRAME_ATTRS`, then
    :data:`_CONST_ATTRS` with the type's constants, then the fields): not so where the
    constructor derives a field (PARAM_VALUE's text, ...)."""
    names = list(cls.fieldnames)
    try:
        built = cls(*range(len(names)))
    except Exception:  # noqa: BLE001 - a constructor of another shape
        return False
    attrs = vars(built)
    consts = _consts(cls)
    return (list(attrs) == [*_FRAME_ATTRS, *_CONST_ATTRS, *names]
            and [attrs[k] for k in names] == list(range(len(names)))
            and all(attrs[k] == v and type(attrs[k]) is type(v)
                    for k, v in zip(_CONST_ATTRS, consts, strict=True))
            and attrs["_fieldnames"] is cls.fieldnames
            and vars(built._header) == vars(_Header(cls.id))
            and (attrs["_payload"], attrs["_msgbuf"], attrs["_crc"]) == (None, bytearray(), None))


def _consts(cls) -> tuple:
    return (cls.fieldnames, cls.msgname, False, None, None, cls.instance_field,
            cls.instance_offset)


def _compiled_builder(cls, frame_params: tuple[str, ...], frame_values: tuple[str, ...]):
    """The function ``(*frame_params, *fields) -> message`` that sets ``cls``'s attributes
    one by one in the constructor's order (so the object is laid out as the constructor's,
    compactly), the frame's four from ``frame_values`` (expressions); None if Python cannot
    take a field name as an attribute."""
    names = list(cls.fieldnames)
    fields = [f"f{i}" for i in range(len(names))]
    env = {"_new": object.__new__, "_cls": cls, "_new_header": _new_header, "_mid": cls.id,
           **{f"_c{i}": v for i, v in enumerate(_consts(cls))}}
    sets = [*zip(_FRAME_ATTRS, frame_values),
            *((k, f"_c{i}") for i, k in enumerate(_CONST_ATTRS)), *zip(names, fields)]
    try:
        return _compiled("build", [*frame_params, *fields], sets, env)
    except SyntaxError:
        return None


def _builder(cls):
    """``(header, payload, msgbuf, crc, *fields) -> message``: a decoded ``cls`` without
    the three constructors' calls (its generated one, the base message's, the header's);
    None where the constructor does more than store (:func:`_usual_layout`): then that type
    is constructed."""
    if not _usual_layout(cls):
        return None
    frame = ("h", "payload", "msgbuf", "crc")
    return _compiled_builder(cls, frame, frame)


_MESSAGE_BUILDERS: dict[type, object] = {}


def message_builder(cls):
    """``(*fields) -> message``, equal to ``cls(*fields)`` (same attributes, values, order and
    header), for messages built on hot paths; ``cls`` itself where the constructor does
    more than store (:func:`_usual_layout`)."""
    fn = _MESSAGE_BUILDERS.get(cls)
    if fn is None:
        fn = _compiled_builder(cls, (), ("_new_header(0, 0, 0, 0, _mid, 0, 0)", "None",
                                         "bytearray()", "None")) if _usual_layout(cls) else None
        fn = _MESSAGE_BUILDERS[cls] = fn if fn is not None else cls
    return fn


def _header_builder():
    """``(mlen, seq, srcSystem, srcComponent, msgId, incompat_flags, compat_flags) ->
    MAVLink_header``, its attributes in its constructor's order (checked)."""
    order = list(vars(_Header(0)))
    params = ["mlen", "seq", "srcSystem", "srcComponent", "msgId", "incompat_flags",
              "compat_flags"]
    if sorted(order) != sorted(params):
        return lambda *a: _Header(a[4], a[5], a[6], a[0], a[1], a[2], a[3])
    return _compiled("header", params, [(k, k) for k in order], {"_new": object.__new__,
                                                                   "_cls": _Header})


_new_header = _header_builder()


_PLANS: dict[int, _Plan] = {}


def unpack_unsigned(frame: bytes, msgid: int) -> cpfmav.MAVLink_message:
    """The message of an unsigned MAVLink 2 frame of a known ``msgid`` (delimited already:
    its length agrees with its header). Raises :class:`FrameError` where pymavlink's
    ``decode`` raises."""
    plan = _PLANS.get(msgid)
    if plan is None:
        plan = _PLANS[msgid] = _Plan(cpfmav.mavlink_map[msgid])
    crc = frame[-2] | (frame[-1] << 8)
    if _crc16(plan.crc_extra, _crc16(frame[1:-2], 0xFFFF)) != crc:
        raise FrameError(True)
    mbuf = frame[10:-2]
    if len(mbuf) < plan.size:
        mbuf = mbuf + bytes(plan.size - len(mbuf))
    elif len(mbuf) > plan.size:
        mbuf = mbuf[:plan.size]
    try:
        t = plan.unpacker.unpack(mbuf)
    except struct.error:
        raise FrameError(False) from None
    if plan.orders is not None:
        tlist = plan.orders(t)  # a tuple: a list only where char fields are stripped
        if plan.chars:
            tlist = list(tlist)
    else:
        tlist = []
        for tip, n in plan.arrays:
            f = t[tip]
            tlist.append(f if n == 1 or isinstance(f, bytes) else list(t[tip:tip + n]))
    for i in plan.chars:
        tlist[i] = tlist[i].rstrip(b"\x00")
    msgbuf = bytearray(frame)
    h = _new_header(frame[1], frame[4], frame[5], frame[6], msgid, frame[2], frame[3])
    if plan.build is not None:
        return plan.build(h, msgbuf[6:-2], msgbuf, crc, *tlist)  # sic: pymavlink's offset
    try:
        m = plan.cls(*tlist)
    except Exception:  # noqa: BLE001 - as pymavlink: refuse, never raise further
        raise FrameError(False) from None
    m._header, m._payload, m._msgbuf, m._crc = h, msgbuf[6:-2], msgbuf, crc
    return m
