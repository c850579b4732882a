"""One JSBSim aircraft flying with the project's inner loops, started in trimmed flight.

:class:`JsbsimAircraft` wraps one ``jsbsim.FGFDMExec``: it loads the airframe's model with
``aircraft/systems/cpf_inner_loops.xml`` included (the JSBSim package's own models, such as
c172p, get that include in a patched copy written to a temporary folder for the load only),
trims it in level flight at the start state, engages the loops bumplessly, and then takes
bank/altitude/airspeed commands, steps, and reports an :class:`AircraftState`.

Frames and units: the mission's local frame of :mod:`cpf_guidance.core.geodesy` (x North,
y East, altitude above the mission origin, metres; heading from North, clockwise), SI and
radians. JSBSim's feet and degrees stay inside this module. Horizontal velocities and
winds are expressed in the origin's tangent-plane axes (so d(north_m)/dt = vn_mps), the
vertical ones along the local vertical (vd_mps = -d(alt_m)/dt).

No wall clock, no global state: time is JSBSim's simulation time, randomness comes from
the ``seed`` argument (JSBSim's ``simulation/randomseed`` and ``atmosphere/randomseed``).
The hot path (``step``, ``state``, ``set_commands``) uses cached property nodes.
"""

from __future__ import annotations

import enum
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import jsbsim
import numpy as np

from cpf_guidance.core.frozen import builder
from cpf_guidance.core.types import course_over_ground_rad
from cpf_guidance.resources import aircraft_root
from cpf_guidance.mission.airframes import AirframeSpec, InnerLoopGains, ModelSource
from cpf_guidance.vehicles.base import TrimError
from cpf_guidance.core.geodesy import GeodeticOrigin, LocalTangentPlane, StartState

__all__ = [
    "INNER_LOOPS_SYSTEM",
    "TrimError",
    "ModelLoadError",
    "FlightOutcome",
    "EnvelopeViolation",
    "TurbulenceKind",
    "TURBULENCE_SEVERITY",
    "AircraftState",
    "JsbsimAircraft",
    "inner_loop_properties",
    "jsbsim_seeds",
]

INNER_LOOPS_SYSTEM = "cpf_inner_loops"  # aircraft/systems/cpf_inner_loops.xml

FT = 0.3048  # m per ft
_TRIM_THROTTLE_GUESS = 0.5


class ModelLoadError(RuntimeError):
    """JSBSim could not load an airframe's model (``load_model`` returned False)."""


class FlightOutcome(enum.Enum):
    """How a 6-DOF flight ended (the value is what a summary shows)."""

    COMPLETED = "completed"  # no violation: the run reached its end
    CRASHED = "crashed"  # at or below the ground
    STALLED = "stalled"  # below stall speed or beyond stall alpha for too long
    LEFT_ENVELOPE = "left_envelope"  # extreme attitude or overspeed
    NON_FINITE = "non_finite"  # NaN or infinity in the state


@dataclass(frozen=True, slots=True)
class EnvelopeViolation:
    """Why :meth:`JsbsimAircraft.check_envelope` declared the flight lost.

    Attributes
    ----------
    outcome : the :class:`FlightOutcome` (never COMPLETED).
    t_s : simulation time of the check, s.
    detail : a human-readable sentence with the values that broke the envelope.
    """

    outcome: FlightOutcome
    t_s: float
    detail: str


class TurbulenceKind(enum.Enum):
    """JSBSim turbulence models (``atmosphere/turb-type``)."""

    NONE = 0
    MILSPEC = 3  # Dryden spectrum, MIL-F-8785C
    TUSTIN = 4  # Dryden spectrum, Tustin discretisation (what ArduPilot's SITL uses)


#: MIL-F-8785C probability-of-exceedance index for named intensities (JSBSim's table) and
#: the matching wind speed at 20 ft, m/s.
TURBULENCE_SEVERITY: dict[str, tuple[int, float]] = {
    "light": (3, 25 * FT),
    "moderate": (4, 50 * FT),
    "severe": (6, 75 * FT),
}


