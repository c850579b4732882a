"""Frozen value types that cross the guidance core's boundary.

The core's one stateful runner, :class:`cpf_guidance.core.agent.Agent`, takes a
:class:`VehicleEstimate` and a list of coordination messages, and returns an
:class:`AutopilotCommand` and a list of :class:`Outbound` messages. Nothing here knows
how the values travel (in-process, MAVLink over UDP, a log file).

Frames and units (MATH.md): local planar frame x = North, y = East, metres; heading and
course from North, positive clockwise; radians and SI everywhere. Time is seconds on the
autopilot's clock, always derived from integer microseconds with :func:`seconds` so that an
in-process run and a MAVLink run build bit-identical floats from the same stamp.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import operator
from dataclasses import dataclass
from typing import Any, TypeVar

from cpf_guidance.core.frozen import builder

__all__ = [
    "seconds",
    "micros",
    "TEAM_EPOCH_UNIX_US",
    "replaced",
    "VehicleEstimate",
    "course_over_ground_rad",
    "AutopilotCommand",
    "MessageKind",
    "CoordUpdate",
    "StateQuery",
    "StateReply",
    "CoordMessage",
    "inbox_order",
    "Outbound",
]

G_MPS2 = 9.80665

#: 2020-01-01T00:00:00Z in UNIX µs: t = 0 of the ``unix`` time base (companion/clock.py)
#: and of the mission's stand-in GPS clocks. Every companion of a team must use the same
#: epoch: it is a constant of the code, not a setting, for that.
TEAM_EPOCH_UNIX_US = 1_577_836_800_000_000


def seconds(t_us: int) -> float:
    """Seconds from integer microseconds; the one conversion every clock goes through."""
    return t_us / 1_000_000


def micros(t_s: float) -> int:
    """Integer microseconds nearest to ``t_s`` seconds."""
    return int(round(t_s * 1_000_000))


_D = TypeVar("_D")
_REPLACE_PLANS: dict[type, tuple[operator.attrgetter, dict[str, int], Any] | None] = {}


def replaced(obj: _D, **changes: Any) -> _D:
    """``dataclasses.replace(obj, **changes)``, without its walk over the fields' metadata on
    every call (the hot paths replace a field or two of a 10- or 22-field state per aircraft
    and frame): the fields' values read by one ``attrgetter``, the changes put in by index,
    the class called with them in field order (a frozen slotted one through
    :func:`cpf_guidance.core.frozen.builder`, the same object for less). A dataclass with a
    non-``init`` field takes ``dataclasses.replace`` itself."""
    cls = type(obj)
    plan = _REPLACE_PLANS.get(cls, False)
    if plan is False:
        fs = dataclasses.fields(cls)  # type: ignore[arg-type]
        names = tuple(f.name for f in fs)
        plan = _REPLACE_PLANS[cls] = (operator.attrgetter(*names),
                                      {n: i for i, n in enumerate(names)}, _maker(cls)) \
            if len(names) > 1 and all(f.init for f in fs) else None
    if plan is None:
        return dataclasses.replace(obj, **changes)  # type: ignore[type-var]
    get, index, make = plan
    values = list(get(obj))
    for name, value in changes.items():
        values[index[name]] = value
    return make(*values)


def _maker(cls: type) -> Any:
    try:
        return builder(cls)
    except TypeError:  # not frozen and slotted, or checked in __post_init__: the class
        return cls


@dataclass(frozen=True, slots=True)
class VehicleEstimate:
    """What the guidance knows of its own aircraft at one instant (estimates, not truth).

    Attributes
    ----------
    t_s : autopilot time, s.
    north_m, east_m : position in the mission's local frame, m.
    alt_m : altitude above the mission origin, m (positive up).
    vn_mps, ve_mps : ground velocity, north and east, m/s.
    airspeed_mps : true airspeed, m/s (a companion converts the autopilot's EAS).
    roll_rad : bank angle, rad (positive right wing down).
    yaw_rad : heading of the nose, rad from North.
    wind_n_mps, wind_e_mps : estimated wind (velocity of the air mass), m/s.
    eas2tas : true over equivalent airspeed at the aircraft, sqrt(ρ0/ρ) (the airspeed
        envelope is equivalent airspeed, as an autopilot's limits; 1 at sea level).
    """

    t_s: float
    north_m: float
    east_m: float
    alt_m: float
    vn_mps: float
    ve_mps: float
    airspeed_mps: float
    roll_rad: float = 0.0
    yaw_rad: float = 0.0
    wind_n_mps: float = 0.0
    wind_e_mps: float = 0.0
    eas2tas: float = 1.0

    @property
    def groundspeed_mps(self) -> float:
        return math.hypot(self.vn_mps, self.ve_mps)

    @property
    def course_rad(self) -> float:
        """Course over ground, rad from North; the heading when nearly stationary."""
        return course_over_ground_rad(self.vn_mps, self.ve_mps, self.yaw_rad)


def course_over_ground_rad(vn_mps: float, ve_mps: float, yaw_rad: float) -> float:
    """atan2(v_e, v_n), rad from North; ``yaw_rad`` when the ground speed is below 1e-6 m/s
    (a course is undefined at rest)."""
    if math.hypot(vn_mps, ve_mps) < 1e-6:
        return yaw_rad
    return math.atan2(ve_mps, vn_mps)


@dataclass(frozen=True, slots=True)
class AutopilotCommand:
    """What the guidance asks of its autopilot for the coming frame.

    Attributes
    ----------
    roll_rad : commanded bank angle, rad, already within the airframe's bank limit.
    airspeed_mps : commanded airspeed, m/s, already within the airframe's envelope.
    altitude_m : commanded altitude above the mission origin, m.
    """

    roll_rad: float
    airspeed_mps: float
    altitude_m: float


class MessageKind(enum.IntFlag):
    """Why a coordination update was sent (the flags field of the dialect's event message)."""

    EVENT = 1  # the trigger rule fired (or a periodic update)
    REFRESH = 2  # the refresh T_max elapsed without an event
    INITIAL = 4  # the first announcement of an agent's state when it engages
    LEAVING = 8  # the aircraft leaves coordination (out of GUIDED, link lost)
    REJOIN = 16  # the aircraft is back after LEAVING


@dataclass(frozen=True, slots=True)
class CoordUpdate:
    """An agent's announcement of its coordination state at its event.

    A neighbour reconstructs θ_j(t) = theta_m + (v_d + vr_mps)(t − stamp_s) exactly from it
    (the predictive broadcast, MATH.md), and uses ``vr_mps`` in ξ_i = Σ_j (v_r,i − v_r,j).

    Attributes
    ----------
    sender : aircraft id (the MAVLink system id).
    stamp_s : sender's autopilot time of the event, s.
    theta_m : θ = γ − s at the event, metres of the reference path.
    vr_mps : the correction held from the event on, m/s of γ.
    q_m : q_i at the event, m (what the paper's protocol sends).
    seq : event sequence number of the sender, increasing by one per update.
    kind : MessageKind flags.
    """

    sender: int
    stamp_s: float
    theta_m: float
    vr_mps: float
    q_m: float
    seq: int
    kind: MessageKind = MessageKind.EVENT


@dataclass(frozen=True, slots=True)
class StateQuery:
    """The paper's protocol: at its event, ``sender`` asks a neighbour for its θ."""

    sender: int
    stamp_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class StateReply:
    """The answer to a :class:`StateQuery`: the replier's θ and held correction at stamp_s."""

    sender: int
    stamp_s: float
    theta_m: float
    vr_mps: float
    query_seq: int
    seq: int


CoordMessage = CoordUpdate | StateQuery | StateReply


def inbox_order(msg: CoordMessage) -> tuple[float, int]:
    """The order every inbox is taken in: by time stamp, then sender (a non-finite stamp,
    which the guard refuses, sorts as 0 so that the order stays total)."""
    return (msg.stamp_s if math.isfinite(msg.stamp_s) else 0.0, msg.sender)


@dataclass(frozen=True, slots=True)
class Outbound:
    """A coordination message addressed to one neighbour (by aircraft id)."""

    dest: int
    message: CoordMessage
