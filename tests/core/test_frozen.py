"""core.frozen.builder: the same objects as the dataclass's own constructor, still frozen."""

from __future__ import annotations

import dataclasses
import math

import pytest

from cpf_guidance.core.frozen import builder
from cpf_guidance.core.types import VehicleEstimate
from cpf_guidance.wire.telemetry import GlobalPositionInt, TelemetryInput


def test_builder_equals_the_constructor_with_defaults_and_keywords():
    build = builder(TelemetryInput)
    args = (1234, 45.1, 7.2, 300.5, 100.25, 20.0, -1.5, 0.25, 0.1, -0.05, math.pi)
    a, b = TelemetryInput(*args, airspeed_mps=21.5), build(*args, airspeed_mps=21.5)
    assert type(b) is TelemetryInput
    assert a == b and hash(a) == hash(b)
    assert [getattr(b, f.name) for f in dataclasses.fields(b)] == \
        [getattr(a, f.name) for f in dataclasses.fields(a)]
    assert b.throttle_frac == 0.0 and b.airspeed_mps == 21.5  # a default, a keyword
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.t_us = 0
    with pytest.raises(TypeError):
        build(1, 2.0)  # missing fields, as the constructor
    assert builder(TelemetryInput) is build  # compiled once


def test_builder_of_other_types():
    g = GlobalPositionInt(1, 2, 3, 4, 5, -6, 7, -8, 9)
    assert builder(GlobalPositionInt)(1, 2, 3, 4, 5, -6, 7, -8, 9) == g
    e = VehicleEstimate(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
    assert builder(VehicleEstimate)(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0) == e


def test_builder_of_a_subclass_sets_the_base_slots():
    @dataclasses.dataclass(frozen=True, slots=True)
    class Base:
        x: int
        y: float = 2.0

    @dataclasses.dataclass(frozen=True, slots=True)
    class Child(Base):
        z: str = "z"

    assert builder(Child)(1) == Child(1)
    assert builder(Child)(1, 3.0, "w") == Child(1, 3.0, "w")


def test_builder_refuses_what_it_cannot_build_the_same():
    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        x: int

    @dataclasses.dataclass(slots=True)
    class NotFrozen:
        x: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class Checked:
        x: int

        def __post_init__(self) -> None:
            if self.x < 0:
                raise ValueError("x")

    @dataclasses.dataclass(frozen=True, slots=True)
    class Factory:
        x: list = dataclasses.field(default_factory=list)

    @dataclasses.dataclass(frozen=True, slots=True)
    class OwnInit:
        x: int

        def __init__(self, x: int) -> None:
            object.__setattr__(self, "x", abs(x))

    for cls in (NoSlots, NotFrozen, Checked, Factory, OwnInit):
        with pytest.raises(TypeError):
            builder(cls)
