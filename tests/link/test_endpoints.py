"""Autopilot endpoints: URL parsing, the stream parser, TCP and serial byte streams."""

from __future__ import annotations

import os
import select
import socket
import time

import pytest

from cpf_guidance.wire import cpfmav
from cpf_guidance.wire.codec import LinkCodec, RejectReason, set_mode
from cpf_guidance.wire.endpoints import (
    EndpointState, SerialStream, SerialUrl, TcpStream, is_stream, open_endpoint,
    parse_endpoint,
)
from cpf_guidance.wire.udp import DatagramSocket, LinkUrl, Scheme


def test_parse_endpoint():
    assert parse_endpoint("serial:///dev/ttyUSB0:921600") == SerialUrl("/dev/ttyUSB0", 921600)
    assert parse_endpoint("serial:/dev/ttyAMA0:57600") == SerialUrl("/dev/ttyAMA0", 57600)
    assert parse_endpoint("tcp://127.0.0.1:5760") == LinkUrl(Scheme.TCP, "127.0.0.1", 5760)
    assert parse_endpoint("udpin://0.0.0.0:14560").scheme is Scheme.UDPIN
    for bad, word in [("serial:///dev/ttyUSB0", "BAUD"), ("serial:///dev/ttyS0:fast", "fast"),
                      ("serial:///dev/ttyS0:12345", "12345"), ("tcpin://0.0.0.0:5760", "tcpin"),
                      ("tcp://:5760", "host"), ("carrier-pigeon://x:1", "scheme")]:
        with pytest.raises(ValueError, match=word):
            parse_endpoint(bad)


def _frames(n: int, sysid: int = 1) -> list[bytes]:
    tx = LinkCodec(sysid, 1)
    return [tx.encode(cpfmav.MAVLink_heartbeat_message(1, 3, 217, k, 4, 3)) for k in range(n)]


def test_stream_parser_frames_split_at_every_byte_and_garbage_between():
    """Three frames with junk between them, cut into two reads at every possible point: the
    same three messages come out, junk counted once per region, nothing kept at the end."""
    f = _frames(3)
    data = b"\x00\x13junk" + f[0] + f[1] + b"\xfd\x01" + b"zz" + f[2]
    for cut in range(len(data) + 1):
        rx = LinkCodec(2, 1)
        got = list(rx.decode_stream(data[:cut]).messages) + list(
            rx.decode_stream(data[cut:]).messages)
        assert [m.custom_mode for m in got] == [0, 1, 2], cut
        assert rx._stream_buf == b""
        assert rx.counters.rejects[RejectReason.JUNK] >= 1
    # byte by byte
    rx = LinkCodec(2, 1)
    got = [m for b in data for m in rx.decode_stream(bytes([b])).messages]
    assert [m.custom_mode for m in got] == [0, 1, 2]


def test_stream_parser_a_forged_length_costs_no_good_frame():
    """A header claiming a 255-byte payload in front of good frames: once enough bytes are
    in, its CRC fails and every good frame behind it is found."""
    f = _frames(20)  # 21 bytes each: 420 in all, beyond the 267 the header claims
    forged = bytes([0xFD, 255, 0, 0, 0, 1, 1, 0, 0, 0])
    rx = LinkCodec(2, 1)
    got = rx.decode_stream(forged + b"".join(f[:3])).messages  # waits: 255 bytes claimed
    assert got == ()
    got = rx.decode_stream(b"".join(f[3:])).messages
    assert [m.custom_mode for m in got] == list(range(20))
    assert sum(rx.counters.rejects.values()) == 1


def test_open_endpoint_kinds(tmp_path):
    u = open_endpoint("udpout://127.0.0.1:9")
    assert isinstance(u, DatagramSocket) and not is_stream(u)
    u.close()
    # nothing listens there: the TCP endpoint stays closed, never raises, retries later
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t = open_endpoint(f"tcp://127.0.0.1:{port}")
    assert is_stream(t) and t.state is EndpointState.CLOSED and t.last_error
    assert t.recv() is None and t.sendto(b"x") is False and t.send_errors == 1
    assert select.select([t], [], [], 0.0)[0] == []  # idle while closed
    t.close()
    s = open_endpoint(f"serial://{tmp_path / 'no-such-tty'}:57600")
    assert isinstance(s, SerialStream) and s.state is EndpointState.CLOSED
    s.close()


def _read_until(fd_or_sock, n: int, timeout_s: float = 10.0) -> bytes:
    out = b""
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        r, _, _ = select.select([fd_or_sock], [], [], 0.1)
        if r:
            chunk = (fd_or_sock.recv(65536) if isinstance(fd_or_sock, socket.socket)
                     else os.read(fd_or_sock, 65536))
            if not chunk:
                break
            out += chunk
    return out


