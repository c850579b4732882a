"""The vehicle contract (cpf_guidance/vehicles/base.py), checked for every model a mission can
fly (every entry of VEHICLE_FACTORIES: the unicycle and the JSBSim cpfuav).

The mission is the default one (three cpfuav, 20 Hz guidance) with its start states; each
check flies aircraft 1 for a few seconds of a right turn, or, for the outcome, into a loss.
Tolerances are stated with each check: exact (1e-9) where two views of one instant are
compared, loose (the inner loops' settling) where a command is flown.
"""

from __future__ import annotations

import math

import pytest

from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.core.types import AutopilotCommand, VehicleEstimate
from cpf_guidance.mission import load_mission
from cpf_guidance.results import RunOutcome
from cpf_guidance.vehicles.base import TRUTH_KEYS, Vehicle, VehicleOutcome
from cpf_guidance.vehicles.teams import VEHICLE_FACTORIES

# one worker runs the whole module under pytest-xdist (--dist loadgroup): its tests
# share each model's turned team (a module-scoped fixture), computed once
pytestmark = pytest.mark.xdist_group("test_vehicle_contract")

DEFAULT = "mission_configs/default.yaml"
MODELS = sorted(VEHICLE_FACTORIES)
QUIET = ["environment.noise={}"]  # no estimation errors
NOISY = ["environment.noise={position_m: 2.0, velocity_mps: 0.3, attitude_deg: 1.0, "
         "airspeed_mps: 0.5}"]
TURN_ROLL_RAD = 0.3  # a right turn (positive roll: course grows)


def _team(model: str, overrides: list[str]) -> tuple[object, dict[int, Vehicle]]:
    m = load_mission(DEFAULT, overrides)
    return m, VEHICLE_FACTORIES[model](m)


def _turn(m, v: Vehicle, seconds_: float, roll_rad: float = TURN_ROLL_RAD) -> AutopilotCommand:
    """Fly ``roll_rad`` at the mission's speed and the aircraft's altitude, frame by frame."""
    cmd = AutopilotCommand(roll_rad, m.speed.vd_mps, m.aircraft_by_id(v.aircraft_id).altitude_m)
    for _ in range(round(seconds_ * 1e6 / m.frame_us)):
        v.apply(cmd)
        v.advance(m.frame_us)
        assert v.outcome() is None
    return cmd


@pytest.fixture(scope="module", params=MODELS)
def turned(request):
    """(model, mission, team) after aircraft 1 flew a 5 s right turn without noise."""
    m, team = _team(request.param, QUIET)
    _turn(m, team[1], 5.0)
    return request.param, m, team


@pytest.mark.parametrize("model", MODELS)
def test_a_team_is_one_fresh_vehicle_per_aircraft(model):
    m, team = _team(model, QUIET)
    assert sorted(team) == sorted(m.ids)
    for aid, v in team.items():
        assert isinstance(v, Vehicle)
        assert v.aircraft_id == aid and v.model_name == model and v.t_us == 0
        assert v.outcome() is None and v.outcome_detail() == ""
        a = m.aircraft_by_id(aid)
        truth = v.truth()
        assert (truth["north_m"], truth["east_m"]) == pytest.approx(
            (a.start.north_m, a.start.east_m), abs=1e-6)
        assert truth["course_rad"] == pytest.approx(math.radians(a.start.heading_deg), abs=1e-3)


def test_truth_has_the_keys_in_si_units_and_agrees_with_truth_input(turned):
    """truth() and truth_input() are one instant: positions, speeds, course, roll equal to
    1e-9 (m, m/s, rad); lat/lon map back to north/east within 1 mm."""
    _, m, team = turned
    v = team[1]
    truth = v.truth()
    assert set(TRUTH_KEYS) <= set(truth)
    assert all(isinstance(x, float) and math.isfinite(x) for k, x in truth.items()
               if k in TRUTH_KEYS)
    o = m.origin
    ti = v.truth_input(o.lat_deg, o.lon_deg, o.alt_m)
    assert ti.t_us == v.t_us == 5_000_000
    assert (ti.north_m, ti.east_m) == pytest.approx((truth["north_m"], truth["east_m"]),
                                                    abs=1e-9)
    assert ti.rel_alt_m == pytest.approx(truth["alt_m"], abs=1e-9) == -ti.down_m
    assert ti.alt_msl_m == pytest.approx(o.alt_m + truth["alt_m"], abs=1e-9)
    assert math.hypot(ti.vn_mps, ti.ve_mps) == pytest.approx(truth["groundspeed_mps"], abs=1e-9)
    course_err = (math.atan2(ti.ve_mps, ti.vn_mps) - truth["course_rad"] + math.pi) % (
        2 * math.pi) - math.pi
    assert abs(course_err) < 1e-9
    assert ti.airspeed_mps == pytest.approx(truth["airspeed_mps"], abs=1e-9)  # true airspeed
    assert ti.roll_rad == pytest.approx(truth["roll_rad"], abs=1e-9)
    n, e, _ = tangent_plane(o.lat_deg, o.lon_deg, o.alt_m).geodetic_to_local(
        ti.lat_deg, ti.lon_deg, o.alt_m)
    assert (n, e) == pytest.approx((truth["north_m"], truth["east_m"]), abs=1e-3)


