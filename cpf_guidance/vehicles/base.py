"""The one contract every simulated vehicle keeps.

A :class:`Vehicle` is one aircraft with inner loops for bank, airspeed and altitude, stepped
by the runner in whole guidance frames. Both roads drive the same object: the direct road
(``cpf simulate`` without autopilot) reads :meth:`Vehicle.estimate` and applies the agent's
command; the autopilot road puts an ArduPlane-like stand-in in front of it
(:mod:`cpf_guidance.standin.aircraft`), which reads :meth:`Vehicle.truth_input` and applies
the demand its endpoint makes. Its clock is integer µs since the start, ``t_us``: 0 at
creation, ``advance(d)`` adds exactly ``d``.

The contract (``tests/sim/test_vehicle_contract.py`` checks it for every entry of
:data:`cpf_guidance.vehicles.teams.VEHICLE_FACTORIES`):

- ``truth()`` has at least :data:`TRUTH_KEYS`, SI units and radians in the mission's local
  frame: position north/east (m), altitude above the origin (m), course over ground (rad),
  ground speed and true airspeed (m/s), roll (rad); the same instant as ``truth_input``.
- ``truth_input(origin)`` is that state as an autopilot's sensors report it before their
  errors (:class:`~cpf_guidance.wire.telemetry.TelemetryInput`, stamped ``t_us``).
- ``estimate()`` is what the guidance sees on the direct road: the truth through the
  mission's estimation noise (:mod:`cpf_guidance.vehicles.estimation`), at ``t_us / 10⁶`` s.
- ``apply(cmd)`` sets the bank, true airspeed and altitude the inner loops hold until the
  next ``apply``; ``advance(duration_us)`` flies them for that long.
- ``outcome()`` is None while the flight is fine, else a :class:`VehicleOutcome`; then
  ``outcome_detail()`` says how it was lost ('' while fine).
- Deterministic: two vehicles made from one mission (its seed) and given the same commands
  report the same numbers, bit for bit.
"""

from __future__ import annotations

import enum
from typing import Protocol, runtime_checkable

from cpf_guidance.core.types import AutopilotCommand, VehicleEstimate
from cpf_guidance.wire.telemetry import TelemetryInput

__all__ = ["Vehicle", "VehicleOutcome", "TRUTH_KEYS", "TrimError"]

#: The truth columns every vehicle reports (a vehicle may add its own after them).
TRUTH_KEYS = ("north_m", "east_m", "alt_m", "course_rad", "groundspeed_mps", "airspeed_mps",
              "roll_rad")


class VehicleOutcome(enum.StrEnum):
    """How a vehicle's flight was lost; each is the value of the run outcome it ends a run
    with (:class:`cpf_guidance.session.runfolder.RunOutcome`)."""

    CRASH = "crash"  # hit the ground
    STALL = "stall"
    LEFT_ENVELOPE = "left_envelope"  # attitude, airspeed or altitude out of the airframe's
    NUMERICAL_FAILURE = "numerical_failure"  # NaN or infinity in the state


@runtime_checkable
class Vehicle(Protocol):
    """A simulated aircraft as both roads drive it (the module docstring states the rules)."""

    aircraft_id: int
    model_name: str
    t_us: int

    def estimate(self) -> VehicleEstimate: ...

    def truth(self) -> dict[str, float]: ...

    def truth_input(self, origin_lat_deg: float, origin_lon_deg: float,
                    origin_alt_m: float) -> TelemetryInput: ...

    def apply(self, cmd: AutopilotCommand) -> None: ...

    def advance(self, duration_us: int) -> None: ...

    def outcome(self) -> VehicleOutcome | None: ...

    def outcome_detail(self) -> str: ...


class TrimError(RuntimeError):
    """The trim into level flight at the start state failed.

    Attributes
    ----------
    airframe : the airframe's name.
    detail : what failed, without the names.
    aircraft_id : the mission's aircraft id, when a team runner knows it (then the message
        starts with "aircraft N").
    """

    def __init__(self, airframe: str, message: str, aircraft_id: int | None = None) -> None:
        who = f"airframe '{airframe}'" if aircraft_id is None else \
            f"aircraft {aircraft_id} (airframe '{airframe}')"
        super().__init__(f"{who}: {message}")
        self.airframe = airframe
        self.detail = message
        self.aircraft_id = aircraft_id

    def for_aircraft(self, aircraft_id: int) -> TrimError:
        """The same failure, naming the mission's aircraft as well."""
        return TrimError(self.airframe, self.detail, aircraft_id)
