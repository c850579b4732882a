"""Estimation errors: noise level, bias, delay, and the same draws on both roads."""

import math

import numpy as np
import pytest

from cpf_guidance.core.types import VehicleEstimate
from cpf_guidance.vehicles.estimation import Estimator, NoiseSpec, TelemetryEstimator
from cpf_guidance.core.geodesy import tangent_plane
from cpf_guidance.wire.telemetry import TelemetryInput


def truth(k):
    return VehicleEstimate(k * 0.02, 10.0 * k, 0.0, 100.0, 20.0, 0.0, 20.0)


def test_noise_level_bias_and_delay():
    est = Estimator(NoiseSpec(position_m=0.5, bias_n_m=2.0, delay_s=0.1),
                    np.random.default_rng(1), frame_s=0.02)
    out = [est(truth(k)) for k in range(4000)]
    # delay of 5 frames: frame k reports the position of frame k − 5, stamped now
    assert out[100].t_s == truth(100).t_s
    err_n = np.array([o.north_m - truth(k - 5).north_m for k, o in enumerate(out) if k >= 5])
    err_e = np.array([o.east_m for o in out[5:]])
    assert err_n.mean() == pytest.approx(2.0, abs=0.05)  # 3σ/√4000 ≈ 0.024
    assert err_e.std() == pytest.approx(0.5, rel=0.05)


def test_both_estimators_draw_the_same_errors():
    """The direct road's Estimator and the stand-in's TelemetryEstimator, from the same seed,
    move north/east by the same amounts (1e-6 m: the stand-in's goes through lat/lon)."""
    spec = NoiseSpec(position_m=1.0, velocity_mps=0.2)
    a = Estimator(spec, np.random.default_rng(7), 0.02)
    b = TelemetryEstimator(spec, np.random.default_rng(7), 0.02, 38.7, -9.1, 50.0)
    for k in range(50):
        t = truth(k)
        ti = TelemetryInput(t_us=k * 20_000, lat_deg=38.7, lon_deg=-9.1, alt_msl_m=150.0,
                            rel_alt_m=100.0, vn_mps=20.0, ve_mps=0.0, vd_mps=0.0, roll_rad=0.0,
                            pitch_rad=0.0, yaw_rad=0.0, airspeed_mps=20.0, north_m=0.0,
                            east_m=0.0)
        ea, eb = a(t), b(ti)
        n, e, _ = tangent_plane(38.7, -9.1, 50.0).geodetic_to_local(eb.lat_deg, eb.lon_deg, 50.0)
        assert (n, e) == pytest.approx((ea.north_m - t.north_m, ea.east_m), abs=1e-6)
        assert eb.vn_mps == pytest.approx(ea.vn_mps, abs=1e-12)
    assert not math.isclose(ea.east_m, 0.0)


def test_block_draws_are_the_per_frame_draws():
    """NormalDraws gives each frame the six normals of one standard_normal(6) call, across
    several blocks, bit for bit."""
    from cpf_guidance.seeding import rng
    from cpf_guidance.vehicles.estimation import NormalDraws

    per_frame, draws = rng(11, 2, "estimation"), NormalDraws(rng(11, 2, "estimation"))
    frames = 3 * NormalDraws.BLOCK_FRAMES + 5
    for _ in range(frames):
        assert draws.six() == per_frame.standard_normal(6).tolist()
