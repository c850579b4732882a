"""The Lyapunov path-following law (Section II, Theorem 1) and its turn into autopilot commands.

Equations (MATH.md; paper equation numbers in brackets):
- error            e = Rᵀ(ψ) (p − p_d(γ)) + ε                       (the paper prints "− ε")
- error dynamics   ė = −S(ω) e + Δ u − Rᵀ(ψ) ∂p_d/∂γ · γ̇,   Δ = [[1, −ε2], [0, ε1]]
- law              u = [v_f, ω]ᵀ = Δ⁻¹ (−K_p ê + Rᵀ(ψ) ∂p_d/∂γ · v_ff)          (6)
  with v_ff = v_d (the paper's form: the coordination correction v_r enters as an ISS input)
  or v_ff = v_d + v_r (full feed-forward: ė = −S e − K_p ê exactly when ê = e).
- roll             φ_r = atan2(v_f ω, g), then clipped to the bank limit; v_f clipped to the
  airspeed envelope (after the wind correction, see :func:`airspeed_for_groundspeed`).

R(ψ) = [[cos ψ, −sin ψ], [sin ψ, cos ψ]] maps body (forward, right) to (north, east);
positive ω turns right. With V = ½ eᵀe and ê = e + ẽ:
    V̇ = −eᵀ K_p e − eᵀ K_p ẽ − eᵀ Rᵀ ∂p_d/∂γ (γ̇ − v_ff),
so V̇ ≤ 0 whenever |e| ≥ (‖K_p‖ |ẽ| + |∂p_d/∂γ| |γ̇ − v_ff|) / λ_min(K_p): the ball of
Theorem 1, :func:`ultimate_bound`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from cpf_guidance.core.types import G_MPS2

__all__ = [
    "Feedforward",
    "FollowingGains",
    "path_error",
    "path_error_rot",
    "following_law",
    "following_law_rot",
    "error_rate",
    "lyapunov_rate",
    "ultimate_bound",
    "roll_from_turn_rate",
    "airspeed_for_groundspeed",
    "airspeed_for_groundspeed_rot",
]


class Feedforward(enum.Enum):
    """Which γ̇ the law feeds forward."""

    PAPER = "paper"  # v_d only (eq. 6 as printed)
    FULL = "full"  # v_d + v_r


@dataclass(frozen=True, slots=True)
class FollowingGains:
    """Gains of the law. ``eps1_m`` ≠ 0 (Remark 3); K_p = diag(kp1, kp2) in 1/s."""

    eps1_m: float
    eps2_m: float
    kp1: float
    kp2: float
    feedforward: Feedforward = Feedforward.FULL

    def __post_init__(self) -> None:
        if self.eps1_m == 0.0:
            raise ValueError("eps1_m must be non-zero (Remark 3: Δ is singular otherwise)")
        if not (self.kp1 > 0.0 and self.kp2 > 0.0):
            raise ValueError("K_p must be positive definite (kp1, kp2 > 0)")


def path_error(north_m: float, east_m: float, psi_rad: float, pd: tuple[float, float],
               eps1_m: float, eps2_m: float) -> tuple[float, float]:
    """e = Rᵀ(ψ)(p − p_d) + ε, in the body frame (forward, right), m."""
    return path_error_rot(north_m, east_m, math.cos(psi_rad), math.sin(psi_rad), pd,
                          eps1_m, eps2_m)


def path_error_rot(north_m: float, east_m: float, cos_psi: float, sin_psi: float,
                   pd: tuple[float, float], eps1_m: float, eps2_m: float) -> tuple[float, float]:
    """:func:`path_error` with R(ψ) given by (cos ψ, sin ψ), for a caller that already has
    them (the same floating-point operations, so the same result bit for bit)."""
    dn, de = north_m - pd[0], east_m - pd[1]
    c, s = cos_psi, sin_psi
    return (c * dn + s * de + eps1_m, -s * dn + c * de + eps2_m)


def following_law(e1_m: float, e2_m: float, psi_rad: float, dpd: tuple[float, float],
                  v_ff: float, gains: FollowingGains) -> tuple[float, float]:
    """u = Δ⁻¹ (−K_p ê + Rᵀ(ψ) ∂p_d/∂γ · v_ff) → (v_f m/s, ω rad/s). ``e`` is the estimate ê."""
    return following_law_rot(e1_m, e2_m, math.cos(psi_rad), math.sin(psi_rad), dpd, v_ff, gains)


def following_law_rot(e1_m: float, e2_m: float, cos_psi: float, sin_psi: float,
                      dpd: tuple[float, float], v_ff: float,
                      gains: FollowingGains) -> tuple[float, float]:
    """:func:`following_law` with R(ψ) given by (cos ψ, sin ψ) (bit for bit the same)."""
    c, s = cos_psi, sin_psi
    w1 = (c * dpd[0] + s * dpd[1]) * v_ff
    w2 = (-s * dpd[0] + c * dpd[1]) * v_ff
    a1 = -gains.kp1 * e1_m + w1
    a2 = -gains.kp2 * e2_m + w2
    omega = a2 / gains.eps1_m
    return (a1 + gains.eps2_m * omega, omega)


def error_rate(e: tuple[float, float], u: tuple[float, float], psi_rad: float,
               dpd: tuple[float, float], gamma_dot: float, eps1_m: float,
               eps2_m: float) -> tuple[float, float]:
    """ė = −S(ω) e + Δ u − Rᵀ(ψ) ∂p_d/∂γ · γ̇ (the true error dynamics)."""
    v, w = u
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    t1 = c * dpd[0] + s * dpd[1]
    t2 = -s * dpd[0] + c * dpd[1]
    # −S(ω) e = [ω e2, −ω e1]
    return (w * e[1] + v - eps2_m * w - t1 * gamma_dot,
            -w * e[0] + eps1_m * w - t2 * gamma_dot)


def lyapunov_rate(e: tuple[float, float], e_hat: tuple[float, float], psi_rad: float,
                  dpd: tuple[float, float], v_d: float, v_r: float,
                  gains: FollowingGains) -> float:
    """V̇ = eᵀ ė for V = ½|e|², with the law applied to the estimate ``e_hat``."""
    v_ff = v_d + (v_r if gains.feedforward is Feedforward.FULL else 0.0)
    u = following_law(e_hat[0], e_hat[1], psi_rad, dpd, v_ff, gains)
    de = error_rate(e, u, psi_rad, dpd, v_d + v_r, gains.eps1_m, gains.eps2_m)
    return e[0] * de[0] + e[1] * de[1]


def ultimate_bound(noise_m: float, dpd_norm: float, v_r: float, gains: FollowingGains) -> float:
    """Radius of the ball of Theorem 1 outside which V̇ ≤ 0: (‖K_p‖|ẽ| + |∂p_d/∂γ||γ̇ − v_ff|)
    / λ_min(K_p), with |ẽ| ≤ ``noise_m``."""
    kmax, kmin = max(gains.kp1, gains.kp2), min(gains.kp1, gains.kp2)
    mismatch = 0.0 if gains.feedforward is Feedforward.FULL else abs(v_r)
    return (kmax * noise_m + dpd_norm * mismatch) / kmin


def roll_from_turn_rate(speed_mps: float, turn_rate_rps: float) -> float:
    """φ = atan2(v ω, g): the bank of a coordinated turn at rate ω and speed v."""
    return math.atan2(speed_mps * turn_rate_rps, G_MPS2)


def airspeed_for_groundspeed(groundspeed_mps: float, course_rad: float, wind_n_mps: float,
                             wind_e_mps: float) -> float:
    """The airspeed that gives ``groundspeed_mps`` along ``course_rad`` in the given wind
    (air velocity = ground velocity − wind)."""
    return airspeed_for_groundspeed_rot(groundspeed_mps, math.cos(course_rad),
                                        math.sin(course_rad), wind_n_mps, wind_e_mps)


def airspeed_for_groundspeed_rot(groundspeed_mps: float, cos_course: float, sin_course: float,
                                 wind_n_mps: float, wind_e_mps: float) -> float:
    """:func:`airspeed_for_groundspeed` with the course given by its cosine and sine (bit for
    bit the same)."""
    an = groundspeed_mps * cos_course - wind_n_mps
    ae = groundspeed_mps * sin_course - wind_e_mps
    return math.hypot(an, ae)
