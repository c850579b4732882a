"""Shared set-up of the JSBSim tests: origin, start states, durations.

Long simulations run with a short default duration; ``CPF_LONG_TESTS=1`` runs them at full
length (e.g. 600 s of turbulence instead of 60 s).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import pytest

from cpf_guidance.mission.airframes import load_airframe
from cpf_guidance.core.geodesy import GeodeticOrigin, StartState
from cpf_guidance.vehicles.jsbsim import JsbsimAircraft

LONG_TESTS = os.environ.get("CPF_LONG_TESTS", "") == "1"

ORIGIN = GeodeticOrigin(lat_deg=47.0, lon_deg=8.0, alt_m=400.0)

#: start altitude above the origin per airframe, m
START_ALT_M = {"cpfuav": 100.0, "c172p": 300.0}


def duration(short_s: float, full_s: float) -> float:
    """The full duration with CPF_LONG_TESTS=1, else the short one."""
    return full_s if LONG_TESTS else short_s


@pytest.fixture
def sim_duration() -> Callable[[float, float], float]:
    """``sim_duration(short_s, full_s)``: the full duration with CPF_LONG_TESTS=1."""
    return duration


@pytest.fixture
def make_aircraft() -> Callable[..., JsbsimAircraft]:
    """Factory: a trimmed, engaged aircraft of an airframe at its cruise speed."""

    def make(name: str, airspeed_mps: float | None = None, seed: int = 0,
             north_m: float = 0.0, east_m: float = 0.0, heading_rad: float = 0.3,
             overrides: dict | None = None, rate_hz: float = 120.0) -> JsbsimAircraft:
        spec = load_airframe(name)
        if overrides:
            spec = spec.with_overrides(overrides)
        v = spec.airspeed_cruise_mps if airspeed_mps is None else airspeed_mps
        start = StartState(north_m, east_m, START_ALT_M[name], heading_rad, v)
        return JsbsimAircraft(spec, start, ORIGIN, rate_hz=rate_hz, seed=seed)

    return make


@pytest.fixture
def origin() -> GeodeticOrigin:
    """The mission origin of the JSBSim tests."""
    return ORIGIN
