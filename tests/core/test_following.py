"""Path-following law (Theorem 1): error dynamics, V̇ ≤ 0 away from the ball, commands."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from cpf_guidance.core.following import (
    Feedforward, FollowingGains, airspeed_for_groundspeed, error_rate, following_law,
    lyapunov_rate, path_error, roll_from_turn_rate, ultimate_bound,
)
from cpf_guidance.core.paths import OffsetPath, circle

finite = st.floats(-200.0, 200.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi)


def test_error_dynamics_match_a_finite_difference_of_the_definition():
    """ė from error_rate equals d/dt of e = Rᵀ(p − p_d(γ)) + ε along the unicycle motion
    (tolerance 1e-5 m/s with a 1e-6 s central difference)."""
    path = OffsetPath(circle(0.0, 0.0, 120.0), 15.0)
    eps = (12.0, 3.0)
    x, y, psi, v, w, gamma, gdot = 40.0, -80.0, 0.7, 18.0, 0.12, 30.0, 19.0

    def e_at(t):
        return path_error(x + v * math.cos(psi) * t, y + v * math.sin(psi) * t, psi + w * t,
                          path.position(gamma + gdot * t), *eps)

    h = 1e-6
    fd = [(a - b) / (2 * h) for a, b in zip(e_at(h), e_at(-h))]
    de = error_rate(e_at(0.0), (v, w), psi, path.derivative(gamma), gdot, *eps)
    assert de == pytest.approx(fd, abs=1e-5)


def test_law_inverts_delta():
    """Δu equals −K_p e + Rᵀ p_d' v_ff exactly (1e-12)."""
    g = FollowingGains(10.0, -2.0, 0.4, 0.7)
    e, psi, dpd, vff = (3.0, -4.0), 0.3, (0.6, 0.8), 17.0
    v, w = following_law(*e, psi, dpd, vff, g)
    c, s = math.cos(psi), math.sin(psi)
    target = (-0.4 * e[0] + (c * dpd[0] + s * dpd[1]) * vff,
              -0.7 * e[1] + (-s * dpd[0] + c * dpd[1]) * vff)
    assert (v - g.eps2_m * w, g.eps1_m * w) == pytest.approx(target, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(e1=finite, e2=finite, n1=st.floats(-1, 1), n2=st.floats(-1, 1), psi=angle,
       tang=angle, vr=st.floats(-3, 3), kp1=st.floats(0.05, 3), kp2=st.floats(0.05, 3),
       ff=st.sampled_from(list(Feedforward)))
def test_lyapunov_rate_nonpositive_outside_the_ball(e1, e2, n1, n2, psi, tang, vr, kp1, kp2, ff):
    """V̇ ≤ 0 whenever |e| is outside the ball of Theorem 1 (noise |ẽ| ≤ 1 m, |v_r| ≤ 3)."""
    gains = FollowingGains(15.0, 0.0, kp1, kp2, ff)
    dpd = (math.cos(tang), math.sin(tang))
    noise = math.hypot(n1, n2)
    radius = ultimate_bound(noise, 1.0, vr, gains)
    e = (e1, e2)
    if math.hypot(*e) <= radius * (1 + 1e-9) + 1e-9:
        return
    vdot = lyapunov_rate(e, (e1 + n1, e2 + n2), psi, dpd, 18.0, vr, gains)
    assert vdot <= 1e-9 * (1 + math.hypot(*e) ** 2)


def test_full_feedforward_gives_exact_exponential_decay():
    gains = FollowingGains(15.0, 0.0, 0.5, 0.25, Feedforward.FULL)
    e = (4.0, -3.0)
    vdot = lyapunov_rate(e, e, 0.2, (1.0, 0.0), 18.0, 1.5, gains)
    assert vdot == pytest.approx(-(0.5 * 16 + 0.25 * 9), rel=1e-12)


def test_roll_from_turn_rate_and_wind():
    # a standard-rate turn at 20 m/s: ω = g tan φ / v
    phi = roll_from_turn_rate(20.0, 0.3)
    assert math.tan(phi) == pytest.approx(20.0 * 0.3 / 9.80665, rel=1e-12)
    assert roll_from_turn_rate(20.0, -0.3) == pytest.approx(-phi)
    # 5 m/s of headwind on a northbound course costs 5 m/s of airspeed
    assert airspeed_for_groundspeed(18.0, 0.0, -5.0, 0.0) == pytest.approx(23.0)
    # a crosswind adds in quadrature
    assert airspeed_for_groundspeed(12.0, 0.0, 0.0, 5.0) == pytest.approx(13.0)


def test_error_sign_conventions():
    """An aircraft to the right of its target has e2 > 0 and is turned left (ω < 0)."""
    g = FollowingGains(10.0, 0.0, 1.0, 1.0)
    e1, e2 = path_error(0.0, 5.0, 0.0, (0.0, 0.0), 10.0, 0.0)
    assert (e1, e2) == (10.0, 5.0)
    _, w = following_law(e1, e2, 0.0, (1.0, 0.0), 10.0, g)
    assert w < 0