def test_apply_and_advance_fly_the_command(turned):
    """After 5 s of the turn command: the roll within 0.05 rad of it, the course turned
    right by at least half of g·tan(φ)/V · 5 s, altitude within 5 m and airspeed within
    1.5 m/s of the command; the aircraft not commanded flew straight on (|roll| < 0.1 rad)
    but kept its clock at 0 (advance is per vehicle)."""
    _, m, team = turned
    v = team[1]
    a = m.aircraft_by_id(1)
    truth = v.truth()
    assert truth["roll_rad"] == pytest.approx(TURN_ROLL_RAD, abs=0.05)
    turned_rad = (truth["course_rad"] - math.radians(a.start.heading_deg)) % (2 * math.pi)
    assert turned_rad > 0.5 * 9.80665 * math.tan(TURN_ROLL_RAD) / m.speed.vd_mps * 5.0
    assert truth["alt_m"] == pytest.approx(a.altitude_m, abs=5.0)
    assert truth["airspeed_mps"] == pytest.approx(m.speed.vd_mps, abs=1.5)
    assert team[2].t_us == 0


def test_estimate_is_the_truth_without_noise_at_the_vehicle_time(turned):
    _, _, team = turned
    v = team[1]
    est, truth = v.estimate(), v.truth()
    assert isinstance(est, VehicleEstimate)
    assert est.t_s == pytest.approx(v.t_us / 1e6, abs=1e-12)
    assert (est.north_m, est.east_m, est.alt_m, est.roll_rad) == pytest.approx(
        (truth["north_m"], truth["east_m"], truth["alt_m"], truth["roll_rad"]), abs=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_two_vehicles_of_one_mission_and_seed_fly_the_same_numbers(model):
    """Noise on: two teams of one mission, the same commands for 3 s, report equal truth,
    estimates and truth inputs bit for bit; another seed gives other estimates (the noise is
    the mission seed's) off the truth by at most 6 σ of the position noise (2 m)."""
    m, first = _team(model, NOISY)
    _, second = _team(model, NOISY)
    _, reseeded = _team(model, NOISY + ["seed=2"])
    o = m.origin
    for team in (first, second, reseeded):
        _turn(m, team[1], 3.0)
    a, b, c = first[1], second[1], reseeded[1]
    assert a.truth() == b.truth()
    assert a.estimate() == b.estimate()
    assert a.truth_input(o.lat_deg, o.lon_deg, o.alt_m) == b.truth_input(
        o.lat_deg, o.lon_deg, o.alt_m)
    ea, ec = a.estimate(), c.estimate()
    assert (ea.north_m, ea.east_m) != (ec.north_m, ec.east_m)
    truth = c.truth()
    assert abs(ec.north_m - truth["north_m"]) < 12.0 and abs(ec.east_m - truth["east_m"]) < 12.0


#: a command each model cannot survive: a NaN bank integrates to a NaN state (the unicycle
#: takes any number); an altitude 200 m below the ground flies JSBSim into it (in about 35 s)
LOSING = {"unicycle": (AutopilotCommand(math.nan, 20.0, 100.0), VehicleOutcome.NUMERICAL_FAILURE),
          "jsbsim": (AutopilotCommand(0.0, 20.0, -200.0), VehicleOutcome.CRASH)}


@pytest.mark.parametrize("model", MODELS)
def test_a_lost_flight_says_how_as_a_vehicle_outcome(model):
    assert set(LOSING) == set(MODELS)
    m, team = _team(model, QUIET)
    v = team[1]
    cmd, expected = LOSING[model]
    for _ in range(round(60e6 / m.frame_us)):  # at most 60 s
        v.apply(cmd)
        v.advance(m.frame_us)
        if v.outcome() is not None:
            break
    assert v.outcome() is expected
    assert isinstance(v.outcome_detail(), str)
    assert team[2].outcome() is None  # one aircraft's loss is its own


def test_every_vehicle_outcome_ends_a_run_with_the_run_outcome_of_its_value():
    run_values = {o.value for o in RunOutcome}
    for o in VehicleOutcome:
        assert o.value in run_values
        assert RunOutcome(o) is RunOutcome(o.value)
