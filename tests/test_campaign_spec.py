"""Campaign files and their expansion into runs: no Dask here (fast)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from cpf_guidance.campaign.expand import plan_campaign, run_key
from cpf_guidance.campaign.results import FIGURES, flatten_summary
from cpf_guidance.campaign.spec import CampaignError, load_campaign
from cpf_guidance.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "mission_configs" / "paper_fig3.yaml"

pytestmark = pytest.mark.timeout(60)


def write(tmp_path: Path, doc: dict, name: str = "c.yaml") -> Path:
    doc = {"name": "t", "mission": str(PAPER), **doc}
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def problems(tmp_path: Path, doc: dict) -> dict[str, str]:
    with pytest.raises(CampaignError) as info:
        plan_campaign(load_campaign(write(tmp_path, doc)))
    return {p.field: p.reason for p in info.value.problems}


def test_unknown_keys_and_bad_draws_name_the_field(tmp_path):
    got = problems(tmp_path, {
        "repetitons": 3,
        "random": {"samples": 2, "parameters": {
            "network.loss": {"uniform": [0.5, 0.1]},
            "network.delay_s": {"unifrom": [0, 1]},
            "seed": {"uniform": [0, 1], "choice": [1, 2]}}},
    })
    assert "did you mean 'repetitions'" in got["repetitons"]
    assert "low < high" in got["random.parameters[network.loss]"]
    assert "did you mean 'uniform'" in got["random.parameters[network.delay_s].unifrom"]
    assert "exactly one of" in got["random.parameters[seed]"]


def test_missing_mission_file_is_reported(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("name: t\nmission: nowhere.yaml\n")
    with pytest.raises(CampaignError) as info:
        load_campaign(p)
    assert info.value.problems[0].field == "mission"
    assert "relative to the campaign file" in info.value.problems[0].reason


def test_bad_parameter_value_names_the_parameter_before_anything_runs(tmp_path):
    got = problems(tmp_path, {"grid": {"coordination.beta": [0.2, 1.5],
                                       "coordination.mu_m": [0.0, -1.0],
                                       "coordination.betta": [0.1]}})
    assert "beta must lie strictly between 0 and 1" in got["grid[coordination.beta] = 1.5"]
    assert "greater than or equal to 0" in got["grid[coordination.mu_m] = -1.0"]
    assert "did you mean 'beta'" in got["grid[coordination.betta] = 0.1"]
    assert "grid[coordination.beta] = 0.2" not in got


def test_conflicting_parameters(tmp_path):
    got = problems(tmp_path, {"set": {"seed": 4}, "grid": {"seed": [1, 2]},
                              "repetitions": 2, "duration_s": 5,
                              "random": {"samples": 1, "parameters": {
                                  "session.duration_s": {"uniform": [1, 2]}}}})
    assert "already set by set[seed]" in got["grid[seed]"]
    assert "repetitions" in got
    assert "duration_s" in got


def test_cli_bad_campaign_exits_2_naming_the_field(tmp_path, capsys):
    p = write(tmp_path, {"grid": {"network.loss": [0.1, 2.0]}})
    assert main(["campaign", str(p), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "grid[network.loss] = 2.0" in err and "less than or equal to 1" in err
    assert not (tmp_path / "o").exists()


def test_expansion_order_draws_and_keys(tmp_path):
    doc = {"duration_s": 2,
           "grid": {"coordination.mode": ["event", "self"], "coordination.mu_m": [0, 1e-3, 0.01]},
           "random": {"seed": 7, "samples": 2, "parameters": {
               "aircraft[1].gamma0_m": {"uniform": [1, 3]},
               "network.delay_s": {"choice": [0.0, 0.02], "weights": [1, 1]}}},
           "repetitions": {"count": 2, "first_seed": 10}}
    plan = plan_campaign(load_campaign(write(tmp_path, doc)))
    assert len(plan.runs) == 2 * 3 * 2 * 2
    assert plan.varied == ("coordination.mode", "coordination.mu_m", "aircraft[1].gamma0_m",
                           "network.delay_s", "rep")
    first = plan.runs[0]
    assert first.params["coordination.mode"] == "event" and first.params["rep"] == 0
    assert first.mission["seed"] == 10 and plan.runs[1].mission["seed"] == 11
    assert first.mission["session"]["duration_s"] == 2
    # '1e-3' (a string to PyYAML) is the number 0.001
    assert plan.runs[4].params["coordination.mu_m"] == 0.001
    assert plan.runs[4].mission["coordination"]["mu_m"] == 0.001
    # common random numbers: draw s is the same at every grid point
    draws = {(r.params["aircraft[1].gamma0_m"], r.params["network.delay_s"]) for r in plan.runs}
    assert len(draws) == 2
    assert all(1 <= r.mission["aircraft"][1]["gamma0_m"] < 3 for r in plan.runs)
    # keys: unique, stable, and a function of what is flown
    keys = [r.key for r in plan.runs]
    assert len(set(keys)) == len(keys)
    again = plan_campaign(load_campaign(write(tmp_path, doc, "again.yaml")))
    assert [r.key for r in again.runs] == keys
    assert run_key(first.mission, "unicycle", "v2") != first.key


def test_adding_a_random_parameter_keeps_the_others_draws(tmp_path):
    one = {"random": {"seed": 3, "samples": 4, "parameters": {
        "aircraft[1].gamma0_m": {"uniform": [1, 3]}}}}
    two = {"random": {"seed": 3, "samples": 4, "parameters": {
        "network.loss": {"uniform": [0, 0.2]}, "aircraft[1].gamma0_m": {"uniform": [1, 3]}}}}
    a = plan_campaign(load_campaign(write(tmp_path, one, "a.yaml")))
    b = plan_campaign(load_campaign(write(tmp_path, two, "b.yaml")))
    assert [r.params["aircraft[1].gamma0_m"] for r in a.runs] == \
        [r.params["aircraft[1].gamma0_m"] for r in b.runs]


def test_team_size_builds_a_team(tmp_path):
    doc = {"grid": {"team_size": [2, 5]},
           "team": {"lateral_spacing_m": 10.0, "gamma0_step_m": 2.0}}
    plan = plan_campaign(load_campaign(write(tmp_path, doc)))
    two, five = plan.runs
    assert [a["id"] for a in two.mission["aircraft"]] == [1, 2]
    assert two.mission["coordination"]["topology"]["edges"] == [[1, 2]]
    ac = five.mission["aircraft"]
    assert [a["id"] for a in ac] == [1, 2, 3, 4, 5]
    assert [a["lateral_m"] for a in ac] == [10.0, 20.0, 30.0, 40.0, 50.0]
    assert [a["gamma0_m"] for a in ac] == [0.0, 2.0, 4.0, 6.0, 8.0]
    assert five.mission["coordination"]["topology"]["edges"] == [[1, 2], [1, 3], [3, 4], [4, 5]]
    got = problems(tmp_path, {"grid": {"team_size": [2]}})
    assert "team" in got
    got = problems(tmp_path, {"grid": {"team_size": [0, 3]}, "team": {"lateral_spacing_m": 5}})
    assert any(k.startswith("grid[team_size] = 0") for k in got)


def test_bundles_set_several_fields_together(tmp_path):
    doc = {"grid": {"turbulence": {
        "none": {"environment.turbulence.model": "none"},
        "severe": {"environment.turbulence.model": "tustin",
                   "environment.turbulence.severity": "severe"}}}}
    plan = plan_campaign(load_campaign(write(tmp_path, doc)))
    assert [r.params["turbulence"] for r in plan.runs] == ["none", "severe"]
    assert plan.runs[1].mission["environment"]["turbulence"] == {
        "model": "tustin", "severity": "severe", "windspeed_20ft_mps": None}
    got = problems(tmp_path, {"grid": {"turbulence": {
        "bad": {"environment.turbulence.severity": "awful"}}}})
    (field, reason), = got.items()
    assert field.startswith("grid[turbulence] = bad") and "severity" in field


def test_duplicates_are_dropped(tmp_path):
    plan = plan_campaign(load_campaign(write(tmp_path, {"grid": {"coordination.mu_m": [0, 0.0]}})))
    assert len(plan.runs) == 1 and plan.duplicates == 1


def test_shipped_paper_sweep_is_valid():
    plan = plan_campaign(load_campaign(ROOT / "campaigns" / "paper_sweep.yaml"))
    assert len(plan.runs) == 3 * 5 * 4 * 4
    assert {r.params["coordination.mode"] for r in plan.runs} == {"periodic", "event", "self"}
    assert {r.model for r in plan.runs} == {"unicycle"}


def test_shipped_default_robustness_is_valid():
    default = ROOT / "mission_configs" / "default.yaml"
    if not default.exists():
        pytest.skip("mission_configs/default.yaml lands with the JSBSim model; "
                    "campaigns/default_robustness.yaml is checked once it is here")
    plan = plan_campaign(load_campaign(ROOT / "campaigns" / "default_robustness.yaml"))
    assert len(plan.runs) == 4 * 4 * 3
    assert {r.model for r in plan.runs} == {"jsbsim"}


def test_flatten_summary_has_every_figure():
    from cpf_guidance.mission import load_mission
    from cpf_guidance.session.inprocess import run_inprocess

    s, _ = run_inprocess(load_mission(PAPER, ["session.duration_s=1"]), plots=False)
    flat = flatten_summary(json.loads(json.dumps(s)))
    assert set(flat) == set(FIGURES)
    assert flat["events_total"] == sum(a["events"] for a in s["aircraft"])
    assert flat["events_max"] == max(a["events"] for a in s["aircraft"])
    assert flat["n_aircraft"] == 3 and flat["coordination"] == "self"
