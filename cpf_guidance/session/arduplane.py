"""``cpf sitl --autopilot arduplane``: real ArduPlane SITL processes in place of the stand-ins.

The project never builds, ships or downloads ArduPilot: it is given the path of an ArduPlane
SITL binary (``--arduplane PATH`` or ``CPF_ARDUPLANE``) built outside it.

1. Processes. For each aircraft, in ``DIR/arduplane_<id>/`` (its working folder: eeprom,
   logs), one ArduPlane started with ``-w`` (eeprom wiped), instance ``-I n`` (distinct per
   aircraft: ArduPilot moves all its own ports by 10·n), ``--sysid <id>`` (the aircraft id is
   the MAVLink system id), ``--home`` at the aircraft's start position (north, east) on the
   ground at the origin's altitude, nose along its start heading, and two MAVLink outputs by
   UDP: SERIAL1 to the companion's autopilot port, SERIAL2 to the session's pilot port
   (SERIAL0 is TCP and does not wait for a client). The parameters are the project's own
   file ``arduplane_<id>/cpf.parm`` (:func:`parameter_text`), after any ``--arduplane-defaults``
   file of the user's. Each instance is started just after a whole second of the wall clock:
   SITL's GPS time is the whole second it started in plus its simulated time, so instances
   started that way agree on UNIX time within a few milliseconds, which is what the
   companions' ``--clock unix`` needs. Then, once its ArduPlane's heartbeat has come, one
   ``cpf companion`` per aircraft (unchanged, ``--clock unix``, ``--autopilot
   udpin://127.0.0.1:<port>``), supervised as in ``cpf sitl``.
2. The pilot (:class:`Pilot`, one per aircraft, on its own link with pymavlink): waits for
   the autopilot's heartbeat, asks for its telemetry streams, arms (retried every
   ``ARM_RETRY_S`` while ArduPlane refuses, typically ~20 s until its EKF uses GPS), sets
   TAKEOFF, and sets GUIDED once the aircraft is within ``GUIDED_BELOW_M`` of its take-off
   altitude (its formation altitude). The companions engage by themselves when they see
   GUIDED. Session time 0 is the GPS time at which the last aircraft entered GUIDED; the
   session runs ``session.duration_s`` of it, applying the mission's ``leave_guided`` faults
   (the pilot sets the fault's mode, then GUIDED again). Then every process is stopped.
3. The run folder, as ``cpf sitl``'s: the aircraft rows are the autopilot's own
   GLOBAL_POSITION_INT (pilot link; local NE by the project's geodesy), ATTITUDE and VFR_HUD
   (its equivalent airspeed made true airspeed with the ISA density at the aircraft's altitude),
   put on the guidance frame grid of session time (linear interpolation), beside each
   companion's status at the same GPS time (the companion stamps it with the autopilot's
   time_boot; SYSTEM_TIME gives each aircraft's offset to GPS time); the companions' events,
   counters and rejects; ``tlogs/pilot_<id>.tlog`` (the pilot link),
   ``companion_autopilot_<id>.tlog`` and ``coord_<id>.tlog``; summary.json and plots.

What this relies on of ArduPlane SITL: docs/FACTS.md, "ArduPlane in GUIDED, as a companion
sees it" (SITL time; what ``cpf sitl --autopilot arduplane`` relies on).

Wall-clock time paces the pilot and the session here (real time, ArduPlane's own plane
model); nothing of it reaches the guidance, which runs on the aircraft's GPS time.
"""

from __future__ import annotations

import enum
import fcntl
import math
import os
import select
import signal
import socket
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cpf_guidance.core.atmosphere import eas2tas_isa
from cpf_guidance.mission.faults import FaultTimeline
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.wire.arduplane import PlaneMode
from cpf_guidance.wire.codec import LinkCodec
from cpf_guidance.wire.lockstep import lockstep_ack
from cpf_guidance.wire.udp import find_free_udp_ports
from cpf_guidance.mission import FaultKind, Mission, airframe_limits, airframe_spec
from cpf_guidance.resources import aircraft_root
from cpf_guidance.results import RunOutcome
from cpf_guidance.session.runfolder import TeamLog, summarize, write_run_folder
from cpf_guidance import records as R
from cpf_guidance.session.sitl import (
    _Child,
    _Interrupted,
    _raise_interrupted,
    _stop_children,
    add_companion_result,
    companion_results,
    companions_entry,
    late_coordination,
    network_totals,
    prepare_session,
    read_companion_result,
)

__all__ = [
    "ArduPlaneOptions",
    "Physics",
    "PilotPhase",
    "arduplane_problems",
    "check_binary",
    "home_of",
    "parameter_text",
    "run_arduplane_session",
]

ARM_RETRY_S = 2.0  # the pilot asks again this often while arming is refused
AIRBORNE_RETRY_S = 0.25  # the same, JSBSim physics: s of ArduPlane's time_boot
GUIDED_BELOW_M = 8.0  # GUIDED once the aircraft is this close below its take-off altitude
PILOT_SYSTEM_ID, PILOT_COMPONENT_ID = 255, 190  # a ground station's ids
JSON_SPEEDUP = 1000  # ArduPlane's pacing against the wall clock: never (the physics paces)
AUTOPILOT_COMPONENT_ID = 1
#: the pilot link's telemetry, message id → rate (Hz)
PILOT_STREAMS_HZ = {33: 20.0,  # GLOBAL_POSITION_INT
                    30: 20.0,  # ATTITUDE
                    74: 10.0,  # VFR_HUD
                    2: 2.0,  # SYSTEM_TIME
                    24: 2.0}  # GPS_RAW_INT
_MODE_NAMES = {m.value: m.name for m in PlaneMode}


class Physics(enum.Enum):
    """Who flies the aircraft's physics under ArduPlane."""

    BUILTIN = "builtin"  # ArduPlane's own plane model, real time
    JSBSIM = "jsbsim"  # ArduPilot's JSON backend served by the project's JSBSim, lockstep


