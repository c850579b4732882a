"""Mission files: every error class gives a message that names the field and the reason."""

import copy

import pytest
import yaml

from cpf_guidance.mission import (
    MissionError, apply_overrides, build_agent_params, load_mission, parse_mission,
    read_mission_data,
)

BASE = read_mission_data("mission_configs/paper_fig3.yaml")


def problems(data):
    with pytest.raises(MissionError) as exc:
        parse_mission(data)
    return [(p.field, p.reason) for p in exc.value.problems]


def edit(**changes):
    data = copy.deepcopy(BASE)
    return apply_overrides(data, [f"{k.replace('__', '.')}={yaml.safe_dump(v, default_flow_style=True).strip()}"
                                  for k, v in changes.items()])


def test_the_shipped_missions_load():
    import glob
    files = sorted(glob.glob("mission_configs/*.yaml"))
    assert "mission_configs/paper_fig3.yaml" in files
    for f in files:
        load_mission(f)


def test_disconnected_topology():
    got = problems(edit(coordination__topology={"edges": [[1, 2]]}))
    assert got == [("coordination.topology",
                    "topology is disconnected: 2 separate groups (1,2 | 3)")]


@pytest.mark.parametrize("beta", [0.0, 1.0, 1.5, -0.2])
def test_beta_outside_the_open_unit_interval(beta):
    got = problems(edit(coordination__beta=beta))
    assert got == [("coordination.beta", f"beta must lie strictly between 0 and 1, got {beta}")]


def test_offset_inside_a_turn_radius():
    data = edit(path={"type": "circle", "radius_m": 25.0})
    got = problems(data)
    assert ("aircraft[2].lateral_m" in [f for f, _ in got])
    reason = dict(got)["aircraft[2].lateral_m"]
    assert "inside a turn" in reason and "30" in reason
    # aircraft 1 (10 m) is fine on a 25 m circle
    assert "aircraft[0].lateral_m" not in dict(got)


def test_unknown_keys_and_wrong_units():
    data = copy.deepcopy(BASE)
    data["speed"] = {"vd_kts": 10}
    data["aircraft"][0]["start"]["heading_rad"] = 0.1
    data["guidance"]["wobble"] = 3
    got = dict(problems(data))
    assert "did you mean 'vd_mps'" in got["speed.vd_kts"]
    assert "units are part of the key name" in got["speed.vd_kts"]
    assert "did you mean 'heading_deg'" in got["aircraft[0].start.heading_rad"]
    assert "unknown key 'wobble'" in got["guidance.wobble"]
    assert "speed.vd_mps" in got and got["speed.vd_mps"] == "required field is missing"


def test_a_unit_written_in_the_value():
    got = dict(problems(edit(speed__vd_mps="5 knots")))
    assert "units are fixed by the key name" in got["speed.vd_mps"]


def test_every_problem_is_reported_at_once():
    data = copy.deepcopy(BASE)
    data["coordination"]["beta"] = 2
    data["coordination"]["mu_m"] = -1
    data["guidance"]["rate_hz"] = "fast"
    got = dict(problems(data))
    assert set(got) >= {"coordination.beta", "coordination.mu_m", "guidance.rate_hz"}