def test_tcp_stream_both_ways_and_reconnects():
    """A TCP server on 127.0.0.1 plays the autopilot: frames both ways, split as TCP likes;
    when the server drops the connection the endpoint notices, and the next send after
    ``retry_s`` connects again."""
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    ep = TcpStream(LinkUrl(Scheme.TCP, "127.0.0.1", port), retry_s=0.0)
    conn, _ = srv.accept()
    rx, tx = LinkCodec(1, 1), LinkCodec(2, 191)
    msg = tx.encode(set_mode(15, 1))
    assert ep.sendto(msg * 3)
    got = rx.decode_stream(_read_until(conn, 3 * len(msg))).messages
    assert [m.custom_mode for m in got] == [15, 15, 15]
    f = _frames(5)
    conn.sendall(b"".join(f))
    mine, codec = [], LinkCodec(2, 191)
    deadline = time.monotonic() + 10.0
    while len(mine) < 5 and time.monotonic() < deadline:
        select.select([ep], [], [], 0.1)
        if (item := ep.recv()) is not None:
            mine += codec.decode_stream(item[0]).messages
    assert [m.custom_mode for m in mine] == list(range(5))
    conn.close()  # the autopilot's side goes away
    deadline = time.monotonic() + 10.0
    while ep.state is EndpointState.OPEN and time.monotonic() < deadline:
        select.select([ep], [], [], 0.1)
        ep.recv()
    assert ep.state is EndpointState.CLOSED and ep.failures == 1
    assert ep.sendto(msg)  # reconnects
    conn2, _ = srv.accept()
    assert _read_until(conn2, len(msg)) == msg and ep.opens == 2
    conn2.close()
    ep.close()
    srv.close()


def test_serial_stream_through_a_pseudo_terminal():
    """Real bytes through a real tty: pyserial opens the slave side of a pseudo-terminal
    pair at 57600 bit/s (raw), the test plays the autopilot on the master side."""
    master, slave = os.openpty()
    try:
        ep = SerialStream(SerialUrl(os.ttyname(slave), 57600))
        assert ep.state is EndpointState.OPEN, ep.last_error
        f = _frames(4)
        data = b"\x7fnoise" + b"".join(f)
        os.write(master, data[:17])
        os.write(master, data[17:])
        codec, got = LinkCodec(2, 191), []
        deadline = time.monotonic() + 10.0
        while len(got) < 4 and time.monotonic() < deadline:
            select.select([ep], [], [], 0.1)
            if (item := ep.recv()) is not None:
                got += codec.decode_stream(item[0]).messages
        assert [m.custom_mode for m in got] == [0, 1, 2, 3]
        assert codec.counters.rejects[RejectReason.JUNK] == 1
        out = LinkCodec(2, 191).encode(set_mode(15, 1))
        assert ep.sendto(out)
        assert _read_until(master, len(out)) == out  # no byte translated by the tty
        ep.close()
    finally:
        os.close(master)
        os.close(slave)


def test_others_traffic_is_not_for_us_and_not_a_reject():
    """Over UDP (udpin, as next to ArduPlane SITL's --serial1 udpclient): a GCS's command to
    component 0 and the autopilot's ack to that GCS reach the companion's link (ArduPilot
    routes them to every link); they are counted in not_for_us, never as rejects, and only
    the autopilot's own traffic reaches the guidance."""
    from cpf_guidance.companion.process import AutopilotLink

    from cpf_guidance.wire.udp import find_free_udp_ports

    (port,) = find_free_udp_ports(1)
    link = AutopilotLink(f"udpin://127.0.0.1:{port}", 1, 191, 1, 1)
    autopilot, gcs = LinkCodec(1, 1), LinkCodec(255, 190)
    hb = cpfmav.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3)
    cmd = cpfmav.MAVLink_command_long_message(1, 0, cpfmav.MAV_CMD_DO_SET_SERVO, 0, 9, 1500,
                                              0, 0, 0, 0, 0)
    ack_gcs = cpfmav.MAVLink_command_ack_message(cpfmav.MAV_CMD_DO_SET_SERVO, 0, 0, 0, 255, 190)
    ack_us = cpfmav.MAVLink_command_ack_message(511, 0, 0, 0, 1, 191)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(autopilot.encode(hb) + gcs.encode(cmd) + autopilot.encode(ack_gcs)
                 + autopilot.encode(ack_us), ("127.0.0.1", port))
        got: list = []
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            select.select([link], [], [], 0.1)
            got = [m for msgs in link.receive(0) for m in msgs]
    assert [m.get_type() for m in got] == ["HEARTBEAT", "COMMAND_ACK"]
    assert got[1].command == 511
    assert link.not_for_us == {"COMMAND_LONG": 1, "COMMAND_ACK": 1}
    assert link.rejects_by_reason() == {}
    link.close()


def test_the_command_line_takes_tcp_and_serial():
    from cpf_guidance.argtypes import autopilot_url

    assert autopilot_url("tcp://localhost:5760") == "tcp://127.0.0.1:5760"
    assert autopilot_url("serial:/dev/ttyAMA0:921600") == "serial:///dev/ttyAMA0:921600"
    assert parse_endpoint(autopilot_url("serial:/dev/ttyAMA0:921600")) == SerialUrl(
        "/dev/ttyAMA0", 921600)