@dataclass(frozen=True, slots=True)
class AircraftState:
    """Truth state of a JSBSim aircraft at one instant (SI, radians, mission frame).

    Attributes
    ----------
    t_s : simulation time since the trimmed start, s.
    lat_deg, lon_deg : geodetic latitude and longitude, degrees.
    alt_m : height above the mission origin, m.
    north_m, east_m : position in the mission's local frame, m.
    vn_mps, ve_mps, vd_mps : ground velocity, m/s (north/east in the origin's axes, down
        along the local vertical).
    airspeed_mps : true airspeed, m/s.
    roll_rad, pitch_rad : Euler bank and pitch angles, rad.
    yaw_rad : heading in the mission frame, rad from North, in (-pi, pi].
    p_rad_s, q_rad_s, r_rad_s : body angular rates, rad/s.
    throttle_norm : throttle position, [0, 1].
    aileron_norm, elevator_norm, rudder_norm : surface positions, normalized as the
        airframe's FCS defines them ([-1, 1]; positive elevator is nose down).
    alpha_rad, beta_rad : angle of attack and sideslip, rad.
    wind_n_mps, wind_e_mps, wind_d_mps : total wind at the aircraft (steady + gust +
        turbulence; velocity of the air mass), m/s, same axes as the velocity.
    """

    t_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    north_m: float
    east_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    airspeed_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    throttle_norm: float
    aileron_norm: float
    elevator_norm: float
    rudder_norm: float
    alpha_rad: float
    beta_rad: float
    wind_n_mps: float
    wind_e_mps: float
    wind_d_mps: float

    @property
    def groundspeed_mps(self) -> float:
        """Horizontal ground speed, m/s."""
        return math.hypot(self.vn_mps, self.ve_mps)

    @property
    def course_rad(self) -> float:
        """Course over ground, rad from North; the heading when nearly stationary."""
        return course_over_ground_rad(self.vn_mps, self.ve_mps, self.yaw_rad)


_new_state = builder(AircraftState)  # AircraftState(...) without the frozen __init__'s cost


# Inner-loop gains -> JSBSim properties of cpf_inner_loops.xml
_GAIN_PROPERTY: dict[str, str] = {
    "roll_kp": "ap/gains/roll-kp",
    "roll_rate_kp": "ap/gains/roll-rate-kp",
    "roll_rate_ki": "ap/gains/roll-rate-ki",
    "roll_rate_kd": "ap/gains/roll-rate-kd",
    "roll_rate_max_rad_s": "ap/limits/roll-rate-max-rad_s",
    "alt_kp": "ap/gains/alt-kp",
    "climb_kp": "ap/gains/climb-kp",
    "climb_ki": "ap/gains/climb-ki",
    "pitch_kp": "ap/gains/pitch-kp",
    "pitch_rate_kp": "ap/gains/pitch-rate-kp",
    "pitch_rate_ki": "ap/gains/pitch-rate-ki",
    "pitch_rate_max_rad_s": "ap/limits/pitch-rate-max-rad_s",
    "pitch_min_rad": "ap/limits/pitch-min-rad",
    "pitch_max_rad": "ap/limits/pitch-max-rad",
    "elevator_bank_ff": "ap/gains/elevator-bank-ff",
    "speed_kp": "ap/gains/speed-kp",
    "speed_ki": "ap/gains/speed-ki",
    "throttle_climb_ff": "ap/gains/throttle-climb-ff",
    "throttle_min": "ap/limits/throttle-min",
    "throttle_max": "ap/limits/throttle-max",
    "yaw_rate_kr": "ap/gains/yaw-rate-kr",
    "yaw_washout_tau_s": "ap/gains/yaw-washout-rad_s",  # written as 1/tau
    "yaw_beta_k": "ap/gains/yaw-beta-k",
    "aileron_max": "ap/limits/aileron-max",
    "elevator_max": "ap/limits/elevator-max",
    "rudder_max": "ap/limits/rudder-max",
}
assert set(_GAIN_PROPERTY) == set(InnerLoopGains.__dataclass_fields__)


