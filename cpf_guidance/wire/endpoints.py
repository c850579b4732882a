"""The companion's autopilot endpoints: UDP datagrams, a TCP connection, a serial port.

A companion computer reaches its autopilot over a serial port (a TELEM port of the flight
controller), through a router (often TCP), or over UDP (SITL, a network radio). The URL says
which:

====================================  ==================================================
``udpin://HOST:PORT``, ``udpout://``  UDP, :func:`cpf_guidance.wire.udp.parse_url`
``tcp://HOST:PORT``                   connect to a TCP server (ArduPilot SITL's SERIAL0
                                      at 5760, mavlink-router's TCP port); also ``tcp:``
``serial:///dev/ttyX:BAUD``           a serial port at BAUD bit/s, 8N1, no flow control
                                      (also ``serial:/dev/ttyX:BAUD``)
====================================  ==================================================

UDP keeps its datagrams (:class:`~cpf_guidance.wire.udp.DatagramSocket`, decoded one by one
with :meth:`~cpf_guidance.wire.codec.LinkCodec.decode_datagram`). TCP and serial carry a
byte stream: :class:`TcpStream` and :class:`SerialStream` hand over whatever bytes have
arrived (``stream = True``), and the caller decodes them with
:meth:`~cpf_guidance.wire.codec.LinkCodec.decode_stream`, the codec's own frame splitter,
which keeps a frame split across reads for the next one.

Both stream endpoints have a :class:`~cpf_guidance.wire.udp.DatagramSocket`'s face
(``fileno``, ``recv``, ``sendto``, ``default_peer``, ``send_errors``, ``kernel_drops``,
``close``), so the autopilot link drives all three alike. They never block and never raise
on I/O: what cannot be written now waits in an outgoing buffer (whole writes only, so the
stream stays framed; beyond ``max_pending`` bytes a write is dropped and counted); a
connection or port that fails (the autopilot rebooted, the cable came out) is closed and
reopened on a later send, at most once per ``retry_s`` (link housekeeping: wall clock).
While closed, ``fileno`` is an idle descriptor that ``select`` never reports.
"""

from __future__ import annotations

import enum
import os
import select
import socket
import time
from dataclasses import dataclass

from cpf_guidance.wire.udp import Address, DatagramSocket, LinkUrl, Scheme, parse_url

__all__ = ["SerialUrl", "parse_endpoint", "open_endpoint", "is_stream", "TcpStream",
           "SerialStream", "EndpointState"]


@dataclass(frozen=True, slots=True)
class SerialUrl:
    """A serial port and its speed (bit/s)."""

    device: str
    baud: int

    @property
    def address(self) -> Address:
        return (self.device, self.baud)

    def __str__(self) -> str:
        return f"serial://{self.device}:{self.baud}"


_BAUDS = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 111100, 115200, 230400, 256000,
          460800, 500000, 921600, 1000000, 1500000, 2000000)


def parse_endpoint(url: str) -> LinkUrl | SerialUrl:
    """An autopilot endpoint URL (see the module table); ValueError naming what is wrong."""
    text = url.strip()
    if text.lower().startswith("serial:"):
        rest = text[len("serial:"):]
        if rest.startswith("//"):
            rest = rest[2:]
        device, sep, baud_text = rest.rpartition(":")
        if not sep or not device:
            raise ValueError(f"{url!r}: expected serial:///dev/ttyX:BAUD "
                             f"(e.g. serial:///dev/ttyUSB0:921600)")
        try:
            baud = int(baud_text)
        except ValueError:
            raise ValueError(f"{url!r}: baud rate {baud_text!r} is not a number") from None
        if baud not in _BAUDS:
            raise ValueError(f"{url!r}: baud rate {baud} is not one of "
                             f"{', '.join(map(str, _BAUDS))}")
        return SerialUrl(device, baud)
    u = parse_url(text)
    if u.scheme is Scheme.TCPIN:
        raise ValueError(f"{url!r}: tcpin (listening for the autopilot) is not supported; "
                         f"connect with tcp://HOST:PORT")
    return u


class EndpointState(enum.Enum):
    OPEN = "open"
    CLOSED = "closed"  # failed or not yet opened: reopened on a later send


