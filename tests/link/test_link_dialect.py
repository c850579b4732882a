"""The dialect and its committed, generated codec."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pymavlink
import pytest

ROOT = Path(__file__).resolve().parents[2]
XML = ROOT / "cpf_guidance" / "wire" / "dialect" / "cpf.xml"
CODEC = ROOT / "cpf_guidance" / "wire" / "cpfmav.py"


def _gen_tool():
    spec = importlib.util.spec_from_file_location("gen_dialect", ROOT / "tools" / "gen_dialect.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_codec_was_generated_from_this_xml():
    gen = _gen_tool()
    header = gen.parse_header(CODEC.read_text())
    assert header is not None, "cpfmav.py lacks the generator's header: regenerate it"
    sha, _version = header
    assert sha == gen.xml_sha256(XML), "cpf.xml changed: run tools/gen_dialect.py"


def test_committed_codec_is_what_the_generator_writes():
    gen = _gen_tool()
    committed = CODEC.read_text()
    _, version = gen.parse_header(committed)
    if version != pymavlink.__version__:
        pytest.skip(f"codec generated with pymavlink {version}, {pymavlink.__version__} installed")
    assert gen.generate_source(XML) == committed, "out of date: run tools/gen_dialect.py"


def test_dialect_defines_cpf_messages_with_doubles():
    from cpf_guidance.wire import cpfmav

    ev = cpfmav.MAVLink_cpf_event_message
    assert (ev.id, cpfmav.MAVLink_cpf_query_message.id, cpfmav.MAVLink_cpf_reply_message.id) == (
        24000,
        24001,
        24002,
    )
    assert dict(zip(ev.fieldnames, ev.fieldtypes, strict=True)) == {
        "time_usec": "uint64_t",
        "theta": "double",
        "v_r": "double",
        "q": "double",
        "seq": "uint32_t",
        "flags": "uint8_t",
        "target_system": "uint8_t",
        "target_component": "uint8_t",
    }
    rep = cpfmav.MAVLink_cpf_reply_message
    assert {f: t for f, t in zip(rep.fieldnames, rep.fieldtypes, strict=True)}["theta"] == "double"
    # ardupilotmega is included: ArduPlane's WIND and mode numbers come with it
    assert cpfmav.MAVLINK_MSG_ID_WIND == 168
    assert cpfmav.PLANE_MODE_GUIDED == 15
    assert cpfmav.CPF_EVENT_FLAGS_LEAVING == 8


def test_link_layer_leaves_pymavlink_global_state_alone():
    code = (
        "import sys\n"
        "import cpf_guidance.wire.codec, cpf_guidance.standin.endpoint, cpf_guidance.wire.udp\n"
        "import cpf_guidance.wire.telemetry\n"
        "assert 'pymavlink.mavutil' not in sys.modules, 'mavutil imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    v20 = Path(pymavlink.__file__).parent / "dialects" / "v20"
    assert not list(v20.glob("cpf*")), "something generated the dialect into pymavlink"


def test_telemetry_is_free_of_pymavlink():
    code = (
        "import sys\n"
        "import cpf_guidance.wire.telemetry\n"
        "assert not any(m.startswith('pymavlink') for m in sys.modules), 'imports pymavlink'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_lockstep_ack_round_trips():
    from cpf_guidance.wire import cpfmav
    from cpf_guidance.wire.codec import LinkCodec
    from cpf_guidance.wire.lockstep import START, is_lockstep_ack, lockstep_ack

    ack = cpfmav.MAVLink_cpf_lockstep_ack_message
    assert ack.id == 24010
    assert dict(zip(ack.fieldnames, ack.fieldtypes, strict=True))["time_usec"] == "uint64_t"
    tx, rx = LinkCodec(7, 191), LinkCodec(7, 1)
    data = tx.encode(lockstep_ack(123_000_000, 7, coord_sent=2)) + tx.encode(
        lockstep_ack(0, 7, start=True))
    a, b = rx.decode_datagram(data).messages
    assert is_lockstep_ack(a) and a.time_usec == 123_000_000 and a.coord_sent == 2
    assert a.flags == 0 and b.flags == START and b.time_usec == 0


def test_codec_is_marked_generated_and_ignores_the_mav_ignore_crc_environment():
    """The environment cannot switch the CRC check off: with MAV_IGNORE_CRC=1 set, the codec
    still refuses a frame whose checksum is damaged."""
    lines = CODEC.read_text().split("\n", 3)
    assert "@generated" in lines[1]
    probe = (
        "from cpf_guidance.wire import cpfmav\n"
        "mav = cpfmav.MAVLink(None, srcSystem=1, srcComponent=1)\n"
        "frame = bytearray(cpfmav.MAVLink_heartbeat_message(1, 3, 0, 0, 0, 3).pack(mav))\n"
        "frame[-1] ^= 0xFF\n"
        "try:\n"
        "    mav.parse_char(bytes(frame))\n"
        "except cpfmav.MAVError as exc:\n"
        "    print('refused', 'CRC' in str(exc) or 'crc' in str(exc))\n"
        "else:\n"
        "    print('accepted')\n"
    )
    env = {**__import__("os").environ, "MAV_IGNORE_CRC": "1"}
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout
    assert out.strip() == "refused True", out