class PilotPhase(enum.Enum):
    BOOTING = "booting"  # no heartbeat yet
    ARMING = "arming"  # asking to arm until ArduPlane accepts
    TAKING_OFF = "taking_off"  # TAKEOFF mode, climbing
    GUIDED = "guided"  # handed to the companion
    FAILED = "failed"


@dataclass(frozen=True)
class ArduPlaneOptions:
    mission: Mission
    out: Path
    binary: Path
    physics: Physics = Physics.JSBSIM
    defaults: Path | None = None  # a parameter file of the user's, read before the project's
    plots: bool = True
    progress: bool = False
    timeout_s: float | None = None  # wall-time limit of the whole session
    host: str = "127.0.0.1"
    boot_timeout_s: float = 120.0  # start to armed
    takeoff_timeout_s: float = 180.0  # armed to GUIDED
    stop_grace_s: float = 5.0


# --------------------------------------------------------------------------- checks
def check_binary(path: str | os.PathLike[str] | None) -> str | None:
    """Why ``path`` cannot be the ArduPlane SITL binary (one line), or None."""
    if path is None or str(path) == "":
        return ("--autopilot arduplane needs the ArduPlane SITL binary: --arduplane PATH or "
                "the environment variable CPF_ARDUPLANE")
    p = Path(path)
    if not p.exists():
        return f"ArduPlane binary {p}: no such file"
    if not p.is_file():
        return f"ArduPlane binary {p}: not a file"
    if not os.access(p, os.X_OK):
        return f"ArduPlane binary {p}: not executable"
    return None


def arduplane_problems(mission: Mission, physics: Physics) -> list[str]:
    """What of the mission (or the physics asked for) this session cannot fly, one line each."""
    out = []
    if physics is Physics.JSBSIM:
        for a in mission.aircraft:
            spec = airframe_spec(mission, a.id)
            if not spec.has_jsbsim:
                out.append(f"{mission.aircraft_field(a.id, 'airframe')}: airframe "
                           f"'{spec.name}' has no JSBSim model (--physics jsbsim)")
            elif airframe_parameter_file(spec.name) is None:
                out.append(f"{mission.aircraft_field(a.id, 'airframe')}: airframe "
                           f"'{spec.name}' ships no ArduPlane parameter file "
                           f"(aircraft/{spec.name}/arduplane.parm; --physics jsbsim)")
    for f in mission.faults:
        if f.kind is not FaultKind.LEAVE_GUIDED:
            out.append(f"faults: {f.kind} is not flown with --autopilot arduplane "
                       f"(only leave_guided)")
    if mission.security.sign_autopilot_link:
        out.append("security.sign_autopilot_link: ArduPlane SITL holds no signing key here")
    return sorted(set(out))


# --------------------------------------------------------------------------- set-up
def airframe_parameter_file(airframe: str) -> Path | None:
    """The ArduPlane parameter file the project ships for ``airframe`` (``--physics
    jsbsim``), None when it ships none."""
    p = aircraft_root() / airframe / "arduplane.parm"
    return p if p.is_file() else None


def home_of(mission: Mission, aid: int,
            physics: Physics = Physics.BUILTIN) -> tuple[float, float, float, float]:
    """ArduPlane's ``--home`` of aircraft ``aid``: (lat deg, lon deg, alt m AMSL, heading
    deg). Builtin physics: its start position on the ground (the origin's altitude), along
    its start heading. JSBSim physics: the mission origin (the physics reports positions
    from it), heading 0."""
    a = mission.aircraft_by_id(aid)
    o = mission.origin
    if physics is Physics.JSBSIM:
        return o.lat_deg, o.lon_deg, o.alt_m, 0.0
    lat, lon, alt = tangent_plane(o.lat_deg, o.lon_deg, o.alt_m).local_to_geodetic(
        a.start.north_m, a.start.east_m, 0.0)
    return lat, lon, alt, a.start.heading_deg % 360.0


def parameter_text(mission: Mission, aid: int, physics: Physics = Physics.BUILTIN) -> str:
    """The project's ArduPlane parameters for aircraft ``aid`` (one ``NAME VALUE`` a line)."""
    a = mission.aircraft_by_id(aid)
    lim = airframe_limits(mission, aid)
    rows = [
        ("SYSID_THISMAV", aid, "MAVLink system id = aircraft id (MAV_SYSID in newer ArduPilot)"),
        ("AIRSPEED_CRUISE", mission.speed.vd_mps, "the mission's desired speed v_d, m/s"),
        # ArduPlane denies a GUIDED_CHANGE_SPEED outside [AIRSPEED_MIN, AIRSPEED_MAX]: the
        # envelope the companion commands within (the aircraft's limits)
        ("AIRSPEED_MIN", lim.airspeed_min_mps, "the aircraft's airspeed envelope, m/s"),
        ("AIRSPEED_MAX", lim.airspeed_max_mps, "the aircraft's airspeed envelope, m/s"),
        ("ROLL_LIMIT_DEG", round(math.degrees(lim.bank_limit_rad), 3),
         "the aircraft's bank limit, deg"),
        ("ARSPD_USE", 1, "fly on the (simulated) airspeed sensor"),
        ("TKOFF_ALT", a.altitude_m, "TAKEOFF climbs to the formation altitude, m above home"),
    ]
    # SITL's simulated IMU is perfect; ArduPlane refuses to arm with never-calibrated
    # accelerometers, so mark them calibrated with offsets of 1 mm/s² and scales of 1.001
    for imu in ("", "2"):
        for ax in "XYZ":
            rows.append((f"INS_ACC{imu}OFFS_{ax}", 0.001, "accelerometer calibrated"))
            rows.append((f"INS_ACC{imu}SCAL_{ax}", 1.001, "accelerometer calibrated"))
    if physics is Physics.JSBSIM:
        # GUIDED altitudes are above home: home is put at the origin by the pilot and
        # must stay there (ArduPlane would move it to where GPS first fixes: in flight)
        rows.append(("HOME_RESET_ALT", -1, "home stays where the pilot sets it"))
        rows.remove(next(r for r in rows if r[0] == "TKOFF_ALT"))
    head = f"# cpf-guidance: ArduPlane parameters of aircraft {aid} ({mission.name})\n"
    return head + "".join(f"{n} {v:g}\t# {why}\n" if isinstance(v, float) else
                          f"{n} {v}\t# {why}\n" for n, v, why in rows)


