#!/usr/bin/env python3
"""Where a stand-in's frame goes, stage by stage, against bare JSBSim for the same steps.

The default mission's aircraft (JSBSim cpfuav, its inner loops, the mission's noise), each
behind its stand-in (:func:`cpf_guidance.standin.aircraft.build_standin`) with the stream
rates a companion asks for, flown ``--seconds`` of simulated time frame by frame with a
constant SET_ATTITUDE_TARGET from its companion. Per frame and aircraft it times each call
(no profiler) in CPU time of the benchmark's thread (``time.thread_time``: the time other
processes of a busy machine take from it is not counted):

- ``telemetry``: :meth:`StandIn.telemetry` (truth read, estimation errors, quantize, the
  message objects due);
- ``encode``: those messages to bytes (:meth:`LinkCodec.encode`) and into a tlog
  (:meth:`TlogWriter.write_frames`), as the ``cpf vehicle`` process does;
- ``command``: :meth:`StandIn.command` with the companion's message (endpoint, demand,
  the vehicle's inner-loop commands);
- ``log``: the vehicle's ``truth()`` row into a record file (:class:`RecordWriter`);
- ``advance``: the vehicle's ``advance`` by one frame (JSBSim steps, envelope, state read);
- ``bare``: ``FGFDMExec.run()`` for the same number of steps on a second, identical team
  (the floor), interleaved frame by frame with the first: right after ``advance`` on even
  frames, right before it on odd ones (JSBSim run twice in a row finds its code and data
  in the caches the second time: measured, 1.12x against 1.47x with bare always second).

It prints µs per aircraft-frame for each stage and each stage's ratio to ``bare``, the best
(lowest) of ``--repeats`` runs, each figure on its own (a busy machine only ever adds time).
Ratios are what carry across machines. This is a benchmark: it reads a clock, which no simulation
code does. Usage::

    python tools/bench_standin.py [--seconds 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cpf_guidance.mission import default_mission_path, load_mission  # noqa: E402
from cpf_guidance.records import RecordWriter  # noqa: E402
from cpf_guidance.standin.aircraft import build_standin  # noqa: E402
from cpf_guidance.vehicles.jsbsim_team import make_jsbsim_team  # noqa: E402
from cpf_guidance.wire import cpfmav  # noqa: E402
from cpf_guidance.wire.codec import (  # noqa: E402
    LinkCodec, set_attitude_target_roll, set_message_interval,
)
from cpf_guidance.wire.udp import TlogWriter  # noqa: E402

STAGES = ("telemetry", "encode", "command", "log", "advance", "bare")
_STREAMS = (cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, cpfmav.MAVLINK_MSG_ID_ATTITUDE,
            cpfmav.MAVLINK_MSG_ID_VFR_HUD, cpfmav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            cpfmav.MAVLINK_MSG_ID_WIND)


def _wire(msg, up: LinkCodec, down: LinkCodec):
    """A companion's message as the stand-in receives it: through bytes."""
    return list(down.decode_datagram(up.encode(msg)).messages)


def run_once(seconds: float, tmp: Path) -> dict[str, float]:
    """µs per aircraft-frame of each stage, for one run of ``seconds``."""
    mission = load_mission(default_mission_path())
    team = make_jsbsim_team(mission)
    floor = make_jsbsim_team(mission)
    frame_us = mission.frame_us
    steps = round(mission.model.jsbsim.rate_hz * frame_us / 1_000_000)
    period_us = int(round(1_000_000 / mission.guidance.rate_hz))
    hosts = []
    for aid, vehicle in team.items():
        standin = build_standin(mission, aid, vehicle)
        up, down = LinkCodec(aid, 191), LinkCodec(aid, 1)
        start = [set_message_interval(m, period_us, aid) for m in _STREAMS]
        standin.command(0, [m for s in start for m in _wire(s, up, down)])
        tlog = TlogWriter(tmp / f"autopilot_{aid}.tlog")
        rec = RecordWriter(tmp / f"truth_{aid}.rec", ["t_us", *vehicle.truth()])
        hosts.append((standin, down, tlog, rec, up, floor[aid].aircraft.fdm.run))
    acc = dict.fromkeys(STAGES, 0.0)
    n_frames = int(round(seconds * 1_000_000 / frame_us))
    clock = time.thread_time
    for k in range(n_frames):
        t_us = k * frame_us
        for standin, codec, tlog, rec, up, bare in hosts:
            cmd = _wire(set_attitude_target_roll(0.1, t_us // 1000, standin.aircraft_id),
                        up, codec)
            t0 = clock()
            tel = standin.telemetry(t_us)
            t1 = clock()
            tlog.write_frames(t_us, [codec.encode(m) for m in tel])
            t2 = clock()
            standin.command(t_us, cmd)
            t3 = clock()
            truth = standin.vehicle.truth()
            rec.write([float(t_us), *truth.values()])
            t4 = clock()
            if k % 2:  # bare first on odd frames: the second of the two runs warm
                for _ in range(steps):
                    bare()
                t5 = clock()
                standin.advance(frame_us)
                t6 = clock()
                t5, t6 = t4 + (t6 - t5), t4 + (t6 - t4)  # (advance, then bare)
            else:
                standin.advance(frame_us)
                t5 = clock()
                for _ in range(steps):
                    bare()
                t6 = clock()
            acc["telemetry"] += t1 - t0
            acc["encode"] += t2 - t1
            acc["command"] += t3 - t2
            acc["log"] += t4 - t3
            acc["advance"] += t5 - t4
            acc["bare"] += t6 - t5
            if standin.vehicle.outcome() is not None:
                raise RuntimeError(f"aircraft {standin.aircraft_id}: "
                                   f"{standin.vehicle.outcome_detail()}")
    for _, _, tlog, rec, *_ in hosts:
        tlog.close()
        rec.close()
    n = n_frames * len(hosts)
    return {s: 1e6 * v / n for s, v in acc.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    runs = []
    with tempfile.TemporaryDirectory(prefix="cpf-bench-standin-") as tmp:
        for _ in range(args.repeats):
            runs.append(run_once(args.seconds, Path(tmp)))
    med = {s: min(r[s] for r in runs) for s in STAGES}
    ratios = {s: min(r[s] / r["bare"] for r in runs) for s in STAGES}
    print(f"default mission, {args.seconds:g} s simulated, best of {args.repeats}: "
          "µs per aircraft-frame, and as a multiple of bare JSBSim for the same steps")
    for s in STAGES:
        print(f"  {s:<10} {med[s]:8.1f} µs  {ratios[s]:6.2f}x bare")
    own = sum(ratios[s] for s in STAGES if s != "bare")
    print(f"  {'stand-in':<10} {sum(med[s] for s in STAGES if s != 'bare'):8.1f} µs  "
          f"{own:6.2f}x bare (every stage but bare)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
