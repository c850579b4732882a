#!/usr/bin/env python3
"""Hostile traffic at every UDP port of a live ``cpf sitl`` session.

Usage::

    cpf sitl MISSION.yaml --out DIR &          # a session
    python tools/fuzz_session.py DIR           # until the session ends
    python tools/fuzz_session.py DIR --rate 800 --seed 3 --report fuzz.json
    python tools/fuzz_session.py DIR --rate 50000 --burst 50   # a flood: 50 at a time

It waits for ``DIR/session_mission.yaml`` and for every companion to be up, reads the ports
of the session from it (each aircraft's autopilot stand-in port and its companion's
coordination port), and sends, from one socket of its own, paced at ``--rate`` datagrams
per second (``--burst N``: N back to back, then a pause to keep the rate), in a seeded
order, datagrams of these kinds to every port in turn:

- ``random``: random bytes (1-300);
- ``oversized``: 60-65 kB datagrams (random bytes, or a MAVLink 2 header claiming a 255-byte
  payload followed by junk), at most ``--oversized-rate`` per second;
- ``truncated``: a valid frame cut short;
- ``bad_crc``: a valid frame with a damaged checksum;
- ``forged_header``: a MAVLink 2 header with random length, flags and message id;
- ``wrong_dialect``: well-formed frames of other dialects: message ids this dialect does not
  have (development, ASLUAV, storm32, ...), ids it has with another layout (matrixpilot's
  150-155, a bad CRC for us), and MAVLink 1 frames;
- ``forged_unsigned``: coordination messages claiming a neighbour's system id, and commands
  claiming the companion's, unsigned;
- ``forged_signed``: the same, signed with a key that is not the mission's;
- ``replayed``: genuine frames read back from the session's own logs (``DIR/tlogs``:
  signed coordination frames, the companions' commands and acks) and sent again, to their
  own destination and to the others;
- ``stranger``: valid unsigned messages from a system that is not in the mission.

It says ``fuzz_session: waiting for a session in DIR`` on stderr once it is loaded, so a
caller can start it first and the session after that line.

It never sends a HEARTBEAT, not even a replayed one (a stand-in answers one from another
system by streaming its telemetry to the sender, as ArduPilot does to a GCS, up to four
such peers: that is an amplification of one datagram into a stream, by design, and not
what this tool tests). It stops when the session's vehicle process has written its result (or after
``--duration`` seconds) and writes what it sent, per port and kind, to ``--report``
(default ``DIR/fuzz.json``).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import random
import socket
import struct
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cpf_guidance.core.types import CoordUpdate  # noqa: E402
from cpf_guidance.wire import cpfmav  # noqa: E402
from cpf_guidance.wire.codec import (  # noqa: E402
    LinkCodec, SigningConfig, frame_size, set_attitude_target_roll, set_mode,
)
from cpf_guidance.wire.lockstep import lockstep_ack  # noqa: E402
from cpf_guidance.mission import load_mission, mission_graph  # noqa: E402

KINDS = ("random", "oversized", "truncated", "bad_crc", "forged_header", "wrong_dialect",
         "forged_unsigned", "forged_signed", "replayed", "stranger")


def _frame_v2(msgid: int, payload: bytes, crc_extra: int, sysid: int, compid: int,
              seq: int = 0) -> bytes:
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sysid, compid,
                      msgid & 0xFFFF, msgid >> 16)
    crc = cpfmav.x25crc(hdr[1:] + payload)
    crc.accumulate(struct.pack("B", crc_extra))
    return hdr + payload + struct.pack("<H", crc.crc)


def _frame_v1(msgid: int, payload: bytes, crc_extra: int, sysid: int, compid: int) -> bytes:
    hdr = struct.pack("<BBBBBB", 0xFE, len(payload), 0, sysid, compid, msgid)
    crc = cpfmav.x25crc(hdr[1:] + payload)
    crc.accumulate(struct.pack("B", crc_extra))
    return hdr + payload + struct.pack("<H", crc.crc)


@functools.cache
def _other_dialects() -> list[tuple[int, int, int]]:
    """(message id, crc_extra, payload size) of other dialects' messages we cannot read
    (importing the dialects takes a while: loaded once, before the session is up)."""
    ours = cpfmav.mavlink_map
    out = []
    for name in ("development", "ASLUAV", "storm32", "ualberta", "matrixpilot"):
        try:
            d = importlib.import_module(f"pymavlink.dialects.v20.{name}")
        except ImportError:
            continue
        for mid, cls in d.mavlink_map.items():
            if mid not in ours or ours[mid].crc_extra != cls.crc_extra:
                out.append((mid, cls.crc_extra, cls.unpacker.size))
    return out


def _read_tlog_frames(path: Path) -> list[bytes]:
    """The raw frames of a (possibly still growing) tlog; a partial last record is left."""
    try:
        data = path.read_bytes()
    except OSError:
        return []
    out, i = [], 0
    while i + 8 + 3 <= len(data):
        j = i + 8
        size = frame_size(data, j)
        if size is None or j + size > len(data):
            break
        out.append(data[j:j + size])
        i = j + size
    return out


class Fuzzer:
    def __init__(self, run: Path, seed: int = 0) -> None:
        self.run = run
        self.rng = random.Random(seed)
        m = load_mission(run / "session_mission.yaml")
        self.mission = m
        graph = mission_graph(m)
        self.targets: list[tuple[str, int, int]] = []  # (role, aircraft, port)
        for a in m.aircraft:
            self.targets.append(("autopilot", a.id, a.link.autopilot_port))
            self.targets.append(("coordination", a.id, a.link.coordination_port))
        self.neighbours = {a.id: graph.neighbours(a.id) for a in m.aircraft}
        self.host = m.aircraft[0].link.coordination_host
        wrong_key = bytes(self.rng.randrange(256) for _ in range(32))
        ts0 = 0 if m.security.signing_epoch_unix_s is None else \
            (m.security.signing_epoch_unix_s * 1_000_000 - 1_420_070_400_000_000) // 10
        self.forged_signed = {
            (sysid, compid): LinkCodec(sysid, compid, SigningConfig(wrong_key, ts0 + 10_000_000))
            for sysid in m.ids for compid in (191,)}
        self.plain = {sysid: LinkCodec(sysid, 191) for sysid in m.ids}
        self.stranger = LinkCodec(77, 1)
        self.dialects = _other_dialects()
        self.sent: Counter = Counter()  # (role, aircraft, kind) → datagrams
        self.times: list[float] = []  # when each datagram left
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self._replay: dict[str, list[bytes]] = {}
        self._replay_loaded = 0.0

    # ------------------------------------------------------------------ payloads
    def _coord(self, sysid: int, dest: int) -> CoordUpdate:
        r = self.rng
        return CoordUpdate(sysid, r.uniform(0, 100), r.uniform(-1e3, 1e3), r.uniform(-3, 3),
                           r.uniform(-50, 50), r.randrange(1, 10_000))

    def _valid_frame(self, role: str, aid: int) -> bytes:
        """A frame the port would take if it came from the right place, unsigned."""
        if role == "coordination":
            src = self.rng.choice(self.neighbours[aid] or (aid,))
            return self.plain[src].encode_coord(self._coord(src, aid), aid)
        return self.plain[aid].encode(set_attitude_target_roll(0.5, 0, aid))

    def _replayed(self, role: str) -> bytes | None:
        """A genuine frame a companion sent (read back from the session's logs): at a
        coordination port a signed coordination frame, at a stand-in's port a command."""
        now = time.monotonic()
        if now - self._replay_loaded > 0.5:  # the logs grow: read them again now and then
            self._replay_loaded = now
            coord, commands = [], []
            for t in sorted((self.run / "tlogs").glob("*.tlog")):
                for f in _read_tlog_frames(t):
                    if f[0] != 0xFD or f[6] != 191:
                        continue  # only what companions sent
                    msgid = f[7] | (f[8] << 8) | (f[9] << 16)
                    if msgid == cpfmav.MAVLINK_MSG_ID_HEARTBEAT:
                        continue  # see the module: a heartbeat is a GCS's hello
                    (coord if 24000 <= msgid <= 24002 else commands).append(f)
            self._replay = {"coordination": coord or commands, "autopilot": commands or coord}
        frames = self._replay.get(role) if isinstance(self._replay, dict) else None
        return self.rng.choice(frames) if frames else None

    def datagram(self, kind: str, role: str, aid: int) -> bytes:
        r = self.rng
        if kind == "random":
            return r.randbytes(r.randint(1, 300))
        if kind == "oversized":
            n = r.randint(60_000, 65_507)
            if r.random() < 0.5:
                return r.randbytes(n)
            return bytes([0xFD, 255, 0, 0, 0, aid, 191, 0x90, 0x5D, 0x00]) + r.randbytes(n - 10)
        if kind == "truncated":
            f = self._valid_frame(role, aid)
            return f[:r.randint(1, len(f) - 1)]
        if kind == "bad_crc":
            f = bytearray(self._valid_frame(role, aid))
            f[-1] ^= 1 + r.randrange(255)
            return bytes(f)
        if kind == "forged_header":
            length, flags = r.randrange(256), r.randrange(256)
            msgid = r.choice([r.randrange(1 << 24), 24000, 24010, 82, 76])
            hdr = bytes([0xFD, length, flags, 0, r.randrange(256), aid, 191,
                         msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
            return hdr + r.randbytes(r.randint(0, 300))
        if kind == "wrong_dialect":
            if r.random() < 0.25:  # MAVLink 1: a SET_MODE in the old framing
                cls = cpfmav.mavlink_map[cpfmav.MAVLINK_MSG_ID_SET_MODE]
                payload = struct.pack("<IBB", 11, aid, 1)
                return _frame_v1(cls.id, payload, cls.crc_extra, aid, 191)
            mid, extra, size = r.choice(self.dialects)
            return _frame_v2(mid, r.randbytes(size), extra, aid, 191)
        if kind in ("forged_unsigned", "forged_signed"):
            codec_for = (lambda s: self.plain[s]) if kind == "forged_unsigned" else (
                lambda s: self.forged_signed[(s, 191)])
            if role == "coordination":
                src = r.choice(self.neighbours[aid] or (aid,))
                return codec_for(src).encode_coord(self._coord(src, aid), aid)
            c = codec_for(aid)
            msg = r.choice([set_attitude_target_roll(r.uniform(-1, 1), 0, aid),
                            set_mode(11, aid), lockstep_ack(r.randrange(10**7), aid)])
            return c.encode(msg)
        if kind == "replayed":
            f = self._replayed(role)
            return f if f is not None else self._valid_frame(role, aid)
        if kind == "stranger":
            if role == "coordination":
                return self.stranger.encode_coord(CoordUpdate(77, 1.0, 0.0, 0.0, 0.0, 1), aid)
            return self.stranger.encode(set_mode(11, aid))
        raise ValueError(kind)

    # ------------------------------------------------------------------ loop
    def run_until(self, done, rate_hz: float, oversized_hz: float, duration_s: float | None,
                  burst: int = 1) -> None:
        period = 1.0 / rate_hz
        t0 = time.monotonic()
        next_t = t0
        last_big = -1e9
        k = 0
        left_in_burst = 0
        while not done():
            now = time.monotonic()
            if duration_s is not None and now - t0 > duration_s:
                break
            if left_in_burst == 0:
                if now < next_t:
                    time.sleep(min(next_t - now, 0.01))
                    continue
                left_in_burst = burst
                next_t += period * burst
            left_in_burst -= 1
            role, aid, port = self.targets[k % len(self.targets)]
            k += 1
            kind = self.rng.choice(KINDS)
            if kind == "oversized":
                if now - last_big < 1.0 / oversized_hz:
                    kind = "random"
                else:
                    last_big = now
            data = self.datagram(kind, role, aid)
            try:
                self.sock.sendto(data, (self.host, port))
            except OSError:
                continue
            self.sent[(role, aid, kind)] += 1
            self.times.append(now)
            try:  # anything sent back (none expected) is read and dropped
                while self.sock.recv(65535):
                    pass
            except (BlockingIOError, OSError):
                pass

    def report(self, tail_s: float = 0.5) -> dict:
        """What was sent; ``sent_in_tail``: how many datagrams left in the last ``tail_s``
        before the end (the session may have stopped reading before they arrived)."""
        per_port: dict[str, dict[str, int]] = {}
        for (role, aid, kind), n in sorted(self.sent.items()):
            per_port.setdefault(f"{role}_{aid}", {})[kind] = n
        end = self.times[-1] if self.times else 0.0
        return {"sent": sum(self.sent.values()), "by_kind": _by_kind(self.sent),
                "tail_s": tail_s, "sent_in_tail": sum(1 for t in self.times if t > end - tail_s),
                "by_port": per_port,
                "ports": {f"{r}_{a}": p for r, a, p in self.targets}}


def _by_kind(sent: Counter) -> dict[str, int]:
    out: Counter = Counter()
    for (_, _, kind), n in sent.items():
        out[kind] += n
    return dict(sorted(out.items()))


def wait_for_session(run: Path, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sm = run / "session_mission.yaml"
        if sm.exists():
            try:
                m = load_mission(sm)
            except Exception:  # noqa: BLE001 - still being written
                m = None
            if m is not None and all((run / "logs" / f"status_{a.id}.rec").exists()
                                     for a in m.aircraft):
                return True
        time.sleep(0.02)
    return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="the session's run folder (cpf sitl --out DIR)")
    ap.add_argument("--rate", type=float, default=600.0, help="datagrams per second")
    ap.add_argument("--burst", type=int, default=1, metavar="N",
                    help="datagrams sent back to back at a time (the rate is kept on average)")
    ap.add_argument("--oversized-rate", type=float, default=4.0,
                    help="oversized datagrams per second at most")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, help="stop after this many seconds")
    ap.add_argument("--wait", type=float, default=120.0, help="seconds to wait for a session")
    ap.add_argument("--report", help="where to write what was sent (default DIR/fuzz.json)")
    args = ap.parse_args(argv)
    run = Path(args.run)
    _other_dialects()
    # loaded: whoever started this tool may start the session now (it fuzzes from the
    # moment the companions are up)
    print(f"fuzz_session: waiting for a session in {run}", file=sys.stderr, flush=True)
    if not wait_for_session(run, args.wait):
        print(f"fuzz_session: no running session in {run}", file=sys.stderr)
        return 2
    fz = Fuzzer(run, args.seed)
    done_file = run / "logs" / "vehicle.json"
    if args.burst < 1:
        print("fuzz_session: --burst must be at least 1", file=sys.stderr)
        return 2
    fz.run_until(done_file.exists, args.rate, args.oversized_rate, args.duration, args.burst)
    rep = fz.report()
    out = Path(args.report) if args.report else run / "fuzz.json"
    out.write_text(json.dumps(rep, indent=1))
    print(f"fuzz_session: {rep['sent']} datagrams to {len(fz.targets)} ports: "
          + ", ".join(f"{k} {n}" for k, n in rep["by_kind"].items()), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
