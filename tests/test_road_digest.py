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

import pytest

from cpf_guidance.mission import load_mission
from cpf_guidance.session.inprocess import run_inprocess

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
    "paper_fig3_autopilot": "6592e525bb327543d01fde3d392b0088c7d2c7ff4b031543f51862800f7cd32d",
    "default_turbulence_jsbsim": "df39e5ad62565a4017959ad92022fbfee7a017bfa3d5528e373691ec0d8bcb97",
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


# ------------------------------------------------------------------------------------------
# quantize: the batched float32 rounding against the value-by-value one it replaced
# ------------------------------------------------------------------------------------------
def _quantize_reference(state, unix_epoch_us=None):
    """telemetry.quantize as it was written before the batching (one f32 per value)."""
    import math

    from cpf_guidance.wire.telemetry import (
        _I16, _I32, Attitude, GlobalPositionInt, LocalPositionNed, SystemTime,
        TelemetryFrame, VfrHud, Wind, _trunc_int, _wrap_pi, f32, yaw_sensor_cd,
    )

    boot_ms = (state.t_us // 1000) % (2**32)
    yaw_cd = yaw_sensor_cd(state.yaw_rad)
    alt_cm = _trunc_int(state.alt_msl_m * 100.0, *_I32)
    gpi = GlobalPositionInt(
        time_boot_ms=boot_ms, lat=_trunc_int(round(state.lat_deg * 1e7), *_I32),
        lon=_trunc_int(round(state.lon_deg * 1e7), *_I32), alt=_trunc_int(alt_cm * 10.0, *_I32),
        relative_alt=_trunc_int(f32(f32(state.rel_alt_m) * 1000.0), *_I32),
        vx=_trunc_int(f32(f32(state.vn_mps) * 100.0), *_I16),
        vy=_trunc_int(f32(f32(state.ve_mps) * 100.0), *_I16),
        vz=_trunc_int(f32(f32(state.vd_mps) * 100.0), *_I16), hdg=yaw_cd)
    lpn = LocalPositionNed(boot_ms, f32(state.north_m), f32(state.east_m), f32(state.down_m),
                           f32(state.vn_mps), f32(state.ve_mps), f32(state.vd_mps))
    att = Attitude(boot_ms, f32(state.roll_rad), f32(state.pitch_rad),
                   f32(_wrap_pi(state.yaw_rad)), f32(state.p_radps), f32(state.q_radps),
                   f32(state.r_radps))
    hud = VfrHud(f32(state.airspeed_mps), f32(state.groundspeed_mps), (yaw_cd // 100) % 360,
                 _trunc_int(state.throttle_frac * 100.0, 0, 100), f32(alt_cm * 0.01),
                 f32(-state.vd_mps))
    wn, we, wd = state.wind_n_mps, state.wind_e_mps, state.wind_d_mps
    wind = Wind(f32(math.degrees(math.atan2(-we, -wn))),
                f32(math.sqrt(wn * wn + we * we + wd * wd)), f32(wd))
    systime = SystemTime(0 if unix_epoch_us is None else unix_epoch_us + state.t_us, boot_ms)
    return TelemetryFrame(gpi, lpn, att, hud, wind, systime)


def _same_bits(a, b) -> bool:
    import dataclasses
    import math

    for x, y in zip(dataclasses.astuple(a), dataclasses.astuple(b), strict=True):
        if isinstance(x, float) or isinstance(y, float):
            if not (float(x).hex() == float(y).hex() or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


def test_batched_quantize_equals_value_by_value():
    """Random states over wide ranges, plus values beyond float32 (±inf), inf and NaN."""
    import dataclasses

    import numpy as np

    from cpf_guidance.wire.telemetry import TelemetryInput, quantize

    rng = np.random.default_rng(7)
    names = [f.name for f in dataclasses.fields(TelemetryInput)][1:]
    specials = [0.0, -0.0, 1e-45, 3.4e38, 3.5e38, -1e39, 1e300, float("inf"),
                -float("inf"), float("nan")]
    for k in range(3000):
        scale = 10.0 ** rng.uniform(-3, 6, len(names))
        vals = (rng.standard_normal(len(names)) * scale).tolist()
        if k % 3 == 0:
            for j in rng.choice(len(names), 3, replace=False):
                vals[j] = specials[rng.integers(len(specials))]
        s = TelemetryInput(int(rng.integers(0, 2**40)), *vals)
        epoch = None if k % 2 else 1_700_000_000_000_000
        try:
            ref = _quantize_reference(s, epoch)
        except (OverflowError, ValueError) as exc:  # e.g. a non-finite latitude
            with pytest.raises(type(exc)):
                quantize(s, epoch)
            continue
        assert _same_bits_frame(quantize(s, epoch), ref), s


def _same_bits_frame(a, b) -> bool:
    return all(_same_bits(x, y) for x, y in zip(a.parts(), b.parts(), strict=True))