def inner_loop_properties(spec: AirframeSpec) -> dict[str, float]:
    """The ``ap/gains/*`` and ``ap/limits/*`` property values for an airframe.

    Raises
    ------
    ValueError
        If the airframe has no inner-loop gains.
    """
    if spec.gains is None:
        raise ValueError(f"airframe '{spec.name}' has no inner-loop gains")
    g = spec.gains
    props = {prop: float(getattr(g, name)) for name, prop in _GAIN_PROPERTY.items()}
    props["ap/gains/yaw-washout-rad_s"] = 1.0 / g.yaw_washout_tau_s
    props["ap/limits/bank-max-rad"] = spec.bank_limit_rad
    props["ap/limits/climb-rate-max-mps"] = spec.climb_rate_max_mps
    props["ap/limits/sink-rate-max-mps"] = spec.sink_rate_max_mps
    return props


def jsbsim_seeds(seed: int) -> tuple[int, int]:
    """Two independent JSBSim seeds (simulation, atmosphere), each in [0, 2**31), from one."""
    a, b = np.random.SeedSequence(int(seed)).generate_state(2, dtype=np.uint32)
    return int(a) & 0x7FFFFFFF, int(b) & 0x7FFFFFFF


def _patched_model_xml(src: Path, dst: Path) -> None:
    """Copy a JSBSim model file with the inner-loop system included and outputs removed."""
    tree = ET.parse(src)
    root = tree.getroot()
    for out in root.findall("output"):
        root.remove(out)
    children = list(root)
    if not any(c.tag == "system" and c.get("file", "").removesuffix(".xml")
               == INNER_LOOPS_SYSTEM for c in children):
        fcs = [i for i, c in enumerate(children) if c.tag in ("flight_control", "autopilot",
                                                              "system")]
        where = fcs[0] if fcs else len(children)
        root.insert(where, ET.Element("system", {"file": INNER_LOOPS_SYSTEM}))
    tree.write(dst, encoding="utf-8", xml_declaration=True)


def _link_or_copy(src: Path, dst: Path) -> None:
    """Symlink ``src`` at ``dst``; copy it where symlinks are not allowed (Windows)."""
    try:
        dst.symlink_to(src, src.is_dir())
    except OSError:
        if src.is_dir():
            shutil.copytree(src, dst)
        else:
            shutil.copy2(src, dst)


def _load_model(fdm: jsbsim.FGFDMExec, spec: AirframeSpec) -> None:
    """Load ``spec``'s JSBSim model into ``fdm`` (dt must already be set)."""
    model = spec.jsbsim_model
    assert model is not None and spec.jsbsim_source is not None
    root = aircraft_root()
    jsb_root = Path(jsbsim.get_default_root_dir())
    engines = str(jsb_root / "engine")
    systems = str(root / "systems")
    if spec.jsbsim_source is ModelSource.PROJECT:
        ok = fdm.load_model_with_paths(model, str(root), engines, systems)
    else:
        src_dir = jsb_root / "aircraft" / model
        if not (src_dir / f"{model}.xml").is_file():
            raise ModelLoadError(f"airframe '{spec.name}': JSBSim ships no model '{model}'")
        # JSBSim reads every file of the model during load_model; the patched copy and the
        # links to the model's other files are needed only until it returns.
        with tempfile.TemporaryDirectory(prefix="cpf-jsbsim-") as tmp:
            dst_dir = Path(tmp) / model
            dst_dir.mkdir()
            for entry in src_dir.iterdir():
                if entry.name == f"{model}.xml":
                    _patched_model_xml(entry, dst_dir / entry.name)
                else:
                    _link_or_copy(entry, dst_dir / entry.name)
            ok = fdm.load_model_with_paths(model, tmp, engines, systems)
    if not ok:
        raise ModelLoadError(f"airframe '{spec.name}': JSBSim could not load model '{model}'")
    fdm.disable_output()


