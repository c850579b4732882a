"""ArduPilot's JSON SITL backend, the physics side: servo packets in, sensor replies out.

No sockets here (the process is :mod:`cpf_guidance.session.json_physics`); what an
ArduPilot SITL started with ``--model JSON:HOST`` exchanges, read from ArduPilot's
libraries/SITL/SIM_JSON.{h,cpp} (Plane 4.6.2) and docs/FACTS.md ("ArduPilot's JSON
backend"):

- Servo packet, ArduPilot → physics, one UDP datagram per physics step, from an ephemeral
  port to UDP 9002 + 10·instance, little endian: uint16 magic (18458: 16 channels; 29569:
  32 channels), uint16 frame_rate (Hz), uint32 frame_count, then uint16 pwm[16] (or [32]),
  µs. 40 (or 72) bytes. :func:`parse_servo_packet` takes exactly that, anything else is a
  :class:`ServoReject`.
- Sensor reply, physics → the packet's source address: one JSON object a datagram, ended
  by a newline. ArduPilot's parser is ``strstr`` on the key names followed by ``atof`` or
  ``sscanf("[%f, %f, %f]")`` two characters after the key, so the object must be compact
  (``"key":value``, no space after the colon). Required: ``timestamp`` (s, physics time;
  ArduPilot's clock advances by its differences), ``imu.gyro`` (body rates, rad/s),
  ``imu.accel_body`` (specific force in body axes, m/s²: (0, 0, −g) at rest, level),
  ``position`` (NED from ``--home``, m), ``velocity`` (NED, m/s) and ``attitude`` (roll,
  pitch, yaw, rad) or ``quaternion``; optional ``airspeed`` (m/s; without it the backend
  assumes no wind) and ``no_time_sync``. ArduPilot's simulated pitot reads that airspeed
  divided by its ISA EAS2TAS at the aircraft's altitude (libraries/AP_HAL_SITL/
  sitl_airspeed.cpp), so the physics sends *true* airspeed and ArduPlane's airspeed sensor
  reads the equivalent airspeed, as a real pitot does.
- ArduPilot waits for each reply (it re-sends the servos after 1 s of silence), so time is
  the physics'.

Servo outputs to JSBSim (:class:`ServoMap`): ArduPlane's SERVOn_FUNCTION 4 (aileron), 19
(elevator), 70 (throttle), 21 (rudder) on channels 1-4, PWM 1000-2000 µs, trim 1500. A
higher aileron PWM rolls right, a higher elevator PWM pitches up and a higher rudder PWM
yaws right (ArduPlane, SERVOn_REVERSED 0); JSBSim's ``fcs/*-cmd-norm`` in [−1, 1] roll
right for positive aileron but pitch *down* for positive elevator and yaw left for positive
rudder (Cm_de < 0, Cn_dr < 0 in cpfuav.xml): so aileron = (pwm − 1500)/500,
elevator = −(pwm − 1500)/500, rudder = −(pwm − 1500)/500, throttle = (pwm − 1000)/1000,
each clipped to its range.
"""

from __future__ import annotations

import enum
import json
import math
import struct
from dataclasses import dataclass

__all__ = [
    "JSON_PORT_BASE",
    "SERVO_MAGIC_16",
    "SERVO_MAGIC_32",
    "SensorReply",
    "ServoMap",
    "ServoPacket",
    "ServoReject",
    "Surfaces",
    "json_port",
    "parse_servo_packet",
    "sensor_json",
]

JSON_PORT_BASE = 9002  # ArduPilot's JSON servo output port of instance 0
SERVO_MAGIC_16 = 18458
SERVO_MAGIC_32 = 29569
_HEAD = struct.Struct("<HHI")
_CHANNELS = {SERVO_MAGIC_16: 16, SERVO_MAGIC_32: 32}


def json_port(instance: int) -> int:
    """UDP port an ArduPilot SITL of instance ``instance`` (``-I n``) sends its servos to."""
    return JSON_PORT_BASE + 10 * instance


class ServoReject(enum.Enum):
    """Why a datagram on the servo port is not a servo packet (counted and ignored)."""

    SHORT = "short"  # fewer bytes than the header says
    BAD_MAGIC = "bad_magic"  # neither 16- nor 32-channel magic
    LENGTH = "length"  # longer than the packet its magic names


@dataclass(frozen=True, slots=True)
class ServoPacket:
    """One servo packet: ``frame_rate_hz`` ArduPilot's physics rate, ``frame_count`` its
    frame counter, ``pwm_us`` every channel's PWM, µs (channel 1 first)."""

    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]


