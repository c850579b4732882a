"""A JSBSim aircraft flown by ArduPlane's servo outputs (ArduPilot's JSON SITL backend).

:class:`ServoFlownAircraft` wraps one :class:`~cpf_guidance.vehicles.jsbsim_team.JsbsimVehicle` (the
mission's airframe, trimmed at its start state, in the mission's wind, turbulence and gusts,
seeded from the mission as in ``cpf simulate --model jsbsim``) and has two phases:

1. Held: until the caller releases it (the physics does when ArduPlane's HEARTBEAT says it
   is armed), the project's inner loops hold the trimmed straight and level flight of the
   start state (wings level, start altitude and airspeed), so that ArduPlane's EKF settles
   on consistent sensor data of an aircraft already flying. ArduPlane's outputs are ignored.
2. Released: from the step it is released on, the inner loops are off and ArduPlane's
   aileron, elevator, throttle and rudder outputs are JSBSim's ``fcs/*-cmd-norm`` at every
   step: ArduPlane's attitude controller and TECS fly the aircraft.

Each :meth:`step` advances one physics step of ``dt_us``; :meth:`reply` is the state after
it as ArduPilot's JSON backend reads it: body rates, the specific force at the centre of
gravity (the non-gravitational forces over the mass), position and velocity NED in the
mission's local frame (ArduPilot's ``--home`` is the mission origin), Euler attitude with
the heading in that frame, and the true airspeed (ArduPilot's pitot model makes it the
equivalent airspeed ArduPlane reads).
"""

from __future__ import annotations

from cpf_guidance.vehicles.jsbsim import FT
from cpf_guidance.vehicles.jsbsim_team import JsbsimVehicle
from cpf_guidance.vehicles.ardupilot_json import SensorReply, ServoMap, ServoPacket, Surfaces

__all__ = ["ServoFlownAircraft"]

_FCS = ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm",
        "fcs/rudder-cmd-norm")


class ServoFlownAircraft:
    """One aircraft of the JSON physics (see the module docstring).

    Parameters
    ----------
    vehicle : the JSBSim vehicle (its rate must make ``dt_us`` a whole number of steps).
    dt_us : physics step, µs.
    servo_map : ArduPlane's channels to JSBSim's commands.
    """

    def __init__(self, vehicle: JsbsimVehicle, dt_us: int,
                 servo_map: ServoMap | None = None) -> None:
        self.vehicle = vehicle
        self.dt_us = int(dt_us)
        self.map = servo_map or ServoMap()
        self.released_t_us: int | None = None  # physics time ArduPlane took over
        self.last_surfaces: Surfaces | None = None
        fdm = vehicle.aircraft.fdm
        pm = fdm.get_property_manager()

        def node(path: str):
            n = pm.get_node(path)
            if n is None:
                raise KeyError(f"aircraft {vehicle.aircraft_id}: no JSBSim property '{path}'")
            return n

        self._cmd = [node(p) for p in _FCS]
        self._force = [node(f"forces/fb{ax}-total-lbs") for ax in "xyz"]
        self._mass = node("inertia/mass-slugs")

    @property
    def aircraft_id(self) -> int:
        return self.vehicle.aircraft_id

    @property
    def t_us(self) -> int:
        return self.vehicle.t_us

    @property
    def released(self) -> bool:
        return self.released_t_us is not None

    def release(self) -> None:
        """ArduPlane flies the aircraft from the next step on (the inner loops are off)."""
        if not self.released:
            self.vehicle.aircraft.disengage()
            self.released_t_us = self.vehicle.t_us

    def step(self, packet: ServoPacket | None) -> None:
        """Fly one physics step; released, with the servo outputs of ``packet`` (None: the
        last ones)."""
        if packet is not None:
            if self.released:
                s = self.map.surfaces(packet)
                self.last_surfaces = s
                for n, v in zip(self._cmd, (s.aileron_norm, s.elevator_norm, s.throttle_norm,
                                            s.rudder_norm), strict=True):
                    n.set_double_value(v)
        self.vehicle.advance(self.dt_us)

    def reply(self) -> SensorReply:
        """The state after the last step, as ArduPilot's JSON backend reads it."""
        s = self.vehicle.state
        m = self._mass.get_double_value()
        f = tuple(n.get_double_value() / m * FT for n in self._force)
        return SensorReply(
            timestamp_s=self.vehicle.t_us / 1e6,
            gyro_rad_s=(s.p_rad_s, s.q_rad_s, s.r_rad_s),
            accel_body_mps2=f,  # type: ignore[arg-type]
            position_ned_m=(s.north_m, s.east_m, -s.alt_m),
            attitude_rad=(s.roll_rad, s.pitch_rad, s.yaw_rad),
            velocity_ned_mps=(s.vn_mps, s.ve_mps, s.vd_mps),
            airspeed_tas_mps=s.airspeed_mps)