def test_duplicate_ids_and_rates():
    data = copy.deepcopy(BASE)
    data["aircraft"][2]["id"] = 1
    assert problems(data) == [("aircraft[2].id", "id 1 is used twice")]
    got = dict(problems(edit(guidance__rate_hz=30)))
    assert "whole number of milliseconds" in got["guidance.rate_hz"]


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\npath: {type: line\nspeed: 3\n")
    with pytest.raises(MissionError) as exc:
        load_mission(p)
    assert exc.value.problems[0].field.startswith("line ")


def test_overrides_and_agent_params():
    m = parse_mission(edit(coordination__mu_m=0.01, aircraft__1__lateral_m=25.0))
    # the override syntax with an index
    m2 = load_mission("mission_configs/paper_fig3.yaml", ["aircraft[1].lateral_m=25",
                                                          "coordination.mu_m=0.01"])
    assert m2.aircraft[1].lateral_m == 25.0 and m2.coordination.mu_m == 0.01
    p = build_agent_params(m2, 1)
    assert p.coordination.neighbours == (2, 3)
    assert p.coordination.lower_bound_s == pytest.approx((1 / 3) / (3 * (4 / 3)))
    assert dict(p.priors) == {2: 2.0, 3: 4.0}
    assert m.frame_us == 10_000


def test_link_section_defaults_and_clashes():
    from cpf_guidance.mission import MissionError, load_mission

    m = load_mission("mission_configs/paper_fig3.yaml")
    assert all(a.link.autopilot_port is None and a.link.coordination_port is None
               for a in m.aircraft)
    assert m.aircraft[0].link.coordination_host == "127.0.0.1"
    ok = load_mission("mission_configs/paper_fig3.yaml", [
        "aircraft[0].link={autopilot_port: 15000, coordination_port: 15100}",
        "aircraft[1].link.autopilot_port=15001"])
    assert ok.aircraft[0].link.coordination_port == 15100
    with pytest.raises(MissionError) as err:
        load_mission("mission_configs/paper_fig3.yaml", [
            "aircraft[0].link.autopilot_port=15000", "aircraft[1].link.autopilot_port=15000",
            "aircraft[2].link.coordination_port=15000"])
    text = str(err.value)
    assert "aircraft[1].link.autopilot_port: port 15000 is also aircraft 1's" in text
    assert "aircraft[2].link.coordination_port: port 15000 is aircraft 1's autopilot" in text
    with pytest.raises(MissionError, match=r"aircraft\[2\]\.link\.autopilot_port"):
        load_mission("mission_configs/paper_fig3.yaml", ["aircraft[2].link.autopilot_port=0"])


def test_clock_fields_defaults_and_checks():
    from cpf_guidance.mission import standin_boot_us, standin_unix_epoch_us

    m = load_mission("mission_configs/paper_fig3.yaml")
    assert m.session.clock == "autopilot" and m.session.standin_unix_time_s is None
    assert all(a.standin.boot_s == 0.0 for a in m.aircraft)
    assert standin_boot_us(m, 1) == 0 and standin_unix_epoch_us(m, 1) is None
    ok = load_mission("mission_configs/paper_fig3.yaml", [
        "session.clock=unix", "session.standin_unix_time_s=1750000000",
        "aircraft[1].standin.boot_s=6.5"])
    assert ok.session.clock == "unix"
    assert standin_boot_us(ok, 2) == 6_500_000
    assert standin_unix_epoch_us(ok, 2) == 1_750_000_000_000_000 - 6_500_000
    found = problems(edit(session={"duration_s": 20.0, "clock": "gps",
                                   "standin_unix_time_s": 1_500_000_000}))
    assert [f for f, _ in found] == ["session.clock", "session.standin_unix_time_s"]
    found = problems(edit(aircraft__0__standin={"boot_s": 1.0005}))
    assert found == [("aircraft[0].standin.boot_s",
                      "1.0005 s is not a whole number of milliseconds (MAVLink's time_boot_ms)")]
    assert problems(edit(aircraft__0__standin={"boot": 1.0})) == [
        ("aircraft[0].standin.boot",
         "unknown key 'boot'; did you mean 'boot_s'? (units are part of the key name)")]


# --------------------------------------------------------------------------- the airframe
DEFAULT = read_mission_data("mission_configs/default.yaml")  # cpfuav: 14-28 m/s, line north


def default_with(*sets):
    return apply_overrides(copy.deepcopy(DEFAULT), list(sets))


def test_a_speed_outside_the_airspeed_envelope():
    got = problems(default_with("speed.vd_mps=100"))
    assert got == [("speed.vd_mps", "100 m/s along the path needs an airspeed of 100.0 m/s, "
                                    "outside cpfuav's airspeed envelope 14-28 m/s "
                                    "(aircraft 1, 2, 3)")]
    # the unicycle's limits as the mission states them (0.5-30 m/s), an aircraft's own
    assert dict(problems(edit(speed__vd_mps=31.0)))["speed.vd_mps"].endswith(
        "outside unicycle's airspeed envelope 0.5-30 m/s (aircraft 1, 2, 3)")
    got = dict(problems(default_with("aircraft[1].limits={airspeed_max_mps: 18}")))
    assert got["speed.vd_mps"] == ("20 m/s along the path needs an airspeed of 20.0 m/s, "
                                   "outside cpfuav's airspeed envelope 14-18 m/s (aircraft 2)")
    assert "20 m/s is outside" in got["aircraft[1].start.airspeed_mps"]


def test_the_wind_changes_the_airspeed_a_ground_speed_needs():
    """North along the line at 20 m/s: a 10 m/s headwind needs 30 m/s of airspeed, a 10 m/s
    tailwind 10 m/s; a crosswind of 10 m/s √(20² + 10²) = 22.4 m/s (inside)."""
    head = dict(problems(default_with("environment.wind={north_mps: -10}")))
    assert "needs an airspeed of 30.0 m/s in the mission's wind (-10, 0) m/s N/E" in \
        head["speed.vd_mps"]
    tail = dict(problems(default_with("environment.wind={north_mps: 10}")))
    assert "needs an airspeed of 10.0 m/s" in tail["speed.vd_mps"]
    parse_mission(default_with("environment.wind={east_mps: 10}"))
    # v_d ± v_r,max = 17-23 m/s: a 6 m/s headwind needs 23-29 m/s, beyond 28
    got = problems(default_with("environment.wind={north_mps: -6}"))
    assert got == [("coordination.vr_max_mps",
                    "v_d ± v_r,max = 17-23 m/s along the path needs airspeeds of 23.0-29.0 m/s "
                    "in the mission's wind (-6, 0) m/s N/E, outside cpfuav's airspeed envelope "
                    "14-28 m/s (the aircraft could not keep up with its virtual target) "
                    "(aircraft 1, 2, 3)")]


def test_a_circle_asks_each_offset_for_its_own_speed():
    """On a circle of 150 m, v_d (1 − κ d): d = −25 m (outside) flies 23.3 m/s, d = +25 m
    16.7 m/s; in a 6 m/s wind the outer one needs 29.3 m/s, the inner one 10.7 m/s."""
    data = read_mission_data("mission_configs/circle_jsbsim.yaml")
    got = problems(apply_overrides(data, ["environment.wind={north_mps: 6}"]))
    fields = {(f, r.split("(aircraft ")[-1]) for f, r in got}
    assert fields == {("speed.vd_mps", "1)"), ("speed.vd_mps", "3)"),
                      ("coordination.vr_max_mps", "2)")}
    assert any("airspeeds of 17.3-29.3 m/s" in r for _, r in got)
    assert any("airspeeds of 10.7-22.7 m/s" in r for _, r in got)


def test_lookahead_start_airspeed_and_altitudes_are_checked_together():
    got = problems(default_with("guidance.epsilon_m=[-15, 0]",
                                "aircraft[0].start.airspeed_mps=5",
                                "aircraft[1].altitude_m=-30", "aircraft[2].start.alt_m=0"))
    assert got == [
        ("guidance.epsilon_m[0]", "ε1 (the look-ahead distance) must be > 0, got -15 m"),
        ("aircraft[0].start.airspeed_mps", "5 m/s is outside cpfuav's airspeed envelope "
                                           "14-28 m/s (the aircraft starts trimmed at this "
                                           "airspeed)"),
        ("aircraft[1].altitude_m", "the commanded altitude must be above the ground (the "
                                   "origin's height), got -30 m"),
        ("aircraft[2].start.alt_m", "the aircraft must start above the ground (the origin's "
                                    "height), got 0 m"),
    ]


def test_altitudes_above_the_airframes_ceiling():
    """cpfuav's envelope trims up to 5200 m above sea level (envelope.altitude_max_m)."""
    got = problems(default_with("origin.alt_m=5000", "aircraft[2].start.alt_m=300"))
    assert got == [("aircraft[2].start.alt_m",
                    "300 m above an origin at 5000 m is 5300 m above sea level, above "
                    "cpfuav's ceiling of 5200 m (its airspeed envelope no longer trims there)")]
    got = dict(problems(default_with("origin.alt_m=5150")))
    assert set(got) == {"aircraft[0].altitude_m", "aircraft[1].altitude_m",
                        "aircraft[2].altitude_m"}
    parse_mission(default_with("origin.alt_m=5000"))  # 5100-5120 m: inside
    # an airframe override moves the ceiling
    parse_mission(default_with("origin.alt_m=5150",
                               *[f"aircraft[{k}].airframe_overrides={{altitude_max_m: 6000}}"
                                 for k in range(3)]))


def test_one_override_setter_for_set_and_campaigns():
    """``--set`` and campaign axes write through one setter: list elements as [k] or .k,
    null or missing mappings created on the way, a missing element named with the list's
    length."""
    from cpf_guidance.mission import set_path

    data = {"aircraft": [{"id": 1}, {"id": 2}], "environment": None}
    out = apply_overrides(data, ["aircraft.1.id=5", "aircraft[0].id=4",
                                 "environment.wind.north_mps=2"])
    assert out == {"aircraft": [{"id": 4}, {"id": 5}],
                   "environment": {"wind": {"north_mps": 2}}}
    assert data["environment"] is None  # apply_overrides copies; set_path writes in place
    value = {"north_mps": 1}
    set_path(data, "environment.wind", value)
    value["north_mps"] = 9
    assert data["environment"] == {"wind": {"north_mps": 1}}  # the value is copied
    with pytest.raises(MissionError, match=r"no list element 2 here \(2 elements\)"):
        apply_overrides(data, ["aircraft[2].id=3"])
    with pytest.raises(MissionError, match="empty key"):
        apply_overrides(data, ["=3"])


def test_libyaml_reads_every_shipped_mission_as_the_python_parser_does():
    """The mission loader takes libyaml's parser when PyYAML has it: the same data as the
    pure-Python parser for every shipped mission (NaN compared as NaN)."""
    import math

    import yaml

    from cpf_guidance.mission.load import _YAML_LOADER
    from cpf_guidance.resources import mission_configs_root

    def same(a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a == b or (math.isnan(a) and math.isnan(b))
        if isinstance(a, dict):
            return isinstance(b, dict) and a.keys() == b.keys() and all(
                same(a[k], b[k]) for k in a)
        if isinstance(a, list):
            return isinstance(b, list) and len(a) == len(b) and all(map(same, a, b))
        return type(a) is type(b) and a == b

    files = sorted(mission_configs_root().glob("*.yaml"))
    assert len(files) >= 10
    for f in files:
        text = f.read_text()
        assert same(yaml.load(text, Loader=_YAML_LOADER), yaml.load(text, Loader=yaml.SafeLoader)), f
