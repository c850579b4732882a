"""The autopilot road's numbers, pinned: events and trajectories bit for bit.

The in-process autopilot road (stand-in → MAVLink telemetry → companion core → commands
through bytes) is the reference the multi-process SITL must reproduce exactly, so a change
that is meant to make it faster must not move a single bit. These digests were taken before
the road was optimized (telemetry.quantize batching, cheaper message construction,
estimation draws as Python floats); they hash every logged value (float.hex) and every
event of a short run. A legitimate change of the road's semantics changes them: then
regenerate with ``python tests/test_road_digest.py`` and say why in the commit.
"""

from __future__ import annotations

import hashlib
import sys

from cpf_guidance.mission import load_mission
from cpf_guidance.simulate import run_inprocess

CASES = {
    # unicycle on the autopilot road, with every estimation error on
    "paper_fig3_autopilot": ("mission_configs/paper_fig3.yaml", None, [
        "session.duration_s=4", "coordination.mu_m=0.01",
        "environment.noise={position_m: 0.3, velocity_mps: 0.1, attitude_deg: 0.3, "
        "airspeed_mps: 0.2, position_bias_m: [0.5, -0.2]}"]),
    # JSBSim default mission in turbulence and wind
    "default_turbulence_jsbsim": ("mission_configs/default_turbulence.yaml", "jsbsim",
                                  ["session.duration_s=6"]),
}

DIGESTS = {
    "paper_fig3_autopilot": "81648c0aaa1c847857157210acc3008508201518b6459aa672f95a43f8315dd0",
    "default_turbulence_jsbsim": "091fa385bc657483edfe3ddfe01ae205024a91d4b4d791f9cf90a3ad2e264170",
}


def road_digest(path: str, model: str | None, sets: list[str]) -> str:
    m = load_mission(path, sets)
    _, log = run_inprocess(m, model, None, plots=False, road="autopilot")
    h = hashlib.sha256()
    for aid in sorted(log.rows):
        for row in log.rows[aid]:
            h.update(repr([(k, float(v).hex()) for k, v in sorted(row.items())]).encode())
        for e in log.events[aid]:
            h.update(repr([float(e.t_s).hex(), int(e.kind), float(e.q_m).hex(),
                           float(e.vr_mps).hex(), float(e.theta_m).hex()]).encode())
    return h.hexdigest()


def test_autopilot_road_numbers_are_unchanged():
    for name, (path, model, sets) in CASES.items():
        assert road_digest(path, model, sets) == DIGESTS[name], name


if __name__ == "__main__":
    for name, (path, model, sets) in CASES.items():
        print(f'    "{name}": "{road_digest(path, model, sets)}",', file=sys.stdout)