class JsbsimAircraft:
    """One JSBSim aircraft, trimmed at its start state, flown through the inner loops.

    Parameters
    ----------
    spec : the airframe (must have a JSBSim model, gains and an envelope).
    start : start state in the mission frame: trimmed straight and level flight.
    origin : the mission origin.
    rate_hz : JSBSim integration rate, Hz (set before the model is loaded).
    seed : seed of this aircraft's randomness (turbulence, sensor models); derive it per
        aircraft from the mission seed. Equal seeds give identical runs.
    ground_alt_m : height of the (flat) ground above the ellipsoid, m; defaults to the
        origin's height.

    Raises
    ------
    ModelLoadError
        If JSBSim cannot load the model.
    TrimError
        If the trim fails or ends outside the envelope (message names the airframe).
    ValueError
        If the airframe has no JSBSim model, or the start is below the ground.
    """

    def __init__(self, spec: AirframeSpec, start: StartState, origin: GeodeticOrigin,
                 rate_hz: float = 120.0, seed: int = 0, *,
                 ground_alt_m: float | None = None) -> None:
        if not spec.has_jsbsim:
            raise ValueError(f"airframe '{spec.name}' has no JSBSim model")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self._spec = spec
        self._origin = origin
        self._ltp = LocalTangentPlane(origin)
        self._ground_alt_m = origin.alt_m if ground_alt_m is None else float(ground_alt_m)
        if origin.alt_m + start.alt_m <= self._ground_alt_m:
            raise ValueError(f"airframe '{spec.name}': start altitude {start.alt_m} m is at "
                             f"or below the ground")
        self._dt_s = 1.0 / rate_hz
        self._seed = int(seed)

        # JSBSim's debug level is process-wide and read when an FGFDMExec is built: 0 keeps
        # its banner and load messages off stdout (which a run's output and logs are)
        jsbsim.FGJSBBase().debug_lvl = 0
        fdm = jsbsim.FGFDMExec(str(aircraft_root()))
        fdm.set_debug_level(0)
        fdm.disable_output()
        fdm.set_dt(self._dt_s)  # before load: FCS components keep the dt they load with
        _load_model(fdm, spec)
        self._fdm = fdm
        pm = fdm.get_property_manager()
        self._pm = pm

        for prop, value in inner_loop_properties(spec).items():
            self._node(prop).set_double_value(value)
        self._trim(start)
        sim_seed, atmo_seed = jsbsim_seeds(self._seed)
        fdm["simulation/randomseed"] = sim_seed
        fdm["atmosphere/randomseed"] = atmo_seed
        self._bind_nodes()
        self._stall_since_s: float | None = None
        self.engage()

    # ------------------------------------------------------------------ properties
    @property
    def spec(self) -> AirframeSpec:
        """The airframe."""
        return self._spec

    @property
    def origin(self) -> GeodeticOrigin:
        """The mission origin."""
        return self._origin

    @property
    def dt_s(self) -> float:
        """JSBSim time step, s."""
        return self._dt_s

    @property
    def t_s(self) -> float:
        """Simulation time since the trimmed start, s."""
        return self._n_time.get_double_value()

    @property
    def fdm(self) -> jsbsim.FGFDMExec:
        """The underlying FGFDMExec (for inspection and tests; prefer the methods)."""
        return self._fdm

    @property
    def engaged(self) -> bool:
        """True while the inner loops fly the aircraft."""
        return self._n_enable.get_double_value() >= 0.5

    # ------------------------------------------------------------------ set-up
    def _node(self, path: str) -> jsbsim.FGPropertyNode:
        node = self._pm.get_node(path)
        if node is None:
            raise KeyError(f"airframe '{self._spec.name}': no JSBSim property '{path}'")
        return node

    def _trim(self, start: StartState) -> None:
        fdm = self._fdm
        name = self._spec.name
        lat, lon, h = self._ltp.local_to_geodetic(start.north_m, start.east_m, start.alt_m)
        fdm["ic/terrain-elevation-ft"] = self._ground_alt_m / FT
        fdm["ic/lat-geod-deg"] = lat
        fdm["ic/long-gc-deg"] = lon
        fdm["ic/h-sl-ft"] = h / FT
        for _ in range(2):  # h-sl is measured along the geocentric radius: correct it
            fdm["ic/h-sl-ft"] = fdm["ic/h-sl-ft"] + (h / FT - fdm["ic/geod-alt-ft"])
        fdm["ic/psi-true-deg"] = math.degrees(start.heading_rad - self._convergence(lat, lon))
        fdm["ic/vt-fps"] = start.airspeed_mps / FT
        fdm["ic/gamma-deg"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        fdm["ic/beta-deg"] = 0.0
        where = (f"at {start.airspeed_mps:.1f} m/s, {start.alt_m:.0f} m above the origin")
        if not fdm.run_ic():
            raise TrimError(name, f"JSBSim run_ic failed {where}")
        # spin the propeller up at a small step before the trim (docs/FACTS.md, JSBSim)
        fdm["fcs/throttle-cmd-norm"] = _TRIM_THROTTLE_GUESS
        fdm.set_dt(0.001)
        for _ in range(50):
            fdm.run()
        fdm.set_dt(self._dt_s)
        fdm["propulsion/set-running"] = -1
        try:
            fdm["simulation/do_simple_trim"] = 1
        except jsbsim.TrimFailureError as exc:
            raise TrimError(name, f"trim failed {where}: {exc}") from None
        alpha = fdm["aero/alpha-rad"]
        values = [fdm[p] for p in ("aero/alpha-rad", "attitude/theta-rad",
                                   "velocities/vt-fps", "fcs/throttle-cmd-norm",
                                   "position/geod-alt-ft")]
        if not all(math.isfinite(v) for v in values):
            raise TrimError(name, f"trim produced non-finite values {where}")
        env = self._spec.envelope
        assert env is not None
        if alpha > env.alpha_stall_rad:
            raise TrimError(name, f"trimmed beyond stall {where}: alpha "
                                  f"{math.degrees(alpha):.1f}° > "
                                  f"{math.degrees(env.alpha_stall_rad):.1f}°")
        if abs(fdm["velocities/vt-fps"] * FT - start.airspeed_mps) > 0.05:
            raise TrimError(name, f"trim ended at {fdm['velocities/vt-fps'] * FT:.2f} m/s "
                                  f"{where}")
        fdm.set_sim_time(0.0)

    def _convergence(self, lat_deg: float, lon_deg: float) -> float:
        """Angle from the origin's North to the local North at (lat, lon), rad clockwise."""
        m = self._ltp.ned_axes_at(lat_deg, lon_deg)
        return math.atan2(m[3], m[0])

    def _bind_nodes(self) -> None:
        n = self._node
        self._n_time = n("simulation/sim-time-sec")
        self._n_lat = n("position/lat-geod-deg")
        self._n_lon = n("position/long-gc-deg")
        self._n_alt = n("position/geod-alt-ft")
        self._n_agl = n("position/h-agl-ft")
        self._n_gear_fx = n("forces/fbx-gear-lbs")
        self._n_gear_fz = n("forces/fbz-gear-lbs")
        self._n_vn = n("velocities/v-north-fps")
        self._n_ve = n("velocities/v-east-fps")
        self._n_vd = n("velocities/v-down-fps")
        self._n_vt = n("velocities/vt-fps")
        self._n_phi = n("attitude/phi-rad")
        self._n_theta = n("attitude/theta-rad")
        self._n_psi = n("attitude/psi-rad")
        self._n_p = n("velocities/p-rad_sec")
        self._n_q = n("velocities/q-rad_sec")
        self._n_r = n("velocities/r-rad_sec")
        self._n_thr = n("fcs/throttle-pos-norm")
        self._n_ail = n("fcs/left-aileron-pos-norm")
        self._n_ele = n("fcs/elevator-pos-norm")
        self._n_rud = n("fcs/rudder-pos-norm")
        self._n_alpha = n("aero/alpha-rad")
        self._n_beta = n("aero/beta-rad")
        self._n_wn = n("atmosphere/total-wind-north-fps")
        self._n_we = n("atmosphere/total-wind-east-fps")
        self._n_wd = n("atmosphere/total-wind-down-fps")
        self._n_enable = n("ap/enable")
        self._n_roll_cmd = n("ap/roll-cmd-rad")
        self._n_alt_cmd = n("ap/altitude-cmd-m")
        self._n_speed_cmd = n("ap/airspeed-cmd-mps")
        self._run = self._fdm.run

    # ------------------------------------------------------------------ loops
    def engage(self) -> None:
        """Engage the inner loops bumplessly: hold the current bank, altitude and airspeed.

        Commands are set to the current state and the loop integrators are seeded with the
        current actuator positions (see the header of cpf_inner_loops.xml).
        """
        fdm = self._fdm
        self._n_roll_cmd.set_double_value(self._n_phi.get_double_value())
        self._n_alt_cmd.set_double_value(self._n_alt.get_double_value() * FT)
        self._n_speed_cmd.set_double_value(self._n_vt.get_double_value() * FT)
        fdm["ap/roll/rate-pid/initial-integrator-value"] = fdm["fcs/aileron-cmd-norm"]
        fdm["ap/alt/climb-pid/initial-integrator-value"] = fdm["attitude/theta-rad"]
        fdm["ap/alt/pitch-rate-pid/initial-integrator-value"] = -fdm["fcs/elevator-cmd-norm"]
        fdm["ap/speed/pid/initial-integrator-value"] = fdm["fcs/throttle-cmd-norm"]
        self._n_enable.set_double_value(1.0)

    def disengage(self) -> None:
        """Stop the inner loops: surfaces and throttle keep their last commands."""
        self._n_enable.set_double_value(0.0)

    def set_commands(self, roll_rad: float, altitude_m: float, airspeed_mps: float) -> None:
        """Command the inner loops.

        Parameters
        ----------
        roll_rad : bank angle, rad (the loops clip it to the airframe's bank limit).
        altitude_m : altitude above the mission origin, m.
        airspeed_mps : true airspeed, m/s.

        Raises
        ------
        ValueError
            On a non-finite command (which would otherwise poison the run with NaN).
        """
        if not (math.isfinite(roll_rad) and math.isfinite(altitude_m)
                and math.isfinite(airspeed_mps)):
            raise ValueError(f"non-finite command ({roll_rad}, {altitude_m}, {airspeed_mps})")
        self._n_roll_cmd.set_double_value(roll_rad)
        self._n_alt_cmd.set_double_value(altitude_m + self._origin.alt_m)
        self._n_speed_cmd.set_double_value(airspeed_mps)

    def step(self, n: int = 1) -> None:
        """Advance the simulation by ``n`` JSBSim steps of :attr:`dt_s`."""
        run = self._run
        for _ in range(n):
            run()

    # ------------------------------------------------------------------ state
    def state(self) -> AircraftState:
        """The current truth state (see :class:`AircraftState` for frames and units)."""
        lat = self._n_lat.get_double_value()
        lon = self._n_lon.get_double_value()
        h = self._n_alt.get_double_value() * FT
        north, east, alt, m00, m01, m10, m11 = self._ltp.geodetic_to_local_and_axes(lat, lon, h)
        vn_l = self._n_vn.get_double_value() * FT
        ve_l = self._n_ve.get_double_value() * FT
        wn_l = self._n_wn.get_double_value() * FT
        we_l = self._n_we.get_double_value() * FT
        yaw = math.remainder(self._n_psi.get_double_value() + math.atan2(m10, m00),
                             math.tau)
        return _new_state(
            t_s=self._n_time.get_double_value(),
            lat_deg=lat, lon_deg=lon, alt_m=alt, north_m=north, east_m=east,
            vn_mps=m00 * vn_l + m01 * ve_l,
            ve_mps=m10 * vn_l + m11 * ve_l,
            vd_mps=self._n_vd.get_double_value() * FT,
            airspeed_mps=self._n_vt.get_double_value() * FT,
            roll_rad=self._n_phi.get_double_value(),
            pitch_rad=self._n_theta.get_double_value(),
            yaw_rad=yaw,
            p_rad_s=self._n_p.get_double_value(),
            q_rad_s=self._n_q.get_double_value(),
            r_rad_s=self._n_r.get_double_value(),
            throttle_norm=self._n_thr.get_double_value(),
            aileron_norm=self._n_ail.get_double_value(),
            elevator_norm=self._n_ele.get_double_value(),
            rudder_norm=self._n_rud.get_double_value(),
            alpha_rad=self._n_alpha.get_double_value(),
            beta_rad=self._n_beta.get_double_value(),
            wind_n_mps=m00 * wn_l + m01 * we_l,
            wind_e_mps=m10 * wn_l + m11 * we_l,
            wind_d_mps=self._n_wd.get_double_value() * FT,
        )

    # ------------------------------------------------------------------ environment
    def _to_local_level(self, n: float, e: float) -> tuple[float, float]:
        """Origin-axes horizontal vector -> local-level axes at the aircraft.

        Inverts exactly the horizontal block that :meth:`state` applies, so a wind set
        here reads back unchanged from the state at the same position.
        """
        *_, m00, m01, m10, m11 = self._ltp.geodetic_to_local_and_axes(
            self._n_lat.get_double_value(), self._n_lon.get_double_value(), 0.0)
        det = m00 * m11 - m01 * m10
        return (m11 * n - m01 * e) / det, (m00 * e - m10 * n) / det

    def set_wind(self, north_mps: float, east_mps: float, down_mps: float = 0.0) -> None:
        """Steady wind (velocity of the air mass), m/s, in the origin's axes.

        JSBSim holds it in the local-level axes at the aircraft; it is rotated there once,
        at the call (the two differ by the meridian convergence, 0.2° at 20 km).
        """
        n, e = self._to_local_level(north_mps, east_mps)
        self._fdm["atmosphere/wind-north-fps"] = n / FT
        self._fdm["atmosphere/wind-east-fps"] = e / FT
        self._fdm["atmosphere/wind-down-fps"] = down_mps / FT

    def set_turbulence(self, kind: TurbulenceKind | str,
                       severity: int | str = "light",
                       windspeed_20ft_mps: float | None = None) -> None:
        """Continuous turbulence (JSBSim's Dryden models, MIL-F-8785C).

        Parameters
        ----------
        kind : ``"none"``, ``"milspec"`` or ``"tustin"`` (or a :class:`TurbulenceKind`).
        severity : probability-of-exceedance index 0-7 (0 = none), or ``"light"`` (3),
            ``"moderate"`` (4), ``"severe"`` (6). Sets the intensity above 2000 ft.
        windspeed_20ft_mps : wind speed at 20 ft above ground, m/s; sets the intensity
            below 1000 ft. Defaults to the named severity's value (light 7.6 m/s).
        """
        if isinstance(kind, str):
            try:
                kind = TurbulenceKind[kind.upper()]
            except KeyError:
                raise ValueError(f"unknown turbulence kind {kind!r}; use "
                                 f"{[k.name.lower() for k in TurbulenceKind]}") from None
        if isinstance(severity, str):
            if severity not in TURBULENCE_SEVERITY:
                raise ValueError(f"unknown turbulence severity {severity!r}; use "
                                 f"{list(TURBULENCE_SEVERITY)} or 0-7")
            index, default_wind = TURBULENCE_SEVERITY[severity]
        else:
            index = int(severity)
            if not 0 <= index <= 7:
                raise ValueError(f"turbulence severity must be within 0-7, got {severity}")
            default_wind = next((w for i, w in TURBULENCE_SEVERITY.values() if i >= index),
                                75 * FT) if index > 0 else 0.0
        wind = default_wind if windspeed_20ft_mps is None else float(windspeed_20ft_mps)
        if not (math.isfinite(wind) and wind >= 0.0):
            raise ValueError(f"windspeed_20ft_mps must be >= 0, got {windspeed_20ft_mps}")
        fdm = self._fdm
        fdm["atmosphere/turb-type"] = kind.value
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = wind / FT
        fdm["atmosphere/turbulence/milspec/severity"] = index

    def set_gust(self, north_mps: float, east_mps: float, down_mps: float = 0.0) -> None:
        """A discrete (step) gust added to the wind until changed, m/s, origin axes."""
        n, e = self._to_local_level(north_mps, east_mps)
        self._fdm["atmosphere/gust-north-fps"] = n / FT
        self._fdm["atmosphere/gust-east-fps"] = e / FT
        self._fdm["atmosphere/gust-down-fps"] = down_mps / FT

    def cosine_gust(self, magnitude_mps: float, direction_ned: tuple[float, float, float],
                    rise_s: float, hold_s: float, fall_s: float) -> None:
        """Start a one-minus-cosine gust now (JSBSim's ``atmosphere/cosine-gust``).

        Parameters
        ----------
        magnitude_mps : peak gust speed, m/s.
        direction_ned : direction of the air-mass velocity in the local-level NED axes at
            the aircraft (normalized by JSBSim; need not be a unit vector).
        rise_s, hold_s, fall_s : ramp-up, steady and ramp-down durations, s.
        """
        if not any(direction_ned):
            raise ValueError("cosine gust direction must not be the zero vector")
        fdm = self._fdm
        fdm["atmosphere/cosine-gust/startup-duration-sec"] = rise_s
        fdm["atmosphere/cosine-gust/steady-duration-sec"] = hold_s
        fdm["atmosphere/cosine-gust/end-duration-sec"] = fall_s
        fdm["atmosphere/cosine-gust/magnitude-ft_sec"] = magnitude_mps / FT
        fdm["atmosphere/cosine-gust/frame"] = 3  # local NED
        fdm["atmosphere/cosine-gust/X-velocity-ft_sec"] = direction_ned[0]
        fdm["atmosphere/cosine-gust/Y-velocity-ft_sec"] = direction_ned[1]
        fdm["atmosphere/cosine-gust/Z-velocity-ft_sec"] = direction_ned[2]
        fdm["atmosphere/cosine-gust/start"] = 1

    # ------------------------------------------------------------------ envelope
    def check_envelope(self) -> EnvelopeViolation | None:
        """Whether the flight is lost: crash, stall, out of the envelope, or NaN.

        Crash: the centre of gravity at or below the ground, or any contact point of the
        model touching it (there is no landing in a mission). Stall: see below. Out of
        the envelope: bank or pitch beyond the envelope's limits, or overspeed.

        Call it regularly (e.g. every guidance frame): the stall rule needs airspeed below
        the stall speed, or alpha beyond the stall alpha, at every call for longer than the
        envelope's ``stall_time_s``.

        Returns
        -------
        EnvelopeViolation or None
            None while the flight is fine.
        """
        env = self._spec.envelope
        assert env is not None
        t = self._n_time.get_double_value()
        agl = self._n_agl.get_double_value() * FT
        vt = self._n_vt.get_double_value() * FT
        phi = self._n_phi.get_double_value()
        theta = self._n_theta.get_double_value()
        alpha = self._n_alpha.get_double_value()
        lat = self._n_lat.get_double_value()
        values = (agl, vt, phi, theta, alpha, lat, self._n_lon.get_double_value(),
                  self._n_psi.get_double_value())
        if not all(math.isfinite(v) for v in values):
            return EnvelopeViolation(FlightOutcome.NON_FINITE, t, "non-finite state")
        if agl <= 0.0 or (self._n_gear_fz.get_double_value() != 0.0
                          or self._n_gear_fx.get_double_value() != 0.0):
            return EnvelopeViolation(FlightOutcome.CRASHED, t,
                                     f"ground contact (height above ground {agl:.2f} m)")
        if abs(phi) > env.roll_max_rad:
            return EnvelopeViolation(FlightOutcome.LEFT_ENVELOPE, t,
                                     f"bank {math.degrees(phi):.0f}° beyond "
                                     f"±{math.degrees(env.roll_max_rad):.0f}°")
        if abs(theta) > env.pitch_max_rad:
            return EnvelopeViolation(FlightOutcome.LEFT_ENVELOPE, t,
                                     f"pitch {math.degrees(theta):.0f}° beyond "
                                     f"±{math.degrees(env.pitch_max_rad):.0f}°")
        if vt > env.airspeed_never_exceed_mps:
            return EnvelopeViolation(FlightOutcome.LEFT_ENVELOPE, t,
                                     f"airspeed {vt:.1f} m/s beyond "
                                     f"{env.airspeed_never_exceed_mps:.1f} m/s")
        if vt < self._spec.stall_speed_mps or alpha > env.alpha_stall_rad:
            if self._stall_since_s is None:
                self._stall_since_s = t
            elif t - self._stall_since_s > env.stall_time_s:
                return EnvelopeViolation(
                    FlightOutcome.STALLED, t,
                    f"airspeed {vt:.1f} m/s (stall {self._spec.stall_speed_mps:.1f}), alpha "
                    f"{math.degrees(alpha):.1f}° (stall "
                    f"{math.degrees(env.alpha_stall_rad):.1f}°) for "
                    f"{t - self._stall_since_s:.1f} s")
        else:
            self._stall_since_s = None
        return None