def parse_servo_packet(data: bytes | bytearray | memoryview) -> ServoPacket | ServoReject:
    """The servo packet ``data`` holds, or why it holds none (never raises)."""
    data = bytes(data)
    if len(data) < _HEAD.size:
        return ServoReject.SHORT
    magic, rate, count = _HEAD.unpack_from(data)
    n = _CHANNELS.get(magic)
    if n is None:
        return ServoReject.BAD_MAGIC
    size = _HEAD.size + 2 * n
    if len(data) < size:
        return ServoReject.SHORT
    if len(data) > size:
        return ServoReject.LENGTH
    return ServoPacket(rate, count, struct.unpack_from(f"<{n}H", data, _HEAD.size))


@dataclass(frozen=True, slots=True)
class Surfaces:
    """JSBSim's commands: ``aileron_norm``, ``elevator_norm`` (positive nose down),
    ``rudder_norm`` in [−1, 1] and ``throttle_norm`` in [0, 1]."""

    aileron_norm: float
    elevator_norm: float
    throttle_norm: float
    rudder_norm: float


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass(frozen=True, slots=True)
class ServoMap:
    """Which channel drives which JSBSim command, and how (module docstring).

    Channels are 0-based indices into :attr:`ServoPacket.pwm_us`; ``*_sign`` is +1 where a
    higher PWM means a positive JSBSim command."""

    aileron: int = 0
    elevator: int = 1
    throttle: int = 2
    rudder: int = 3
    aileron_sign: float = 1.0
    elevator_sign: float = -1.0
    rudder_sign: float = -1.0
    trim_pwm_us: float = 1500.0
    half_range_pwm_us: float = 500.0
    throttle_min_pwm_us: float = 1000.0
    throttle_max_pwm_us: float = 2000.0

    def _surface(self, pwm: int, sign: float) -> float:
        if pwm == 0:  # channel not output (ArduPilot sends 0): centred
            return 0.0
        return _clip(sign * (pwm - self.trim_pwm_us) / self.half_range_pwm_us, -1.0, 1.0)

    def surfaces(self, packet: ServoPacket) -> Surfaces:
        """The JSBSim commands of a packet's PWMs."""
        p = packet.pwm_us
        span = self.throttle_max_pwm_us - self.throttle_min_pwm_us
        thr = _clip((p[self.throttle] - self.throttle_min_pwm_us) / span, 0.0, 1.0)
        return Surfaces(self._surface(p[self.aileron], self.aileron_sign),
                        self._surface(p[self.elevator], self.elevator_sign), thr,
                        self._surface(p[self.rudder], self.rudder_sign))


@dataclass(frozen=True, slots=True)
class SensorReply:
    """What the physics tells ArduPilot after a step (SI, radians; NED from ArduPilot's
    home; body axes forward-right-down).

    Attributes
    ----------
    timestamp_s : physics time, s.
    gyro_rad_s : body angular rates (p, q, r), rad/s.
    accel_body_mps2 : specific force in body axes, m/s² (what an accelerometer reads).
    position_ned_m : position north, east, down from home, m.
    attitude_rad : roll, pitch, yaw (heading from North), rad.
    velocity_ned_mps : ground velocity north, east, down, m/s.
    airspeed_tas_mps : true airspeed, m/s (see the module docstring).
    """

    timestamp_s: float
    gyro_rad_s: tuple[float, float, float]
    accel_body_mps2: tuple[float, float, float]
    position_ned_m: tuple[float, float, float]
    attitude_rad: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    airspeed_tas_mps: float

    def finite(self) -> bool:
        vals = (self.timestamp_s, *self.gyro_rad_s, *self.accel_body_mps2,
                *self.position_ned_m, *self.attitude_rad, *self.velocity_ned_mps,
                self.airspeed_tas_mps)
        return all(math.isfinite(v) for v in vals)


def sensor_json(reply: SensorReply) -> bytes:
    """The reply as ArduPilot's JSON backend parses it: one compact object and a newline.

    Raises
    ------
    ValueError
        On a non-finite value (ArduPilot would read garbage; the caller's flight is lost).
    """
    if not reply.finite():
        raise ValueError(f"non-finite sensor reply at t = {reply.timestamp_s} s")
    obj = {
        "timestamp": reply.timestamp_s,
        "imu": {"gyro": list(reply.gyro_rad_s), "accel_body": list(reply.accel_body_mps2)},
        "position": list(reply.position_ned_m),
        "attitude": list(reply.attitude_rad),
        "velocity": list(reply.velocity_ned_mps),
        "airspeed": reply.airspeed_tas_mps,
    }
    return json.dumps(obj, separators=(",", ":")).encode() + b"\n"
