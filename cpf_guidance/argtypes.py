"""argparse ``type=`` functions of the ``cpf`` command: numbers and addresses checked when the
command line is read, so a bad value is one line naming the option (exit 2) before anything
starts.

Each takes the text of one argument and returns the value, or raises
``argparse.ArgumentTypeError`` with the reason (argparse prefixes the option's name).
"""

from __future__ import annotations

import argparse
import math
import socket

from cpf_guidance.wire.endpoints import parse_endpoint
from cpf_guidance.wire.udp import Scheme, parse_url

__all__ = ["positive_float", "positive_int", "seed", "mavlink_id", "host", "gcs_url",
           "autopilot_url", "resolve_host"]


def _number(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if math.isnan(x):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (NaN)")
    if math.isinf(x):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return x


def positive_float(text: str) -> float:
    """A finite number > 0 (seconds, ...)."""
    x = _number(text)
    if x <= 0:
        raise argparse.ArgumentTypeError(f"{text} must be greater than 0")
    return x


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None


def positive_int(text: str) -> int:
    """A whole number ≥ 1 (a count)."""
    n = _integer(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text} must be at least 1")
    return n


def seed(text: str) -> int:
    """A mission seed: a whole number in 0 .. 2**63 − 1 (as ``seed`` in a mission)."""
    n = _integer(text)
    if not 0 <= n < 2**63:
        raise argparse.ArgumentTypeError(f"{text} must be a whole number from 0 to 2**63 - 1")
    return n


def mavlink_id(text: str) -> int:
    """A MAVLink system or component id, 1..255 (an aircraft id is its system id)."""
    n = _integer(text)
    if not 1 <= n <= 255:
        raise argparse.ArgumentTypeError(f"{text} is not a MAVLink id (1 to 255)")
    return n


def resolve_host(host: str, port: int) -> str:
    """The IPv4/IPv6 address of ``host`` (a name is resolved once, here); ValueError if it
    cannot be resolved."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ValueError(f"cannot resolve host {host!r}: {getattr(exc, 'strerror', exc)}") \
            from None
    return str(infos[0][4][0])


def host(text: str) -> str:
    """A host to bind on: an address, or a name resolved once, here (returned as the
    address)."""
    try:
        return resolve_host(text, 0)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _url(text: str, schemes: tuple[Scheme, ...], what: str):
    try:
        u = parse_url(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if u.scheme not in schemes:
        raise argparse.ArgumentTypeError(
            f"{text!r}: {what} is a {' or '.join(s.value for s in schemes)} URL")
    try:
        host = resolve_host(u.host, u.port)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from None
    return u, host


def _resolved(u, host: str) -> str:
    where = f"[{host}]" if ":" in host else host
    return f"{u.scheme.value}://{where}:{u.port}"


def gcs_url(text: str) -> str:
    """A ``udpout://HOST:PORT`` URL to stream to, returned with the host resolved to its
    address (a name is looked up once, at start)."""
    return _resolved(*_url(text, (Scheme.UDPOUT,),
                           "a GCS output (e.g. udpout://127.0.0.1:14550)"))


def autopilot_url(text: str) -> str:
    """The companion's ``udpin://HOST:PORT``, ``udpout://HOST:PORT`` or ``tcp://HOST:PORT``,
    returned with the host resolved to its address (the autopilot's replies come from an
    address, never a name), or ``serial:///dev/ttyX:BAUD`` (:mod:`cpf_guidance.wire.endpoints`)."""
    if text.strip().lower().startswith("serial:"):
        try:
            return str(parse_endpoint(text))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return _resolved(*_url(text, (Scheme.UDPIN, Scheme.UDPOUT, Scheme.TCP),
                           "the autopilot link (udpout://HOST:PORT sends to it, "
                           "udpin://HOST:PORT listens, tcp://HOST:PORT connects, "
                           "serial:///dev/ttyX:BAUD opens a serial port)"))
