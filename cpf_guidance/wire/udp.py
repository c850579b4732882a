"""Thin UDP helpers: connection URLs, a non-blocking datagram socket, free ports, tlog writing.

These are the only I/O pieces of the link layer, and they hold no protocol logic: bytes in,
bytes out. A neighbour link is a :class:`DatagramSocket` with an explicit ``sendto`` per
neighbour (mavutil's udpin answers every peer that ever wrote to it, docs/FACTS.md).

Connection URLs, as mavutil and MAVSDK write them:

============================  =================================================
``udpin://HOST:PORT``         listen on HOST:PORT (also ``udpin:HOST:PORT``;
``udp:HOST:PORT``             mavutil's ``udp:`` listens too, and so does
``udp://HOST:PORT``           MAVSDK's ``udp://``; an empty host is 0.0.0.0)
``udpout://HOST:PORT``        send to HOST:PORT from an ephemeral local port
                              (also ``udpout:HOST:PORT``)
``tcp:HOST:PORT``             connect to a TCP server (``tcp://`` too); opened by
                              :mod:`cpf_guidance.wire.endpoints`
``tcpin:HOST:PORT``           listen for TCP; parsed only
============================  =================================================

A .tlog is what MAVProxy and pymavlink write: for every packet an 8-byte big-endian time
stamp in µs, then the raw MAVLink frame. :class:`TlogWriter` stamps with the caller's
(simulated) clock, never the wall clock; pymavlink's ``mavlogdump.py`` reads it (the low two
bits of the stamp are taken by pymavlink as a link number).
"""

from __future__ import annotations

import enum
import errno
import os
import select
import socket
import struct
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import BinaryIO

__all__ = [
    "Scheme",
    "LinkUrl",
    "parse_url",
    "DatagramSocket",
    "find_free_udp_ports",
    "TlogWriter",
]

Address = tuple[str, int]


class Scheme(enum.Enum):
    UDPIN = "udpin"
    UDPOUT = "udpout"
    TCP = "tcp"
    TCPIN = "tcpin"


