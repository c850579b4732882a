#!/usr/bin/env python3
"""Encode/decode cost of the hot messages, µs per message, plain vs MAVLink 2 signed.

Columns: ``encode`` is :meth:`LinkCodec.encode` (pack, sequence, signature);
``decode`` is :meth:`LinkCodec.decode_datagram` of a one-frame datagram (our splitter,
pymavlink's frame decode, our signature check); ``pymavlink`` is a bare generated
``MAVLink.parse_buffer`` of the same frame (no signature check) for reference; ``bytes`` is
the frame size. Also: building a telemetry frame with :func:`telemetry.quantize` and a whole
ArduPlaneEndpoint step. Best of ``--repeat`` runs of ``--n`` iterations each::

    python tools/bench_codec.py [--n 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cpf_guidance.core.types import CoordUpdate, seconds  # noqa: E402
from cpf_guidance.wire import cpfmav  # noqa: E402
from cpf_guidance.standin.endpoint import ArduPlaneEndpoint, Home, PlaneParams  # noqa: E402
from cpf_guidance.wire.codec import (  # noqa: E402
    LinkCodec,
    SigningConfig,
    coord_to_mavlink,
    guided_change_speed,
    set_message_interval,
    set_attitude_target_roll,
    telemetry_to_mavlink,
)
from cpf_guidance.wire.telemetry import TelemetryInput, quantize  # noqa: E402

KEY = bytes(range(32))


def sample_state(t_us: int = 123_456_000) -> TelemetryInput:
    return TelemetryInput(
        t_us=t_us,
        lat_deg=47.3977421,
        lon_deg=8.5455941,
        alt_msl_m=588.12,
        rel_alt_m=100.12,
        vn_mps=18.3,
        ve_mps=-7.7,
        vd_mps=0.4,
        roll_rad=0.3,
        pitch_rad=0.05,
        yaw_rad=-0.4,
        p_radps=0.01,
        q_radps=-0.02,
        r_radps=0.2,
        airspeed_mps=21.1,
        throttle_frac=0.6,
        wind_n_mps=-3.0,
        wind_e_mps=1.5,
        wind_d_mps=0.1,
        north_m=1234.5,
        east_m=-88.2,
        down_m=-100.1,
    )


def hot_messages() -> dict[str, cpfmav.MAVLink_message]:
    frame = quantize(sample_state())
    gpi, lpn, att, hud, wind, systime = telemetry_to_mavlink(frame)
    return {
        "GLOBAL_POSITION_INT": gpi,
        "LOCAL_POSITION_NED": lpn,
        "ATTITUDE": att,
        "VFR_HUD": hud,
        "WIND": wind,
        "SYSTEM_TIME": systime,
        "SET_ATTITUDE_TARGET": set_attitude_target_roll(math.radians(20.0), 123456, 1),
        "COMMAND_INT (43000)": guided_change_speed(21.0, 1),
        "CPF_EVENT": coord_to_mavlink(CoordUpdate(3, seconds(123456000), 12.5, 0.25, -1.5, 42)),
        "HEARTBEAT": cpfmav.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3),
    }


def best_us(fn, n: int, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def bench_message(msg, signed: bool, n: int, repeat: int) -> tuple[float, float, float, int]:
    sign = SigningConfig(KEY, 1000) if signed else None
    tx = LinkCodec(3, 191, sign)
    rx = LinkCodec(4, 191, SigningConfig(KEY, 0) if signed else None)
    enc = best_us(lambda: tx.encode(msg), n, repeat)
    frames = [tx.encode(msg) for _ in range(n * repeat)]  # fresh signing stamps: no replays
    it = iter(frames)
    dec = best_us(lambda: rx.decode_datagram(next(it)), n, repeat)
    assert rx.counters.rejected == 0, rx.counters.rejects
    plain = cpfmav.MAVLink(None)
    frame = frames[0]
    ref = best_us(lambda: plain.parse_buffer(frame), n, repeat)
    return enc, dec, ref, len(frame)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="codec cost per message")
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n, rep = args.n, args.repeat
    print(f"python {sys.version.split()[0]}, best of {rep} x {n}; µs per message")
    head = (
        f"{'message':22s} | {'encode':>6s} {'decode':>6s} {'pymav':>6s} {'bytes':>5s} |"
        f" {'encode':>6s} {'decode':>6s} {'bytes':>5s}"
    )
    print(f"{'':22s} | {'plain':^26s} | {'signed':^20s}")
    print(head)
    print("-" * len(head))
    for name, msg in hot_messages().items():
        e, d, r, b = bench_message(msg, False, n, rep)
        es, ds, _, bs = bench_message(msg, True, n, rep)
        print(f"{name:22s} | {e:6.2f} {d:6.2f} {r:6.2f} {b:5d} | {es:6.2f} {ds:6.2f} {bs:5d}")
    state = sample_state()
    q = best_us(lambda: quantize(state), n, rep)
    print(f"\ntelemetry.quantize (6 field sets): {q:.2f} µs")
    params = PlaneParams(
        system_id=1, companion_system_ids=frozenset({191}), home=Home(47.397742, 8.545594, 488.0)
    )
    ep = ArduPlaneEndpoint(params, state)
    companion, autopilot = LinkCodec(191, 191), LinkCodec(1, 1)

    def received(*msgs):
        data = b"".join(companion.encode(m) for m in msgs)
        return list(autopilot.decode_datagram(data).messages)

    # every 50 Hz frame, as a lockstep session asks
    ep.step(
        state.t_us,
        state,
        received(*(set_message_interval(mid, 20_000, 1) for mid in (30, 32, 33, 74))),
    )
    cmd = received(set_attitude_target_roll(0.2, 0, 1))
    t = [state.t_us]

    def one_step():
        t[0] += 20_000
        ep.step(t[0], state, cmd)

    s = best_us(one_step, max(n // 10, 100), rep)
    print(f"ArduPlaneEndpoint.step (1 roll command in, 4 telemetry messages out): {s:.2f} µs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
