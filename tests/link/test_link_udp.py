"""URLs, loopback datagram sockets, free ports, and .tlog files that pymavlink reads."""

import csv
import io
import subprocess
import sys
from pathlib import Path

import pytest

from cpf_guidance.core.types import CoordUpdate, seconds
from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.wire.udp import (
    DatagramSocket,
    LinkUrl,
    Scheme,
    TlogWriter,
    find_free_udp_ports,
    parse_url,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "url, expected",
    [
        ("udpin://127.0.0.1:14550", LinkUrl(Scheme.UDPIN, "127.0.0.1", 14550)),
        ("udpin:0.0.0.0:14550", LinkUrl(Scheme.UDPIN, "0.0.0.0", 14550)),
        ("udp:127.0.0.1:14550", LinkUrl(Scheme.UDPIN, "127.0.0.1", 14550)),  # mavutil: listens
        ("udp://:14540", LinkUrl(Scheme.UDPIN, "0.0.0.0", 14540)),  # MAVSDK style
        ("udpout://10.0.0.2:14551", LinkUrl(Scheme.UDPOUT, "10.0.0.2", 14551)),
        ("udpout:localhost:14551", LinkUrl(Scheme.UDPOUT, "localhost", 14551)),
        ("tcp:127.0.0.1:5760", LinkUrl(Scheme.TCP, "127.0.0.1", 5760)),
        ("tcpin://0.0.0.0:5760", LinkUrl(Scheme.TCPIN, "0.0.0.0", 5760)),
        ("udpin://[::1]:14550", LinkUrl(Scheme.UDPIN, "::1", 14550)),
    ],
)
def test_parse_url(url, expected):
    assert parse_url(url) == expected


@pytest.mark.parametrize(
    "url",
    [
        "serial:/dev/ttyS0:57600",
        "udpin://127.0.0.1",
        "udpout://:14550",
        "udpin://h:0",
        "udpin://h:70000",
        "udpin://h:x",
        "14550",
    ],
)
def test_parse_url_errors(url):
    with pytest.raises(ValueError):
        parse_url(url)


def test_free_ports_are_distinct_and_bindable():
    ports = find_free_udp_ports(6)
    assert len(set(ports)) == 6
    socks = [DatagramSocket.bind(("127.0.0.1", p)) for p in ports]
    for s in socks:
        s.close()


def test_loopback_datagrams_with_explicit_destinations():
    with DatagramSocket.bind() as a, DatagramSocket.bind() as b, DatagramSocket.bind() as c:
        assert a.recv() is None  # non-blocking
        a.sendto(b"to-b", b.local_address)
        a.sendto(b"to-c", c.local_address)
        got_b = _wait(b)
        assert got_b == [(b"to-b", a.local_address)]
        assert [d for d, _ in _wait(c)] == [b"to-c"]
        with pytest.raises(ValueError):
            a.sendto(b"nowhere")


def test_udpout_url_has_a_default_peer_and_survives_a_closed_port():
    with DatagramSocket.bind() as server:
        host, port = server.local_address
        with DatagramSocket.for_url(f"udpout://{host}:{port}") as client:
            assert client.sendto(b"hello")
            ((data, addr),) = _wait(server)
            server.sendto(b"back", addr)
            assert [d for d, _ in _wait(client)] == [b"back"]
    (dead,) = find_free_udp_ports(1)
    with DatagramSocket.for_url(f"udpout://127.0.0.1:{dead}") as client:
        for _ in range(3):
            client.sendto(b"x")  # ICMP unreachable must not raise
        assert client.recv() is None


def _wait(sock, n=1, tries=200):
    import select

    out = []
    for _ in range(tries):
        select.select([sock], [], [], 0.01)
        out.extend(sock.recv_all())
        if len(out) >= n:
            return out
    return out


def _write_tlog(path: Path) -> list[int]:
    codec = LinkCodec(3, 191)
    stamps = []
    with TlogWriter(path) as w:
        for k in range(4):
            t_us = 1_000_000 + k * 20_000
            w.write(t_us, codec.encode_coord(CoordUpdate(3, seconds(t_us), k * 0.25, 0.5, -1.0, k)))
            w.write_message(
                t_us, _encoded(codec, cpfmav.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3))
            )
            stamps.append(t_us)
        assert w.packets == 8
    return stamps


def _encoded(codec, msg):
    # pymavlink's own pack leaves the frame in msg's _msgbuf (LinkCodec.encode, unsigned,
    # leaves the message as it was)
    msg.pack(cpfmav.MAVLink(None, srcSystem=codec.system_id, srcComponent=codec.component_id))
    return msg


def _dump(args):
    return subprocess.run(
        [sys.executable, *args], check=True, capture_output=True, text=True, cwd=ROOT
    ).stdout


def test_mavlogdump_reads_the_tlog_with_the_dialect(tmp_path):
    log = tmp_path / "coord.tlog"
    stamps = _write_tlog(log)
    out = _dump(
        [
            str(ROOT / "tools" / "mavlogdump_cpf.py"),
            "--format",
            "csv",
            "--types",
            "CPF_EVENT",
            str(log),
        ]
    )
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [float(r["timestamp"]) for r in rows] == pytest.approx([t / 1e6 for t in stamps])
    assert [float(r["CPF_EVENT.theta"]) for r in rows] == [0.0, 0.25, 0.5, 0.75]
    assert [int(r["CPF_EVENT.seq"]) for r in rows] == [0, 1, 2, 3]


def test_plain_mavlogdump_reads_it_too(tmp_path):
    log = tmp_path / "coord.tlog"
    _write_tlog(log)
    out = _dump(["-m", "pymavlink.tools.mavlogdump", str(log)])
    lines = out.strip().splitlines()
    assert len(lines) == 8
    assert sum("HEARTBEAT" in ln for ln in lines) == 4
    assert sum("UNKNOWN_24000" in ln for ln in lines) == 4  # without the dialect: not lost


def test_frames_written_together_are_the_bytes_of_frames_written_one_by_one(tmp_path):
    codec = LinkCodec(3, 1)
    frames = [codec.encode(cpfmav.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3)),
              bytearray(codec.encode(cpfmav.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0)))]
    with TlogWriter(tmp_path / "one.tlog", epoch_us=7) as one, \
            TlogWriter(tmp_path / "all.tlog", epoch_us=7) as together:
        for t_us in (0, 20_000):
            for f in frames:
                one.write(t_us, bytes(f))
            together.write_frames(t_us, frames)
        together.write_frames(40_000, [])
        assert together.packets == one.packets == 4
    assert (tmp_path / "all.tlog").read_bytes() == (tmp_path / "one.tlog").read_bytes()