def _instance_free(n: int) -> bool:
    """True when ArduPilot's own ports of instance ``n`` are free (TCP 5760 + 10 n for
    SERIAL0, UDP 5501 + 10 n for RC input)."""
    checks = ((socket.SOCK_STREAM, 5760 + 10 * n), (socket.SOCK_DGRAM, 5501 + 10 * n))
    for kind, port in checks:
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                return False
    return True


#: the folder of the instance locks, one file per ArduPilot instance number, machine-wide
INSTANCE_LOCKS = Path(tempfile.gettempdir()) / "cpf-arduplane-instances"


@dataclass(frozen=True)
class InstanceLease:
    """ArduPilot instance numbers held by this process: an exclusive ``flock`` on one file
    per number in :data:`INSTANCE_LOCKS`, held until :meth:`release` or the process's end
    (however it ends: the kernel drops the locks), so that two cpf sessions started at the
    same moment on one machine never pick the same instance. Without the locks both saw
    its ports free and the second ArduPlane failed with "bind failed on port 5760"."""

    numbers: tuple[int, ...]
    _fds: tuple[int, ...] = ()

    def release(self) -> None:
        for fd in self._fds:
            try:
                os.close(fd)  # the lock goes with the file's last descriptor
            except OSError:
                pass


def _lock_instance(n: int) -> int | None:
    """A descriptor holding instance ``n``'s lock, None if another process holds it; -1 if
    its lock file cannot be made here (another user's folder: only the port check then)."""
    try:
        fd = os.open(INSTANCE_LOCKS / f"{n}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return -1
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def pick_instances(count: int, limit: int = 60) -> InstanceLease:
    """``count`` ArduPilot instance numbers, each locked for this process
    (:class:`InstanceLease`) and with its ports free now; the caller releases them."""
    numbers: list[int] = []
    fds: list[int] = []
    try:
        INSTANCE_LOCKS.mkdir(mode=0o777, exist_ok=True)
    except OSError:
        pass  # its lock files cannot be made: the port check alone (_lock_instance)
    for n in range(limit):
        if len(numbers) == count:
            break
        fd = _lock_instance(n)
        if fd is None:
            continue  # another cpf process holds it
        if _instance_free(n):
            numbers.append(n)
            if fd >= 0:
                fds.append(fd)
        elif fd >= 0:
            os.close(fd)
    lease = InstanceLease(tuple(numbers), tuple(fds))
    if len(numbers) < count:
        lease.release()
        raise RuntimeError(f"fewer than {count} free ArduPilot instances among 0-{limit - 1}")
    return lease


def sitl_argv(opts: ArduPlaneOptions, aid: int, instance: int, parm: Path,
              companion_port: int, pilot_port: int) -> list[str]:
    """ArduPlane's command line. JSBSim physics: ``--model JSON:HOST`` (servos to UDP
    9002 + 10·instance), as fast as the physics answers (``--speedup``), the airframe's
    parameter file between the user's and the mission's; SERIAL1 to the physics' relay of
    the companion's link (``companion_port`` is then the relay's port)."""
    lat, lon, alt, hdg = home_of(opts.mission, aid, opts.physics)
    defaults = [str(Path(opts.defaults).resolve())] if opts.defaults else []
    model = ["--model", "plane"]
    if opts.physics is Physics.JSBSIM:
        airframe = airframe_parameter_file(airframe_spec(opts.mission, aid).name)
        assert airframe is not None  # arduplane_problems said so
        defaults.append(str(airframe.resolve()))
        model = ["--model", f"JSON:{opts.host}", "--speedup", str(JSON_SPEEDUP)]
    defaults.append(str(parm.resolve()))
    return [str(Path(opts.binary).resolve()), *model, "-w", "-I", str(instance),
            "--sysid", str(aid), "--home", f"{lat:.8f},{lon:.8f},{alt:.2f},{hdg:.1f}",
            "--defaults", ",".join(defaults), "--serial0", "tcp:0",
            "--serial1", f"udpclient:{opts.host}:{companion_port}",
            "--serial2", f"udpclient:{opts.host}:{pilot_port}"]


def _start_after_whole_second(start: float = 0.005) -> None:
    """Sleep until ``start`` s past the next whole second of the wall clock."""
    now = time.time()
    target = math.floor(now) + 1.0 + start
    time.sleep(max(0.0, target - now))


# --------------------------------------------------------------------------- the pilot
@dataclass(frozen=True)
class Track:
    """What the pilot recorded of one aircraft (arrays over its own samples)."""

    gpi: np.ndarray  # (n, 7): time_boot_ms, lat_deg, lon_deg, alt_m AMSL, vn, ve, vd (m/s)
    roll: np.ndarray  # (n, 2): time_boot_ms, roll_rad
    airspeed: np.ndarray  # (n, 2): time_boot_ms of the last GLOBAL_POSITION_INT, TAS m/s
    unix_offset_us: float | None  # GPS UNIX time − time_boot (µs), median of SYSTEM_TIME


class Pilot:
    """The session's pilot of one ArduPlane, on its own MAVLink link (UDP, pymavlink)."""

    def __init__(self, aid: int, port: int, host: str, tlog: Path, takeoff_alt_m: float,
                 origin_alt_m: float, airborne_home: tuple[float, float, float] | None = None
                 ) -> None:
        """``airborne_home``: the aircraft starts in flight (JSBSim physics) and home goes
        to this (lat deg, lon deg, alt m AMSL); its clock is then ArduPlane's time_boot
        (every ArduPlane runs on the physics clock), not GPS time."""
        from pymavlink import mavutil

        self.aid = aid
        self.conn = mavutil.mavlink_connection(f"udpin:{host}:{port}", source_system=PILOT_SYSTEM_ID,
                                               source_component=PILOT_COMPONENT_ID,
                                               dialect="ardupilotmega")
        self.conn.setup_logfile(str(tlog), "wb")
        self.mav = self.conn.mav
        self.phase = PilotPhase.BOOTING
        self.takeoff_amsl_m = origin_alt_m + takeoff_alt_m
        self.mode: int | None = None
        self.armed = False
        self.last_prearm = ""
        self.texts: list[str] = []
        self._next_try = 0.0
        self.phase_since = time.monotonic()
        self.guided_unix_us: int | None = None  # GPS time of the first GUIDED heartbeat
        self.acks: dict[str, int] = {}
        self._gpi: list[tuple] = []
        self._roll: list[tuple] = []
        self._air: list[tuple] = []
        self._offsets: list[float] = []
        self.last_boot_ms = 0
        self.alt_amsl_m = math.nan
        self.unix_us = 0  # the latest SYSTEM_TIME (airborne: the latest time_boot)
        self.airborne_home = airborne_home
        self.retry_s = ARM_RETRY_S if airborne_home is None else AIRBORNE_RETRY_S
        self._guided_asked = False
        self._acked_ms = 0
        self._codec = LinkCodec(PILOT_SYSTEM_ID, PILOT_COMPONENT_ID)

    def fileno(self) -> int:
        return self.conn.port.fileno()

    def ack(self) -> None:
        """Airborne (JSBSim physics, the pilot's link relayed by the physics in lockstep):
        done with the newest GLOBAL_POSITION_INT read, after every command it led to; the
        physics waits for this, so the pilot's commands land at simulated times that depend
        on the telemetry only."""
        if self.airborne_home is None or self.last_boot_ms <= self._acked_ms:
            return
        self._acked_ms = self.last_boot_ms
        self.conn.write(self._codec.encode(lockstep_ack(1000 * self.last_boot_ms, self.aid)))

    def _command(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.mav.command_long_send(self.aid, AUTOPILOT_COMPONENT_ID, command, 0, *p)

    def set_mode(self, mode: PlaneMode) -> None:
        self._command(176, 1.0, float(mode.value))  # MAV_CMD_DO_SET_MODE, custom mode

    def _ask_streams(self) -> None:
        for msg_id, hz in PILOT_STREAMS_HZ.items():
            self._command(511, float(msg_id), 1e6 / hz)  # MAV_CMD_SET_MESSAGE_INTERVAL

    def _enter(self, phase: PilotPhase) -> None:
        self.phase = phase
        self.phase_since = time.monotonic()
        self._next_try = 0.0

    def read(self) -> bool:
        """Take every message waiting on the link (non-blocking); airborne, only up to and
        including the next GLOBAL_POSITION_INT (then True): the pilot decides on each frame
        with what ArduPlane sent up to it, as the physics holds the world until the frame is
        acknowledged (:meth:`ack`)."""
        while (m := self.conn.recv_msg()) is not None:
            if m.get_srcSystem() != self.aid or m.get_srcComponent() != AUTOPILOT_COMPONENT_ID:
                continue  # (the companion's heartbeat is routed to this link too)
            t = m.get_type()
            if t == "HEARTBEAT":
                self.mode = int(m.custom_mode)
                self.armed = bool(m.base_mode & 128)
            elif t == "GLOBAL_POSITION_INT":
                self.last_boot_ms = int(m.time_boot_ms)
                if self.airborne_home is not None:
                    self.unix_us = 1000 * self.last_boot_ms
                self.alt_amsl_m = m.alt / 1000.0
                self._gpi.append((m.time_boot_ms, m.lat * 1e-7, m.lon * 1e-7, m.alt / 1000.0,
                                  m.vx / 100.0, m.vy / 100.0, m.vz / 100.0))
                if self.airborne_home is not None:
                    return True
            elif t == "ATTITUDE":
                self._roll.append((m.time_boot_ms, m.roll))
            elif t == "VFR_HUD":  # equivalent airspeed: to true airspeed (ISA), as the truth
                tas = m.airspeed * (eas2tas_isa(self.alt_amsl_m)
                                    if math.isfinite(self.alt_amsl_m) else math.nan)
                self._air.append((self.last_boot_ms, tas))
            elif t == "SYSTEM_TIME":
                if self.airborne_home is not None:  # the physics clock: time_boot
                    self._offsets.append(0.0)
                elif m.time_unix_usec > 0:
                    self.unix_us = int(m.time_unix_usec)
                    self._offsets.append(float(m.time_unix_usec) - 1000.0 * m.time_boot_ms)
            elif t == "STATUSTEXT":
                text = str(m.text).strip()
                self.texts.append(text)
                if "arm" in text.lower():
                    self.last_prearm = text
            elif t == "COMMAND_ACK":
                key = f"{m.command}:{m.result}"
                self.acks[key] = self.acks.get(key, 0) + 1
        return False

    def step(self, now: float) -> None:
        """Send what the phase needs now (``now``: wall time, s; airborne, ArduPlane's
        time_boot is the pilot's clock instead)."""
        airborne = self.airborne_home is not None
        if airborne:
            now = self.last_boot_ms / 1000.0
        if self.mode == PlaneMode.GUIDED and self.unix_us and (
                self.phase is PilotPhase.TAKING_OFF or
                (airborne and self.phase is PilotPhase.ARMING and self.armed)):
            self.guided_unix_us = self.unix_us
            self._enter(PilotPhase.GUIDED)
            return
        if airborne and self.phase is PilotPhase.ARMING and self.armed \
                and self.mode == PlaneMode.FBWA and not self._guided_asked:
            self._guided_asked = True  # at once: FBWA holds the throttle at the pilot's
            self.set_mode(PlaneMode.GUIDED)
        if now < self._next_try:
            return
        if self.phase is PilotPhase.BOOTING:
            if self.mode is not None:
                self._ask_streams()
                if airborne:  # the physics' gate waits for this (json_physics, "The gate")
                    self.conn.write(self._codec.encode(lockstep_ack(0, self.aid, start=True)))
                self._enter(PilotPhase.ARMING)
        elif self.phase is PilotPhase.ARMING and airborne:
            self._arm_airborne(now)
        elif self.phase is PilotPhase.ARMING:
            if self.armed:
                self.set_mode(PlaneMode.TAKEOFF)
                self._enter(PilotPhase.TAKING_OFF)
                return
            self._next_try = now + ARM_RETRY_S
            self._ask_streams()
            self._command(400, 1.0)  # MAV_CMD_COMPONENT_ARM_DISARM
        elif self.phase is PilotPhase.TAKING_OFF:
            self._next_try = now + 1.0
            if self.alt_amsl_m > self.takeoff_amsl_m - GUIDED_BELOW_M:
                self.set_mode(PlaneMode.GUIDED)
            elif self.mode != PlaneMode.TAKEOFF:
                self.set_mode(PlaneMode.TAKEOFF)

    def _arm_airborne(self, now: float) -> None:
        """In flight from the start (JSBSim physics): home to the origin, FBWA, arm
        (retried while ArduPlane refuses, until its EKF uses GPS), then GUIDED. Once
        ArduPlane is armed the physics hands it the aircraft. Armed in GUIDED, ArduPlane
        would hold its throttle at zero until it had lost 10 m (its take-off throttle
        suppression; measured: a 35 m dive); FBWA lets the pilot's throttle through,
        which clears that."""
        assert self.airborne_home is not None
        self._next_try = now + self.retry_s
        lat, lon, alt = self.airborne_home
        self._command(179, 0.0, 0.0, 0.0, 0.0, lat, lon, alt)  # MAV_CMD_DO_SET_HOME
        if self.armed:
            self.set_mode(PlaneMode.GUIDED)
        elif self.mode != PlaneMode.FBWA:
            self.set_mode(PlaneMode.FBWA)
        else:
            self._command(400, 1.0)  # MAV_CMD_COMPONENT_ARM_DISARM

    def failure(self, now: float, opts: ArduPlaneOptions) -> str | None:
        """Why this aircraft did not get to GUIDED in time, or None."""
        waited = now - self.phase_since
        if self.phase is PilotPhase.BOOTING and waited > opts.boot_timeout_s:
            return f"aircraft {self.aid}: no heartbeat from ArduPlane in {waited:.0f} s"
        if self.phase is PilotPhase.ARMING and waited > opts.boot_timeout_s:
            why = self.last_prearm or "no reason given"
            return f"aircraft {self.aid}: ArduPlane refused to arm for {waited:.0f} s: {why}"
        if self.phase is PilotPhase.TAKING_OFF and waited > opts.takeoff_timeout_s:
            mode = _MODE_NAMES.get(self.mode if self.mode is not None else -1, self.mode)
            return (f"aircraft {self.aid}: not in GUIDED {waited:.0f} s after arming (mode "
                    f"{mode}, altitude {self.alt_amsl_m:.1f} m AMSL, take-off target "
                    f"{self.takeoff_amsl_m:.1f} m)")
        return None

    def track(self) -> Track:
        def arr(rows, width):
            return np.array(rows, dtype=float) if rows else np.zeros((0, width))
        off = float(np.median(self._offsets)) if self._offsets else None
        return Track(arr(self._gpi, 7), arr(self._roll, 2), arr(self._air, 2), off)

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass


# --------------------------------------------------------------------------- the session
class _ArduPlaneChild(_Child):
    """An ArduPlane process: stdout to ``arduplane_<id>/sitl.out``, its tail on exit."""

    def __init__(self, name: str, argv: list[str], logs: Path, workdir: Path) -> None:
        self.stdout_file = workdir / "sitl.out"
        super().__init__(name, argv, logs, cwd=workdir, stdout_path=self.stdout_file)

    def stderr_tail(self, n: int = 4) -> str:
        lines = []
        for p in (self.stdout_file, self.stderr_path):
            try:
                lines += p.read_text(errors="replace").strip().splitlines()
            except OSError:
                pass
        return " | ".join(lines[-n:])


def run_arduplane_session(opts: ArduPlaneOptions) -> dict[str, Any]:
    """Fly the mission on ArduPlane SITL processes and write the run folder; the summary."""
    problem = check_binary(opts.binary)
    if problem:
        raise ValueError(problem)
    problems = arduplane_problems(opts.mission, opts.physics)
    if problems:
        raise ValueError("; ".join(problems))
    out = Path(opts.out)
    mission, session_mission = prepare_session(opts.mission, out, opts.host)
    logs, tlogs = out / "logs", out / "tlogs"
    ids = [a.id for a in mission.aircraft]
    wall0 = time.perf_counter()
    children: list[_Child] = []
    pilots: dict[int, Pilot] = {}
    outcome, reason = RunOutcome.COMPLETED, ""
    t0_unix_us: int | None = None
    end_unix_us: int | None = None
    # SIGINT too, explicitly: a session started with SIGINT ignored (a background job of a
    # script) still stops on Ctrl-C or kill -INT, as cpf simulate does
    old_term = signal.signal(signal.SIGTERM, _raise_interrupted)
    old_int = signal.signal(signal.SIGINT, _raise_interrupted)
    codes: dict[str, int] = {}
    lease = InstanceLease(())
    try:
        try:
            pilot_ports = find_free_udp_ports(len(ids), opts.host)
            lease = pick_instances(len(ids))
            instances = list(lease.numbers)
            py = [sys.executable, "-m", "cpf_guidance"]
            jsbsim = opts.physics is Physics.JSBSIM
            o = mission.origin
            home = (o.lat_deg, o.lon_deg, o.alt_m) if jsbsim else None
            companion_argv = {}
            for a, port in zip(mission.aircraft, pilot_ports, strict=True):
                pilots[a.id] = Pilot(a.id, port, opts.host, tlogs / f"pilot_{a.id}.tlog",
                                     a.altitude_m, mission.origin.alt_m, home)
                companion_argv[a.id] = [
                    *py, "companion", "--mission", str(session_mission), "--aircraft", str(a.id),
                    "--autopilot", f"udpin://{opts.host}:{a.link.autopilot_port}",
                    *(["--clock", "autopilot", "--lockstep"] if jsbsim else ["--clock", "unix"]),
                    "--log-dir", str(logs), "--tlog-dir", str(tlogs),
                    "--report-json", "--exit-with-parent"]
            serial1 = {a.id: a.link.autopilot_port for a in mission.aircraft}
            serial2 = dict(zip(ids, pilot_ports, strict=True))
            if jsbsim:
                physics = start_physics(opts, mission, session_mission, instances, serial2,
                                        logs)
                children.append(physics)
                serial1, serial2 = _wait_physics_ready(physics, opts)
            for a, n in zip(mission.aircraft, instances, strict=True):
                work = out / f"arduplane_{a.id}"
                work.mkdir(exist_ok=True)
                parm = work / "cpf.parm"
                parm.write_text(parameter_text(mission, a.id, opts.physics))
                argv = sitl_argv(opts, a.id, n, parm, serial1[a.id], serial2[a.id])
                if not jsbsim:
                    _start_after_whole_second()
                children.append(_ArduPlaneChild(f"arduplane_{a.id}", argv, logs, work))
            outcome, reason, t0_unix_us, end_unix_us = _fly(opts, mission, children, pilots,
                                                            companion_argv, logs, wall0)
        except (KeyboardInterrupt, _Interrupted):
            outcome, reason = RunOutcome.INTERRUPTED, "interrupted (Ctrl-C or SIGTERM)"
        except _PhysicsFailed as exc:
            outcome, reason = RunOutcome.CHILD_DIED, str(exc)
        finally:
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                codes = _stop_children(children, opts.stop_grace_s)
            finally:
                signal.signal(signal.SIGINT, previous)
                for p in pilots.values():
                    while p.read():  # (airborne: frame by frame)
                        pass
                    p.close()
    finally:
        lease.release()  # the ArduPlanes have exited: their instances are free again
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    if opts.progress:
        sys.stderr.write("\n")
    wall_s = time.perf_counter() - wall0
    return _write_results(out, mission, opts, pilots, outcome, reason, wall_s, codes,
                          t0_unix_us, end_unix_us)


def start_physics(opts: ArduPlaneOptions, mission: Mission, session_mission: Path,
                  instances: list[int], pilot_ports: dict[int, int], logs: Path) -> _Child:
    """The physics process (:mod:`cpf_guidance.session.json_physics`) serving every
    ArduPlane, relaying every companion's link and the pilot's in lockstep."""
    argv = [sys.executable, "-m", "cpf_guidance.session.json_physics", str(session_mission),
            "--log-dir", str(logs), "--host", opts.host, "--exit-with-parent"]
    for a, n in zip(mission.aircraft, instances, strict=True):
        argv += ["--aircraft", f"{a.id}:{n}:{a.link.autopilot_port}:{pilot_ports[a.id]}"]
    return _Child("physics", argv, logs)


def _wait_physics_ready(physics: _Child, opts: ArduPlaneOptions
                        ) -> tuple[dict[int, int], dict[int, int]]:
    """Aircraft id → the physics' relay port for its ArduPlane's SERIAL1 (the companion's
    link), and for its SERIAL2 (the pilot's), once the physics is up."""
    deadline = time.monotonic() + opts.boot_timeout_s
    while "ready" not in physics.last:
        if not physics.running:
            physics.read()
            if "ready" in physics.last:
                break
            raise _PhysicsFailed(f"the physics process exited with code "
                                 f"{physics.proc.returncode}: {physics.stderr_tail()}")
        if time.monotonic() > deadline:
            raise _PhysicsFailed(f"the physics process was not ready in "
                                 f"{opts.boot_timeout_s:g} s")
        select.select([physics], [], [], 0.25)
        physics.read()
    ready = physics.last["ready"]
    return ({int(k): int(v) for k, v in ready["serial1_ports"].items()},
            {int(k): int(v) for k, v in ready["serial2_ports"].items()})


class _PhysicsFailed(RuntimeError):
    """The physics process did not start."""


def _fly(opts: ArduPlaneOptions, mission: Mission, children: list[_Child],
         pilots: dict[int, Pilot], companion_argv: dict[int, list[str]], logs: Path,
         wall0: float) -> tuple[RunOutcome, str, int | None, int | None]:
    """Pilot every aircraft to GUIDED, then fly ``duration_s`` of GPS time; (outcome, reason,
    GPS time of session t = 0, GPS time of the end).

    Each companion is started once its ArduPlane's first heartbeat has reached the pilot:
    as a companion computer next to a running autopilot, its link begins with MAVLink (an
    ArduPlane SITL process writes three 2-byte non-MAVLink datagrams on SERIAL1 within
    0.1 s of its start, which a companion already listening counts as junk)."""
    duration_us = int(round(mission.session.duration_s * 1e6))
    timeline = FaultTimeline(mission)
    # each aircraft's mode changes, applied when its own clock reaches them
    changes = {aid: sorted((t, ch.mode) for t, chs in timeline.mode_changes.items()
                           for ch in chs if ch.aircraft == aid) for aid in pilots}
    t0: int | None = None
    last_line = 0.0
    while True:
        watch = [*pilots.values(), *[c for c in children if c.proc.stdout is not None]]
        ready, _, _ = select.select(watch, [], [], 0.1)
        for r in ready:
            if not isinstance(r, Pilot):
                r.read()
        now = time.monotonic()
        for c in children:
            if not c.running:
                c.read()
                return RunOutcome.CHILD_DIED, (f"{c.name} exited with code "
                                               f"{c.proc.returncode}: {c.stderr_tail()}"), t0, None
            lost = c.last.get("lost") if c.name == "physics" else None
            if lost:
                return (RunOutcome(lost["outcome"]),
                        f"aircraft {lost['aircraft']}: {lost['detail']}", t0, None)
        for aid, p in pilots.items():
            if aid in companion_argv and p.mode is not None:
                children.append(_Child(f"companion_{aid}", companion_argv.pop(aid), logs))
            while True:  # airborne: frame by frame (each GLOBAL_POSITION_INT), see Pilot.read
                framed = p.read()
                p.step(now)
                if t0 is None and all(q.guided_unix_us is not None for q in pilots.values()):
                    t0 = max(q.guided_unix_us for q in pilots.values())
                mine = changes[aid]
                while t0 is not None and mine and mine[0][0] <= p.unix_us - t0:
                    p.set_mode(PlaneMode[mine.pop(0)[1]])
                p.ack()  # (JSBSim physics) after every command of the frame
                if not framed:
                    break
            why = p.failure(now, opts)
            if why:
                return RunOutcome.TIMEOUT, why, t0, None
        team_unix = min(p.unix_us for p in pilots.values())
        if t0 is not None and team_unix - t0 >= duration_us:
            return RunOutcome.COMPLETED, "", t0, t0 + duration_us
        wall = time.perf_counter() - wall0
        if opts.timeout_s is not None and wall > opts.timeout_s:
            return RunOutcome.TIMEOUT, f"session wall-time limit of {opts.timeout_s:g} s", t0, None
        if opts.progress and now - last_line > 0.5:
            last_line = now
            phases = " ".join(f"{a}:{p.phase.value}" for a, p in pilots.items())
            t_s = (team_unix - t0) / 1e6 if t0 is not None else 0.0
            sys.stderr.write(f"\rsitl arduplane: {wall:6.1f} s wall, t = {t_s:6.1f} / "
                             f"{mission.session.duration_s:g} s  {phases}   ")
            sys.stderr.flush()


# --------------------------------------------------------------------------- the run folder
def _interp(t: np.ndarray, x: np.ndarray, at: np.ndarray) -> np.ndarray:
    """x(t) at ``at``, linear; NaN outside the samples."""
    if len(t) < 2:
        return np.full(len(at), math.nan)
    return np.interp(at, t, x, left=math.nan, right=math.nan)


def _status_at(rows: np.ndarray, t_us: np.ndarray, at_us: float, frame_us: float):
    """The companion's status at time ``at_us`` (its rows' times ``t_us``): interpolated
    between two engaged rows at most two frames apart, else the engaged row within a frame
    before; None otherwise (not engaged)."""
    k = int(np.searchsorted(t_us, at_us, side="right")) - 1
    if k < 0 or rows[k, 1] == 0.0:
        return None
    if k + 1 < len(rows) and rows[k + 1, 1] == 1.0 and t_us[k + 1] - t_us[k] <= 2 * frame_us:
        w = (at_us - t_us[k]) / (t_us[k + 1] - t_us[k])
        row = rows[k] + w * (rows[k + 1] - rows[k])
        row[1] = 1.0
        for j, name in enumerate(R.STATUS_COLUMNS):  # flags: the earlier row's
            if name in ("roll_saturated", "airspeed_saturated", "event"):
                row[j] = rows[k, j]
        return R.status_from_row(row)
    if at_us - t_us[k] <= frame_us:
        return R.status_from_row(rows[k])
    return None


def build_team_log(mission: Mission, logs: Path, tracks: dict[int, Track], t0_unix_us: int,
                   end_unix_us: int) -> tuple[TeamLog, dict[str, Any]]:
    """The TeamLog of the session on the guidance frame grid of session time [0, end):
    each aircraft's autopilot telemetry and its companion's status, both moved to GPS time."""
    log = TeamLog(mission)
    missing: dict[str, Any] = {}
    frame_us = float(mission.frame_us)
    grid_us = np.arange(0.0, float(end_unix_us - t0_unix_us), frame_us)
    o = mission.origin
    plane = tangent_plane(o.lat_deg, o.lon_deg, o.alt_m)
    for a in mission.aircraft:
        aid = a.id
        tr = tracks.get(aid)
        if tr is None or tr.unix_offset_us is None or len(tr.gpi) < 2:
            missing[f"telemetry_{aid}"] = "no GPS time or positions from the autopilot"
            continue
        # session time of each sample: time_boot → GPS time → minus t0
        shift_us = tr.unix_offset_us - t0_unix_us
        tg = tr.gpi[:, 0] * 1000.0 + shift_us
        ne = np.array([plane.geodetic_to_local(lat, lon, alt)
                       for lat, lon, alt in tr.gpi[:, 1:4]])
        cols = {"north_m": ne[:, 0], "east_m": ne[:, 1], "alt_m": ne[:, 2]}
        vn, ve = tr.gpi[:, 4], tr.gpi[:, 5]
        at = {k: _interp(tg, v, grid_us) for k, v in cols.items()}
        vn_g, ve_g = _interp(tg, vn, grid_us), _interp(tg, ve, grid_us)
        at["course_rad"] = np.arctan2(ve_g, vn_g)
        at["groundspeed_mps"] = np.hypot(vn_g, ve_g)
        at["airspeed_mps"] = _interp(tr.airspeed[:, 0] * 1000.0 + shift_us, tr.airspeed[:, 1],
                                     grid_us)
        at["roll_rad"] = _interp(tr.roll[:, 0] * 1000.0 + shift_us, tr.roll[:, 1], grid_us)
        try:
            _, srows = R.read_records(logs / f"status_{aid}.rec")
        except (OSError, ValueError) as exc:
            missing[f"status_{aid}"] = f"no status records ({exc.__class__.__name__})"
            srows = np.zeros((0, len(R.STATUS_COLUMNS)))
        st_us = srows[:, 0] + shift_us
        for k, t_us in enumerate(grid_us):
            truth = {c: float(v[k]) for c, v in at.items()}
            if not (math.isfinite(truth["north_m"]) and math.isfinite(truth["east_m"])):
                continue
            status = _status_at(srows, st_us, t_us, frame_us)
            log.add(aid, t_us / 1e6, truth, status,
                    a.altitude_m if status is not None else math.nan)
        res = read_companion_result(logs, aid, missing)
        if res is None:
            continue
        # the companion's times are its autopilot's time_boot: to session time
        add_companion_result(log, aid, res, shift_s=shift_us / 1e6)
    return log, missing


def physics_tracks(mission: Mission, logs: Path) -> dict[int, Track]:
    """The JSBSim physics' truth of each aircraft (``physics_truth_<id>.rec``, one row a
    guidance frame of physics time) as the pilot's :class:`Track` of it would read: on
    ArduPlane's time_boot (physics time plus the physics' measured time_boot offset of that
    aircraft), geodetic by the project's geodesy, true airspeed."""
    res = R.read_json(logs / "physics.json") or {}
    o = mission.origin
    plane = tangent_plane(o.lat_deg, o.lon_deg, o.alt_m)
    out = {}
    for a in mission.aircraft:
        try:
            head, rows = R.read_records(logs / f"physics_truth_{a.id}.rec")
        except (OSError, ValueError):
            continue
        off = ((res.get("aircraft", {}).get(str(a.id)) or {}).get("boot_offset_us")
               or {}).get("median")
        if off is None or not len(rows):
            continue
        c = {k: i for i, k in enumerate(head["columns"])}
        boot_ms = (rows[:, c["t_us"]] + off) / 1000.0
        geo = np.array([plane.local_to_geodetic(n, e, h) for n, e, h in
                        rows[:, [c["north_m"], c["east_m"], c["alt_m"]]]])
        gs, crs = rows[:, c["groundspeed_mps"]], rows[:, c["course_rad"]]
        gpi = np.column_stack([boot_ms, geo, gs * np.cos(crs), gs * np.sin(crs),
                               rows[:, c["vd_mps"]]])
        out[a.id] = Track(gpi, np.column_stack([boot_ms, rows[:, c["roll_rad"]]]),
                          np.column_stack([boot_ms, rows[:, c["airspeed_mps"]]]), 0.0)
    return out


def _truth_figures(mission: Mission, logs: Path, t0_us: int | None, end_us: int | None,
                   outcome: RunOutcome, wall_s: float) -> dict[str, Any] | None:
    """The summary's formation and aircraft figures from the physics truth (JSBSim
    physics), on the same frames as those from the autopilot's GPS."""
    if t0_us is None or end_us is None or end_us <= t0_us:
        return None
    tracks = physics_tracks(mission, logs)
    if not tracks:
        return None
    log, _ = build_team_log(mission, logs, tracks, t0_us, end_us)
    s = summarize(log, model="jsbsim-truth", transport="udp", wall_s=wall_s, outcome=outcome)
    return {"converged": s["converged"], "formation": s["formation"], "aircraft": s["aircraft"]}


def _write_results(out: Path, mission: Mission, opts: ArduPlaneOptions,
                   pilots: dict[int, Pilot], outcome: RunOutcome, reason: str, wall_s: float,
                   codes: dict[str, int], t0_unix_us: int | None,
                   end_unix_us: int | None) -> dict[str, Any]:
    logs = out / "logs"
    tracks = {aid: p.track() for aid, p in pilots.items()}
    if t0_unix_us is not None and end_unix_us is None:  # ended early: up to what was flown
        end_unix_us = min((int(tr.gpi[-1, 0] * 1000 + tr.unix_offset_us) for tr in
                           tracks.values() if tr.unix_offset_us is not None and len(tr.gpi)),
                          default=t0_unix_us)
    if t0_unix_us is not None and end_unix_us is not None and end_unix_us > t0_unix_us:
        log, missing = build_team_log(mission, logs, tracks, t0_unix_us, end_unix_us)
    else:
        log, missing = TeamLog(mission), {"flight": "no aircraft reached GUIDED"}
    companions = companion_results(mission, logs)
    session = {
        "autopilot": "arduplane",
        "physics": opts.physics.value,
        "binary": str(opts.binary),
        "lockstep": opts.physics is Physics.JSBSIM,
        "clock": "time_boot" if opts.physics is Physics.JSBSIM else "gps_unix",
        "t0_unix_us": t0_unix_us,
        "json_physics": R.read_json(logs / "physics.json"),
        "physics_truth": _truth_figures(mission, logs, t0_unix_us, end_unix_us, outcome, wall_s)
        if opts.physics is Physics.JSBSIM else None,
        "unix_offsets_us": {str(aid): tr.unix_offset_us for aid, tr in tracks.items()},
        "exit_codes": codes,
        "ports": {str(a.id): {"autopilot": a.link.autopilot_port,
                              "coordination": a.link.coordination_port}
                  for a in mission.aircraft},
        "pilot": {str(aid): {"phase": p.phase.value, "acks": p.acks,
                             "statustext": p.texts[-20:]} for aid, p in pilots.items()},
        "tlogs": sorted(p.name for p in (out / "tlogs").glob("*.tlog")),
        "missing": missing,
        "companions": companions_entry(companions),
        "late_coordination": late_coordination(companions),
    }
    network = network_totals(companions)
    summary = summarize(log, model=f"arduplane-{opts.physics.value}", transport="udp",
                        wall_s=wall_s, outcome=outcome, reason=reason,
                        extra={"road": "arduplane", "network": network, "session": session})
    drawable = any(log.frames(i) for i in mission.ids)
    write_run_folder(out, log, summary, plots=opts.plots and drawable)
    return summary