class _ByteStream:
    """What TCP and serial share: the outgoing buffer, reopening, the idle descriptor."""

    stream = True

    def __init__(self, peer: Address, retry_s: float, max_pending: int) -> None:
        self.default_peer: Address = peer
        self.retry_s = retry_s
        self.max_pending = max_pending
        self.send_errors = 0  # writes dropped (closed and not reopenable, buffer full)
        self.opens = 0
        self.failures = 0  # opens that failed, and connections lost
        self.last_error = ""
        self._out = bytearray()
        self._next_try = 0.0
        self._idle_r, self._idle_w = socket.socketpair()
        self.state = EndpointState.CLOSED
        self._try_open()

    # -- for subclasses -------------------------------------------------------------------
    def _open(self) -> None:
        raise NotImplementedError

    def _fd(self) -> int:
        raise NotImplementedError

    def _read(self) -> bytes | None:
        """Bytes now (b"": closed by the other end), None if nothing; may raise OSError."""
        raise NotImplementedError

    def _write(self, data: memoryview) -> int:
        """Bytes written now (0 if none fit); may raise OSError."""
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    # -- the DatagramSocket face ------------------------------------------------------------
    def fileno(self) -> int:
        return self._fd() if self.state is EndpointState.OPEN else self._idle_r.fileno()

    def recv(self) -> tuple[bytes, Address] | None:
        """The bytes that have arrived, or None (nothing, or the endpoint is closed)."""
        if self.state is not EndpointState.OPEN:
            return None
        self._flush()
        try:
            data = self._read()
        except OSError as exc:
            self._fail(exc)
            return None
        if data is None:
            return None
        if not data:
            self._fail(ConnectionResetError("closed by the other end"))
            return None
        return data, self.default_peer

    def sendto(self, data: bytes, addr: Address | None = None) -> bool:
        """Queue ``data`` whole and write what fits now; False if it was dropped."""
        if self.state is not EndpointState.OPEN and not self._try_open():
            self.send_errors += 1
            return False
        if len(self._out) + len(data) > self.max_pending:
            self.send_errors += 1
            return False
        self._out += data
        self._flush()
        return True

    def kernel_drops(self) -> int | None:
        return None  # not measurable for a stream

    @property
    def rcvbuf_bytes(self) -> int | None:
        return None  # the kernel's default for the connection or the tty

    def close(self) -> None:
        if self.state is EndpointState.OPEN:
            self._close()
        self.state = EndpointState.CLOSED
        self._idle_r.close()
        self._idle_w.close()

    # -- internals --------------------------------------------------------------------------
    def _try_open(self) -> bool:
        now = time.monotonic()
        if now < self._next_try:
            return False
        try:
            self._open()
        except (OSError, ValueError) as exc:
            self._next_try = now + self.retry_s
            self.failures += 1
            self.last_error = str(exc)
            return False
        self.state = EndpointState.OPEN
        self.opens += 1
        self._out.clear()  # a new connection starts on a frame boundary
        return True

    def _flush(self) -> None:
        while self._out:
            try:
                n = self._write(memoryview(self._out))
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._fail(exc)
                return
            if n <= 0:
                return
            del self._out[:n]

    def _fail(self, exc: Exception) -> None:
        try:
            self._close()
        except OSError:
            pass
        self.state = EndpointState.CLOSED
        self.failures += 1
        self.last_error = str(exc)
        self._next_try = time.monotonic() + self.retry_s


class TcpStream(_ByteStream):
    """A TCP connection to ``url``'s host and port (see the module docstring)."""

    def __init__(self, url: LinkUrl, connect_timeout_s: float = 1.0, retry_s: float = 1.0,
                 max_pending: int = 1 << 20) -> None:
        self.connect_timeout_s = connect_timeout_s
        self._sock: socket.socket | None = None
        super().__init__(url.address, retry_s, max_pending)

    def _open(self) -> None:
        sock = socket.create_connection(self.default_peer, timeout=self.connect_timeout_s)
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock

    def _fd(self) -> int:
        assert self._sock is not None
        return self._sock.fileno()

    def _read(self) -> bytes | None:
        assert self._sock is not None
        try:
            return self._sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return None

    def _write(self, data: memoryview) -> int:
        assert self._sock is not None
        return self._sock.send(data)

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class SerialStream(_ByteStream):
    """A serial port (pyserial opens and configures it: raw, 8N1, the URL's baud rate)."""

    def __init__(self, url: SerialUrl, retry_s: float = 1.0,
                 max_pending: int = 1 << 16) -> None:
        self.baud = url.baud
        self._port = None
        super().__init__(url.address, retry_s, max_pending)

    def _open(self) -> None:
        import serial  # pyserial; imported only for a serial endpoint

        try:
            self._port = serial.Serial(self.default_peer[0], self.baud, timeout=0,
                                       write_timeout=0, exclusive=True)
        except serial.SerialException as exc:
            raise OSError(str(exc)) from None

    def _fd(self) -> int:
        assert self._port is not None
        return self._port.fileno()

    def _read(self) -> bytes | None:
        # a raw tty (VMIN = VTIME = 0) reads b"" both when nothing is there and when the
        # device is gone: only a descriptor that select calls readable and that then gives
        # nothing is gone (pyserial's own rule)
        fd = self._fd()
        if not select.select([fd], [], [], 0.0)[0]:
            return None
        try:
            return os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return None

    def _write(self, data: memoryview) -> int:
        try:
            return os.write(self._fd(), data)
        except (BlockingIOError, InterruptedError):
            return 0

    def _close(self) -> None:
        if self._port is not None:
            self._port.close()
            self._port = None


def open_endpoint(url: str | LinkUrl | SerialUrl, rcvbuf: int | None = None
                  ) -> DatagramSocket | TcpStream | SerialStream:
    """The endpoint a URL names: a UDP socket (with a ``rcvbuf``-byte receive buffer when
    given), a TCP connection or a serial port."""
    u = parse_endpoint(url) if isinstance(url, str) else url
    if isinstance(u, SerialUrl):
        return SerialStream(u)
    if u.scheme is Scheme.TCP:
        return TcpStream(u)
    if u.scheme in (Scheme.UDPIN, Scheme.UDPOUT):
        return DatagramSocket.for_url(u, rcvbuf=rcvbuf)
    raise ValueError(f"{u}: not an autopilot endpoint (udpin, udpout, tcp, serial)")


def is_stream(endpoint: object) -> bool:
    """Whether an endpoint carries a byte stream (decode with ``decode_stream``)."""
    return isinstance(endpoint, _ByteStream)
