"""The paper's simplified aircraft: a unicycle with first-order autopilot lags (28).

    ṗ_n = v cos ψ,  ṗ_e = v sin ψ,  ψ̇ = g tan φ / v,
    v̇ = −λ_v v + λ_v v_c,  φ̇ = −λ_φ φ + λ_φ φ_c

State x = (north_m, east_m, psi_rad, v_mps, phi_rad); input u = (v_c airspeed command m/s,
φ_c roll command rad). No wind: airspeed and ground speed coincide. Used only for unit tests
and fast studies (MATH.md); the dynamics are a plain function and the model owns no loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cpf_guidance.core.types import G_MPS2

__all__ = ["UnicycleParams", "UnicycleState", "unicycle_rhs", "rk4_step"]


@dataclass(frozen=True, slots=True)
class UnicycleParams:
    lambda_v: float = 15.0  # 1/s
    lambda_phi: float = 15.0  # 1/s
    v_floor_mps: float = 0.5  # ψ̇ is computed with max(v, floor) so a stopped model stays finite


@dataclass(frozen=True, slots=True)
class UnicycleState:
    north_m: float
    east_m: float
    psi_rad: float
    v_mps: float
    phi_rad: float

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.north_m, self.east_m, self.psi_rad, self.v_mps, self.phi_rad)


def unicycle_rhs(x: tuple[float, ...], u: tuple[float, float],
                 p: UnicycleParams) -> tuple[float, ...]:
    """ẋ = f(x, u) of model (28)."""
    _, _, psi, v, phi = x
    vc, phic = u
    return (
        v * math.cos(psi),
        v * math.sin(psi),
        G_MPS2 * math.tan(phi) / max(v, p.v_floor_mps),
        -p.lambda_v * v + p.lambda_v * vc,
        -p.lambda_phi * phi + p.lambda_phi * phic,
    )


def rk4_step(x: tuple[float, ...], u: tuple[float, float], p: UnicycleParams,
             dt: float) -> tuple[float, ...]:
    """One classical Runge-Kutta step of length ``dt`` with ``u`` held."""
    k1 = unicycle_rhs(x, u, p)
    k2 = unicycle_rhs(tuple(a + 0.5 * dt * b for a, b in zip(x, k1)), u, p)
    k3 = unicycle_rhs(tuple(a + 0.5 * dt * b for a, b in zip(x, k2)), u, p)
    k4 = unicycle_rhs(tuple(a + dt * b for a, b in zip(x, k3)), u, p)
    return tuple(a + dt / 6.0 * (b + 2 * c + 2 * d + e)
                 for a, b, c, d, e in zip(x, k1, k2, k3, k4))
