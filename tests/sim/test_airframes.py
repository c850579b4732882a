"""Airframe metadata: loading, units, overrides, validation."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from cpf_guidance.resources import aircraft_root
from cpf_guidance.mission.airframes import (
    AirframeSpec,
    InnerLoopGains,
    ModelSource,
    UnknownAirframeError,
    airframe_from_mapping,
    available_airframes,
    load_airframe,
)


def test_shipped_airframes_load() -> None:
    assert {"cpfuav", "c172p", "unicycle"} <= set(available_airframes())
    uav = load_airframe("cpfuav")
    assert uav.jsbsim_model == "cpfuav" and uav.jsbsim_source is ModelSource.PROJECT
    assert uav.bank_limit_rad == pytest.approx(math.radians(45.0))
    assert uav.stall_speed_mps < uav.airspeed_min_mps < uav.airspeed_cruise_mps
    assert isinstance(uav.gains, InnerLoopGains)
    c172 = load_airframe("c172p")
    assert c172.jsbsim_source is ModelSource.JSBSIM and c172.has_jsbsim
    uni = load_airframe("unicycle")
    assert not uni.has_jsbsim and uni.gains is None and uni.envelope is None
    assert uni.bank_limit_rad == pytest.approx(math.radians(60.0))
    assert (uni.airspeed_min_mps, uni.airspeed_max_mps) == (1.0, 30.0)


def test_c172p_folder_holds_only_metadata() -> None:
    # JSBSim's own c172p.xml is used from the jsbsim package, never copied into the project
    files = sorted(p.name for p in (aircraft_root() / "c172p").iterdir())
    assert files == ["airframe.yaml"]


def test_degrees_converted_to_radians() -> None:
    spec = load_airframe("cpfuav")
    raw = yaml.safe_load((aircraft_root() / "cpfuav" / "airframe.yaml").read_text())
    assert spec.gains is not None and spec.envelope is not None
    assert spec.gains.pitch_max_rad == pytest.approx(math.radians(raw["gains"]["pitch_max_deg"]))
    assert spec.gains.roll_rate_max_rad_s == pytest.approx(
        math.radians(raw["gains"]["roll_rate_max_deg_s"]))
    assert spec.envelope.alpha_stall_rad == pytest.approx(
        math.radians(raw["envelope"]["alpha_stall_deg"]))
    assert spec.gains.roll_kp == raw["gains"]["roll_kp"]  # gains stay per radian


def test_overrides_flat_and_nested() -> None:
    spec = load_airframe("cpfuav")
    flat = spec.with_overrides({"bank_limit_deg": 30, "roll_kp": 2.0, "stall_time_s": 3.0})
    nested = spec.with_overrides({"limits": {"bank_limit_deg": 30},
                                  "gains": {"roll_kp": 2.0},
                                  "envelope": {"stall_time_s": 3.0}})
    assert flat == nested
    assert flat.bank_limit_rad == pytest.approx(math.radians(30.0))
    assert flat.gains is not None and flat.gains.roll_kp == 2.0
    assert flat.envelope is not None and flat.envelope.stall_time_s == 3.0
    assert spec.gains is not None and spec.gains.roll_kp != 2.0  # original untouched
    assert spec.with_overrides({}) == spec


@pytest.mark.parametrize("overrides, key", [
    ({"bank_limit": 30}, "bank_limit"),
    ({"gains": {"rol_kp": 1.0}}, "gains.rol_kp"),
    ({"limits": {"roll_kp": 1.0}}, "limits.roll_kp"),
    ({"colour": "red"}, "colour"),
])
def test_unknown_override_names_the_key(overrides: dict, key: str) -> None:
    with pytest.raises(ValueError, match=f"unknown airframe override '{key}'"):
        load_airframe("cpfuav").with_overrides(overrides)


def test_bad_override_values() -> None:
    spec = load_airframe("cpfuav")
    with pytest.raises(ValueError, match="roll_kp"):
        spec.with_overrides({"roll_kp": "fast"})
    with pytest.raises(ValueError, match="airspeed_min"):
        spec.with_overrides({"airspeed_min_mps": 25.0})  # above cruise
    with pytest.raises(ValueError, match="has no gains"):
        load_airframe("unicycle").with_overrides({"roll_kp": 1.0})


def test_file_errors_name_the_key(tmp_path: Path) -> None:
    raw = yaml.safe_load((aircraft_root() / "cpfuav" / "airframe.yaml").read_text())
    del raw["gains"]["speed_ki"]
    with pytest.raises(ValueError, match="missing key 'gains.speed_ki'"):
        airframe_from_mapping(raw)
    raw = yaml.safe_load((aircraft_root() / "cpfuav" / "airframe.yaml").read_text())
    raw["limits"]["bank_limt_deg"] = 3
    with pytest.raises(ValueError, match="unknown key 'limits.bank_limt_deg'"):
        airframe_from_mapping(raw)
    raw = yaml.safe_load((aircraft_root() / "cpfuav" / "airframe.yaml").read_text())
    raw["jsbsim"]["source"] = "internet"
    with pytest.raises(ValueError, match="jsbsim.source"):
        airframe_from_mapping(raw)
    with pytest.raises(ValueError, match="unknown airframe 'nope'"):
        load_airframe("nope")
    with pytest.raises(KeyError):  # also a KeyError, for lookups by name
        load_airframe("nope")
    try:
        load_airframe("nope")
    except UnknownAirframeError as exc:
        assert str(exc).startswith("unknown airframe 'nope'")
    with pytest.raises(ValueError, match="invalid airframe name"):
        load_airframe("../cpfuav")
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "airframe.yaml").write_text("name: y\nlimits: {}\n")
    with pytest.raises(ValueError, match="missing key"):
        load_airframe("x", root=tmp_path)


def test_the_ceiling_is_optional() -> None:
    """envelope.altitude_max_m: measured for the shipped airframes, may be left out."""
    assert load_airframe("cpfuav").envelope.altitude_max_m == 5200.0
    assert load_airframe("c172p").envelope.altitude_max_m == 2500.0
    raw = yaml.safe_load((aircraft_root() / "cpfuav" / "airframe.yaml").read_text())
    del raw["envelope"]["altitude_max_m"]
    assert airframe_from_mapping(raw).envelope.altitude_max_m is None
    raw["envelope"]["altitude_max_m"] = -1
    with pytest.raises(ValueError, match="envelope.altitude_max_m: Input should be greater than 0"):
        airframe_from_mapping(raw)


def test_spec_is_frozen() -> None:
    spec = load_airframe("cpfuav")
    with pytest.raises(AttributeError):
        spec.bank_limit_rad = 1.0  # type: ignore[misc]
    assert isinstance(spec, AirframeSpec)
