"""The mission's MAVLink 2 signing secret and the signing configuration of each link.

One secret per mission, 32 bytes, kept in a key file the mission names
(``security.key_file``; never in the mission file itself). The file holds the secret as 64
hexadecimal digits (one line, what :func:`write_key` writes) or as exactly 32 raw bytes, and
must not be readable by anyone but its owner (``chmod 600``), as ssh asks of a private key.

Signing time stamps (10 µs units since 2015-01-01, :mod:`cpf_guidance.wire.codec`) are
derived from the session clock: ``security.signing_epoch_unix_s`` (the UNIX time at
simulated t = 0) plus the simulated time. ``cpf sitl`` sets the epoch to the wall clock at
the session's start when the mission leaves it ``null`` (and generates a fresh key into the
run folder when no key file is given), so a lockstep session signs the same bytes run after
run given the same key and epoch. Without an epoch (a drop-in companion next to a real
autopilot) the time stamps follow the wall clock, as MAVLink asks.

Caveat: a lockstep session runs faster than real time, so two sessions that reuse one key
can cover overlapping time stamp ranges, and a frame recorded in one could be replayed into
the other. A fresh key per session (the ``cpf sitl`` default) rules that out.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from cpf_guidance.wire.codec import SigningConfig, signing_timestamp_from_unix_us

__all__ = ["KEY_BYTES", "KeyFileError", "read_key", "write_key", "signing_config"]

KEY_BYTES = 32


class KeyFileError(ValueError):
    """A key file that cannot be used (missing, unreadable, too open, wrong contents)."""


def read_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte secret of a key file; :class:`KeyFileError` names what is wrong."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise KeyFileError(f"key file {p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise KeyFileError(f"key file {p}: not a regular file")
    if st.st_mode & 0o077:
        raise KeyFileError(f"key file {p}: readable by others (mode {stat.S_IMODE(st.st_mode):o});"
                           f" run chmod 600 {p}")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"key file {p}: {exc.strerror or exc}") from None
    text = raw.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(raw) == KEY_BYTES:
        return raw
    raise KeyFileError(f"key file {p}: expected 64 hexadecimal digits (or 32 raw bytes), "
                       f"found {len(raw)} bytes")


def write_key(path: str | os.PathLike[str]) -> bytes:
    """A fresh random secret written to ``path`` (mode 0600, replacing any file there)."""
    p = Path(path)
    key = secrets.token_bytes(KEY_BYTES)
    try:
        p.unlink()
    except FileNotFoundError:
        pass
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


def signing_config(key: bytes, epoch_unix_s: int | None, *, lockstep: bool,
                   now_unix_us: int | None = None) -> SigningConfig:
    """The :class:`SigningConfig` of one end of a link.

    ``epoch_unix_s``: the UNIX time of simulated t = 0 (the codec's clock then follows the
    simulated time through ``advance_signing_clock``); None: start at ``now_unix_us`` (the
    wall clock). ``lockstep``: the time stamp follows this process's own clock only, not
    the newest authentic one it has received (MAVLink's rule), so what it signs does not
    depend on when a faster neighbour's datagram happened to arrive.
    """
    if epoch_unix_s is not None:
        start_us = int(epoch_unix_s) * 1_000_000
    elif now_unix_us is not None:
        start_us = now_unix_us
    else:
        raise ValueError("a signing clock needs an epoch or the current time")
    return SigningConfig(key, signing_timestamp_from_unix_us(start_us),
                         adopt_peer_time=not lockstep)
