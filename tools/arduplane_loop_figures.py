"""Print ArduPlane's inner-loop figures on a JSBSim airframe (the parameter file's numbers).

What ``cpf sitl --autopilot arduplane --physics jsbsim`` flies: one ArduPlane SITL
(``--arduplane PATH`` or CPF_ARDUPLANE) on ArduPilot's JSON backend, served by the project's
physics process (cpf_guidance/session/json_physics.py) with the airframe's
``aircraft/<name>/arduplane.parm``. This script is the aircraft's only link (through the
physics' relay, in lockstep: it acknowledges every GLOBAL_POSITION_INT, so the commands
land at the simulated times it names). It arms the aircraft in flight, holds it straight
and level (GUIDED, roll forced to 0, altitude and airspeed commanded) for ``--settle-s``,
then flies the manoeuvres of tools/inner_loop_figures.py with ArduPlane's controllers:
bank steps 0 -> +30° and -30° held 30 s (t63, overshoot, altitude and airspeed deviation,
largest sideslip), airspeed steps +4 and -4 m/s (settling into ±0.5 m/s, overshoot,
altitude deviation). Airspeeds are ArduPlane's (equivalent airspeed, what it is
commanded in); the figures are read from the physics truth at every guidance frame (the
JSBSim state, 20 Hz), so t63 is interpolated between two frames.

Usage::

    python tools/arduplane_loop_figures.py [--airframe cpfuav] [--arduplane PATH]
        [--out DIR] [--settle-s 20]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cpf_guidance.core.atmosphere import eas2tas_isa  # noqa: E402
from cpf_guidance.wire import cpfmav  # noqa: E402
from cpf_guidance.wire.codec import (  # noqa: E402
    LinkCodec, guided_change_altitude, guided_change_speed, set_attitude_target_roll,
    set_message_interval, set_mode,
)
from cpf_guidance.wire.lockstep import lockstep_ack  # noqa: E402
from cpf_guidance.wire.udp import find_free_udp_ports  # noqa: E402
from cpf_guidance.mission import load_mission  # noqa: E402
from cpf_guidance.session.arduplane import (  # noqa: E402
    ArduPlaneOptions, Physics, parameter_text, pick_instances, sitl_argv,
)
from cpf_guidance.records import read_json, read_records  # noqa: E402

GUIDED = 15
STEP_DEG = 30.0
HOLD_S = 30.0
BACK_S = 20.0
SPEED_STEP_MPS = 4.0
BAND_MPS = 0.5


def _mission(airframe: str, tmp: Path) -> Path:
    m = yaml.safe_load((ROOT / "mission_configs" / "default.yaml").read_text())
    m["aircraft"] = m["aircraft"][:1]
    m["aircraft"][0]["airframe"] = airframe
    m["coordination"]["topology"]["edges"] = []
    p = tmp / "mission.yaml"
    p.write_text(yaml.safe_dump(m, sort_keys=False))
    return p


def _command_long(command: int, *params: float, target: int = 1):
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    return cpfmav.MAVLink_command_long_message(target, 1, command, 0, *p)


class Schedule:
    """The manoeuvres, in seconds after the settled start: (t_s, roll_deg, speed offset)."""

    def __init__(self, settle_s: float) -> None:
        t = settle_s
        self.rows = [(0.0, 0.0, 0.0)]
        self.bank = []
        for sign in (1.0, -1.0):
            self.rows.append((t, sign * STEP_DEG, 0.0))
            self.bank.append((t, sign * STEP_DEG))
            t += HOLD_S
            self.rows.append((t, 0.0, 0.0))
            t += BACK_S
        self.speed = []
        for dv in (SPEED_STEP_MPS, -SPEED_STEP_MPS):
            self.rows.append((t, 0.0, dv))
            self.speed.append((t, dv))
            t += HOLD_S
            self.rows.append((t, 0.0, 0.0))
            t += BACK_S
        self.end_s = t

    def at(self, t_s: float) -> tuple[float, float]:
        roll, dv = 0.0, 0.0
        for start, r, d in self.rows:
            if t_s >= start:
                roll, dv = r, d
        return roll, dv


def fly(binary: str, airframe: str, out: Path, settle_s: float) -> tuple[Path, int, dict]:
    """Fly the schedule; (truth record, the physics' time_boot offset µs, the summary)."""
    out.mkdir(parents=True, exist_ok=True)
    mpath = _mission(airframe, out)
    mission = load_mission(mpath)
    a = mission.aircraft[0]
    [me_port, pilot_port] = find_free_udp_ports(2)
    [instance] = pick_instances(1).numbers  # locked until this tool exits
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    me = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    me.bind(("127.0.0.1", me_port))
    codec = LinkCodec(255, 190)
    py = sys.executable
    physics = subprocess.Popen(
        [py, "-m", "cpf_guidance.session.json_physics", str(mpath), "--log-dir", str(logs),
         "--aircraft", f"{a.id}:{instance}:{me_port}"], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=open(logs / "physics.stderr", "wb"), text=True)
    ready = physics.stdout.readline()
    serial1 = int(json.loads(ready)["ready"]["serial1_ports"][str(a.id)])
    opts = ArduPlaneOptions(mission, out, Path(binary), Physics.JSBSIM)
    work = out / "arduplane"
    work.mkdir(exist_ok=True)
    parm = work / "cpf.parm"
    parm.write_text(parameter_text(mission, a.id, Physics.JSBSIM))
    ap = subprocess.Popen(sitl_argv(opts, a.id, instance, parm, serial1, pilot_port),
                          cwd=work, stdout=open(work / "sitl.out", "wb"),
                          stderr=subprocess.STDOUT)
    sched = Schedule(settle_s)
    peer = None
    armed, mode = False, None
    t_armed_ms: int | None = None
    next_try_ms = 0
    v0 = mission.speed.vd_mps
    alt = a.altitude_m
    o = mission.origin
    streams_asked = 0.0
    try:
        deadline = time.monotonic() + 900.0
        while time.monotonic() < deadline:
            r, _, _ = select.select([me], [], [], 0.5)
            if not r:
                continue
            data, peer = me.recvfrom(65536)
            gpi = None
            for m in codec.decode_datagram(data).messages:
                mid = m.get_msgId()
                if mid == cpfmav.MAVLINK_MSG_ID_HEARTBEAT and m.get_srcComponent() == 1:
                    armed = bool(m.base_mode & cpfmav.MAV_MODE_FLAG_SAFETY_ARMED)
                    mode = int(m.custom_mode)
                elif mid == cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                    gpi = int(m.time_boot_ms)
            now = time.monotonic()
            if now - streams_asked > 2.0 and gpi is None:
                streams_asked = now
                msgs = [set_message_interval(i, 50_000, a.id, 1) for i in
                        (cpfmav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                         cpfmav.MAVLINK_MSG_ID_ATTITUDE, cpfmav.MAVLINK_MSG_ID_VFR_HUD)]
                msgs.append(lockstep_ack(0, a.id, start=True))  # the physics' gate
                me.sendto(b"".join(codec.encode(x) for x in msgs), peer)
            if gpi is None:
                continue
            msgs = []
            if t_armed_ms is None:
                if armed and mode == GUIDED:
                    t_armed_ms = gpi
                elif gpi >= next_try_ms:
                    next_try_ms = gpi + 1000
                    msgs.append(_command_long(179, 0, 0, 0, 0, o.lat_deg, o.lon_deg, o.alt_m))
                    if not armed:
                        msgs.append(set_mode(5, a.id) if mode != 5 else _command_long(400, 1.0))
                    else:
                        msgs.append(set_mode(GUIDED, a.id))
            if t_armed_ms is not None:
                t_s = (gpi - t_armed_ms) / 1000.0
                if t_s > sched.end_s:
                    break
                roll_deg, dv = sched.at(t_s)
                msgs.append(set_attitude_target_roll(math.radians(roll_deg), gpi, a.id))
                if gpi % 1000 < 50:  # once a second: speed and altitude
                    msgs.append(guided_change_speed(v0 + dv, a.id))
                    msgs.append(guided_change_altitude(alt, a.id))
            msgs.append(lockstep_ack(gpi * 1000, a.id))
            me.sendto(b"".join(codec.encode(x) for x in msgs), peer)
        else:
            raise SystemExit("arduplane_loop_figures: the flight did not finish in 900 s")
    finally:
        ap.terminate()
        ap.wait()
        physics.terminate()
        physics.wait()
        me.close()
    res = read_json(logs / "physics.json") or {}
    off = res["aircraft"][str(a.id)]["boot_offset_us"]["median"]
    assert t_armed_ms is not None
    return logs / f"physics_truth_{a.id}.rec", int(t_armed_ms * 1000 - off), {
        "speed": res.get("speed"), "origin_alt_m": o.alt_m, "alt_m": alt, "v0": v0,
        "sched": sched}


def _t63(t: np.ndarray, x: np.ndarray, step: float) -> float:
    k = np.nonzero(np.sign(step) * x >= 0.632 * abs(step))[0]
    if not len(k):
        return math.inf
    i = int(k[0])
    if i == 0:
        return float(t[0])
    f = (0.632 * step - x[i - 1]) / (x[i] - x[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def figures(truth: Path, t0_us: int, info: dict) -> None:
    head, rows = read_records(truth)
    c = {k: i for i, k in enumerate(head["columns"])}
    t = (rows[:, c["t_us"]] - t0_us) / 1e6
    roll = rows[:, c["roll_rad"]]
    alt = rows[:, c["alt_m"]]
    eas = rows[:, c["airspeed_mps"]] / np.array(
        [eas2tas_isa(info["origin_alt_m"] + h) for h in alt])
    beta = rows[:, c["beta_rad"]]
    sched: Schedule = info["sched"]
    print(f"## ArduPlane on JSBSim cpfuav: {info['v0']:.1f} m/s (EAS commanded), "
          f"{info['alt_m']:.0f} m above the origin, physics 200 Hz, truth at 20 Hz")
    for start, step_deg in sched.bank:
        w = (t >= start) & (t <= start + HOLD_S)
        tt, rr = t[w] - start, roll[w]
        step = math.radians(step_deg)
        peak = float(np.max(np.sign(step) * rr))
        print(f"bank 0 -> {step_deg:+.0f} deg: t63 {_t63(tt, rr, step):.2f} s, overshoot "
              f"{100 * max(0.0, (peak - abs(step)) / abs(step)):.1f} %, altitude dev "
              f"({HOLD_S:.0f} s) {np.max(np.abs(alt[w] - info['alt_m'])):.2f} m, airspeed dev "
              f"{np.max(np.abs(eas[w] - info['v0'])):.2f} m/s, |beta| max "
              f"{math.degrees(np.max(np.abs(beta[w]))):.1f} deg")
    for start, dv in sched.speed:
        w = (t >= start) & (t <= start + HOLD_S)
        tt, vv = t[w] - start, eas[w]
        target = info["v0"] + dv
        out = np.nonzero(np.abs(vv - target) > BAND_MPS)[0]
        settle = float(tt[out[-1] + 1]) if len(out) and out[-1] + 1 < len(tt) else (
            0.0 if not len(out) else math.inf)
        over = float(np.max(np.sign(dv) * (vv - target)))
        print(f"airspeed {dv:+.0f} m/s: settles within {BAND_MPS} m/s in {settle:.2f} s, "
              f"overshoot {max(0.0, over):.2f} m/s, altitude dev "
              f"{np.max(np.abs(alt[w] - info['alt_m'])):.2f} m")
    print(f"(physics {info['speed']:.1f}x real time)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="cpfuav")
    ap.add_argument("--arduplane", default=os.environ.get("CPF_ARDUPLANE"))
    ap.add_argument("--out", type=Path)
    ap.add_argument("--settle-s", type=float, default=20.0)
    args = ap.parse_args(argv)
    if not args.arduplane:
        ap.error("needs --arduplane PATH or CPF_ARDUPLANE")
    out = args.out or Path(tempfile.mkdtemp(prefix="cpf-loops-"))
    truth, t0_us, info = fly(args.arduplane, args.airframe, out, args.settle_s)
    figures(truth, t0_us, info)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