_SCHEMES = {
    "udpin": Scheme.UDPIN,
    "udp": Scheme.UDPIN,
    "udpout": Scheme.UDPOUT,
    "tcp": Scheme.TCP,
    "tcpin": Scheme.TCPIN,
}


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed connection URL."""

    scheme: Scheme
    host: str
    port: int

    @property
    def address(self) -> Address:
        return (self.host, self.port)

    def __str__(self) -> str:
        return f"{self.scheme.value}://{self.host}:{self.port}"


def parse_url(url: str) -> LinkUrl:
    """Parse ``scheme://host:port`` or ``scheme:host:port`` (see the module table).

    Raises ValueError naming what is wrong.
    """
    text = url.strip()
    if "://" in text:
        name, rest = text.split("://", 1)
    elif ":" in text:
        name, rest = text.split(":", 1)
    else:
        raise ValueError(f"{url!r}: expected scheme://host:port")
    scheme = _SCHEMES.get(name.lower())
    if scheme is None:
        raise ValueError(f"{url!r}: unknown scheme {name!r} (udpin, udpout, udp, tcp, tcpin)")
    if rest.startswith("["):  # [IPv6]:port
        host, sep, port_text = rest[1:].partition("]:")
        if not sep:
            raise ValueError(f"{url!r}: expected [address]:port")
    else:
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise ValueError(f"{url!r}: missing :port")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"{url!r}: port {port_text!r} is not a number") from None
    if not 0 < port < 65536:
        raise ValueError(f"{url!r}: port {port} out of 1..65535")
    if not host:
        if scheme in (Scheme.UDPOUT, Scheme.TCP):
            raise ValueError(f"{url!r}: a host is needed to send to")
        host = "0.0.0.0"
    return LinkUrl(scheme, host, port)


class DatagramSocket:
    """A non-blocking UDP socket with explicit destinations.

    ``DatagramSocket.bind(addr)`` listens on ``addr`` (port 0: any free port, see
    :attr:`local_address`); ``DatagramSocket.for_url(url)`` opens what a udpin/udpout URL
    says, with ``default_peer`` set for udpout. Receiving never blocks: :meth:`recv` returns
    None when nothing is waiting. Sending never raises on a full buffer or an unreachable
    peer (ICMP errors from an earlier send): such datagrams are counted in
    :attr:`send_errors` and dropped, as UDP would.
    """

    def __init__(self, sock: socket.socket, default_peer: Address | None = None) -> None:
        sock.setblocking(False)
        self._sock = sock
        self.default_peer = default_peer
        self.send_errors = 0
        # readiness asked of the kernel before each read: an empty socket answers a poll far
        # more cheaply than a recvfrom raising BlockingIOError, the end of every read loop
        poller = select.poll()
        poller.register(sock.fileno(), select.POLLIN)
        self._waiting = poller.poll

    @classmethod
    def bind(cls, address: Address = ("127.0.0.1", 0), rcvbuf: int | None = None) -> DatagramSocket:
        family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        if rcvbuf is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        sock.bind(address)
        return cls(sock)

    @classmethod
    def for_url(cls, url: str | LinkUrl, rcvbuf: int | None = None) -> DatagramSocket:
        u = parse_url(url) if isinstance(url, str) else url
        if u.scheme == Scheme.UDPIN:
            return cls.bind(u.address, rcvbuf)
        if u.scheme == Scheme.UDPOUT:
            local = ("::", 0) if ":" in u.host else ("0.0.0.0", 0)
            s = cls.bind(local, rcvbuf)
            s.default_peer = u.address
            return s
        raise ValueError(f"{u}: not a UDP URL (TCP is not implemented yet)")

    @property
    def local_address(self) -> Address:
        return self._sock.getsockname()[:2]

    def fileno(self) -> int:
        return self._sock.fileno()

    @property
    def rcvbuf_bytes(self) -> int | None:
        """SO_RCVBUF as the kernel reads it back (Linux caps what is asked for at
        net.core.rmem_max and doubles it for its bookkeeping); None once closed."""
        try:
            return self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        except OSError:
            return None

    def sendto(self, data: bytes, address: Address | None = None) -> bool:
        """Send one datagram to ``address`` (default: :attr:`default_peer`); False if dropped."""
        dest = address if address is not None else self.default_peer
        if dest is None:
            raise ValueError("no destination: pass an address or set default_peer")
        try:
            self._sock.sendto(data, dest)
            return True
        except (BlockingIOError, ConnectionRefusedError):
            self.send_errors += 1
            return False
        except OSError as exc:
            if exc.errno in (
                errno.ENOBUFS,
                errno.EAGAIN,
                errno.ECONNREFUSED,
                errno.EHOSTUNREACH,
                errno.ENETUNREACH,
            ):
                self.send_errors += 1
                return False
            raise

    def recv(self, bufsize: int = 65535) -> tuple[bytes, Address] | None:
        """One waiting datagram and its sender, or None."""
        while self._waiting(0):  # a datagram, an error to read (ICMP), or a closed socket
            try:
                data, addr = self._sock.recvfrom(bufsize)
                return data, addr[:2]
            except BlockingIOError:
                return None
            except ConnectionRefusedError:
                continue  # ICMP port unreachable from an earlier send: skip it
        return None

    def recv_all(self, bufsize: int = 65535) -> list[tuple[bytes, Address]]:
        """Every datagram waiting now, in arrival order."""
        out = []
        while (item := self.recv(bufsize)) is not None:
            out.append(item)
        return out

    def kernel_drops(self) -> int | None:
        """Datagrams the kernel dropped on this socket (receive buffer full), from
        /proc/net/udp(6); None where that is not available (not Linux, closed)."""
        try:
            inode = os.fstat(self._sock.fileno()).st_ino
        except (OSError, ValueError):
            return None
        for table in ("/proc/net/udp", "/proc/net/udp6"):
            try:
                with open(table) as f:
                    next(f)
                    for line in f:
                        cols = line.split()
                        if len(cols) >= 13 and cols[9] == str(inode):
                            return int(cols[12])
            except (OSError, StopIteration, ValueError):
                continue
        return None

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> DatagramSocket:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def find_free_udp_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """``n`` distinct UDP ports free on ``host`` now (the OS picks them: bind to port 0).

    All sockets are held open together so the ports are distinct, then closed. Another
    process may take a port before it is used again; bind promptly, or better, bind port 0
    yourself and pass :attr:`DatagramSocket.local_address` on.
    """
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind((host, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Writes a pymavlink-compatible .tlog: per packet a big-endian µs stamp, then the frame.

    Parameters
    ----------
    path : file to create (truncated if it exists).
    epoch_us : added to every stamp, e.g. a fixed UNIX time so log viewers show a date;
        0 keeps the simulated time as it is (viewers then show 1970).
    flush_s : written out at most this long (wall time) after a packet, so that a reader
        can follow a live log.
    """

    def __init__(self, path: str | os.PathLike[str], epoch_us: int = 0,
                 flush_s: float = 0.5) -> None:
        self.path = os.fspath(path)
        self.epoch_us = epoch_us
        self.packets = 0
        self.flush_s = flush_s
        self._next_flush = time.monotonic() + flush_s
        self._f: BinaryIO | None = open(self.path, "wb")

    def write(self, t_us: int, packet: bytes) -> None:
        """Append one MAVLink frame received or sent at simulated time ``t_us``.

        One frame per call: a datagram holding several frames must be written frame by
        frame (:meth:`write_message` with the decoded messages), or readers lose sync.
        """
        if self._f is None:
            raise ValueError("TlogWriter is closed")
        self._f.write(_STAMP.pack(self.epoch_us + t_us) + packet)
        self.packets += 1
        now = time.monotonic()
        if now >= self._next_flush:
            self._next_flush = now + self.flush_s
            self._f.flush()

    def write_frames(self, t_us: int, packets: Iterable[bytes | bytearray]) -> None:
        """Append MAVLink frames received or sent together at simulated time ``t_us``, each
        with its stamp, in one write: the file's bytes are those of :meth:`write` frame by
        frame."""
        if self._f is None:
            raise ValueError("TlogWriter is closed")
        stamp = _STAMP.pack(self.epoch_us + t_us)
        n0 = self.packets
        parts = []
        for packet in packets:
            parts.append(stamp)
            parts.append(packet)
        self.packets = n0 + len(parts) // 2
        if not parts:
            return
        self._f.write(b"".join(parts))
        now = time.monotonic()
        if now >= self._next_flush:
            self._next_flush = now + self.flush_s
            self._f.flush()

    def write_message(self, t_us: int, msg) -> None:
        """Append a decoded pymavlink message, or one packed by pymavlink's ``msg.pack`` (its
        raw frame, signature included; :meth:`LinkCodec.encode` returns the frame instead)."""
        self.write(t_us, bytes(msg.get_msgbuf()))

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
