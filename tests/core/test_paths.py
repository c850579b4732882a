"""Every path type passes the one conformance check; geometry facts of the builders."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from cpf_guidance.core.paths import (
    Arc, CompositePath, Line, OffsetPath, PathError, check_conformance, circle, lawnmower,
    offset_margin, racetrack,
)

PATHS = {
    "line": Line(10.0, -5.0, math.radians(30.0)),
    "finite line": Line(0.0, 0.0, 1.0, length_m=50.0),
    "right arc": Arc(0.0, 0.0, 80.0, 0.3, 2.0),
    "left arc": Arc(5.0, 5.0, 40.0, -1.0, -1.5),
    "circle cw": circle(0.0, 0.0, 150.0),
    "circle ccw": circle(100.0, 0.0, 60.0, clockwise=False),
    "racetrack": racetrack(0.0, 0.0, math.radians(45.0), 400.0, 120.0),
    "racetrack ccw": racetrack(0.0, 0.0, 0.0, 300.0, 100.0, clockwise=False),
    "lawnmower": lawnmower(0.0, 0.0, 0.0, 500.0, 120.0, 4),
    "offset circle outside": OffsetPath(circle(0.0, 0.0, 150.0), -40.0),
    "offset circle inside": OffsetPath(circle(0.0, 0.0, 150.0), 40.0),
    "offset racetrack": OffsetPath(racetrack(0.0, 0.0, 0.0, 400.0, 120.0), 30.0),
    "offset lawnmower": OffsetPath(lawnmower(0.0, 0.0, 0.5, 500.0, 120.0, 3), 20.0),
}


@pytest.mark.parametrize("name", sorted(PATHS))
def test_conformance_on_a_grid(name):
    path = PATHS[name]
    length = path.length_m if math.isfinite(path.length_m) else 500.0
    gammas = [length * k / 97.0 - 20.0 for k in range(120)]
    assert check_conformance(path, gammas) == []


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(sorted(PATHS)), gamma=st.floats(-100.0, 3000.0))
def test_conformance_at_random_parameters(name, gamma):
    assert check_conformance(PATHS[name], [gamma]) == []


def test_conformance_check_catches_a_broken_path():
    class Broken(Line):
        def derivative(self, gamma):
            return (2.0, 0.0)  # not a unit tangent, not along the heading for heading ≠ 0

    problems = check_conformance(Broken(0.0, 0.0, 0.7), [0.0, 1.0])
    assert problems and "expected 1.0" in problems[0]


def test_closed_paths_repeat():
    for name in ("circle cw", "racetrack", "racetrack ccw"):
        p = PATHS[name]
        assert p.closed
        for g in (0.0, 17.0, 333.0):
            a, b = p.position(g), p.position(g + p.length_m)
            assert math.dist(a, b) < 1e-6, name


def test_racetrack_length_and_lawnmower_geometry():
    rt = racetrack(0.0, 0.0, 0.0, 400.0, 120.0)
    assert rt.length_m == pytest.approx(2 * 400.0 + 2 * math.pi * 120.0, rel=1e-12)
    lm = lawnmower(0.0, 0.0, 0.0, 500.0, 100.0, 3)
    assert not lm.closed
    # legs alternate direction and are spacing apart
    n, e = lm.position(lm.length_m)
    assert (n, e) == pytest.approx((500.0, 200.0), abs=1e-9)
    # beyond the end it goes straight on
    assert lm.position(lm.length_m + 10.0) == pytest.approx((510.0, 200.0), abs=1e-9)


def test_offset_inside_a_turn_is_refused():
    with pytest.raises(PathError, match="inside a turn"):
        OffsetPath(circle(0.0, 0.0, 50.0), 60.0)
    with pytest.raises(PathError, match="inside a turn"):
        OffsetPath(lawnmower(0.0, 0.0, 0.0, 500.0, 100.0, 3), 55.0)
    assert offset_margin(circle(0.0, 0.0, 50.0), -60.0) == pytest.approx(2.2)


def test_offset_speed_factor_on_circles():
    outer = OffsetPath(circle(0.0, 0.0, 100.0), -50.0)
    dn, de = outer.derivative(10.0)
    assert math.hypot(dn, de) == pytest.approx(1.5, rel=1e-12)
    assert math.dist(outer.position(0.0), (0.0, 0.0)) == pytest.approx(150.0)


def test_composite_rejects_a_kink_and_a_gap():
    with pytest.raises(PathError, match="tangent jumps"):
        CompositePath((Line(0, 0, 0.0, 10.0), Line(10, 0, 0.5, 10.0)))
    with pytest.raises(PathError, match="gap"):
        CompositePath((Line(0, 0, 0.0, 10.0), Line(11, 0, 0.0, 10.0)))


def test_cross_track_sign_and_window():
    path = OffsetPath(Line(0.0, 0.0, 0.0), 10.0)  # the line east = 10, heading north
    xt, g = path.cross_track(50.0, 13.0, 40.0)
    assert xt == pytest.approx(3.0) and g == pytest.approx(50.0)
    lm = OffsetPath(lawnmower(0.0, 0.0, 0.0, 500.0, 100.0, 3), 0.0)
    # a point 45 m right of the first leg is nearer the first leg than the second
    xt, g = lm.cross_track(250.0, 45.0, 250.0, window_m=300.0)
    assert xt == pytest.approx(45.0) and g == pytest.approx(250.0)


class _Wavy:
    """A path of no built-in type (a reference the offset path reaches only through the
    Path protocol)."""

    length_m = math.inf
    closed = False

    def position(self, gamma):
        return (gamma, 0.0)

    def derivative(self, gamma):
        return (1.0, 0.0)

    def heading(self, gamma):
        return 0.0

    def curvature(self, gamma):
        return 0.0

    def nearest(self, north_m, east_m, hint=0.0, window_m=math.inf):
        return north_m


OFFSETS = {
    **{f"{name} +25": OffsetPath(PATHS[name], 25.0) for name in (
        "line", "finite line", "right arc", "circle cw", "racetrack", "lawnmower")},
    **{f"{name} -35": OffsetPath(PATHS[name], -35.0) for name in (
        "line", "left arc", "circle ccw", "racetrack ccw", "lawnmower")},
    "generic reference": OffsetPath(_Wavy(), 12.0),
}


@pytest.mark.parametrize("name", sorted(OFFSETS))
def test_position_derivative_is_position_and_derivative_bit_for_bit(name):
    """The one-call form of the guidance's hot path gives exactly (position, derivative),
    compared as floats with ==, at γ before, inside, across joints of and beyond a path, and
    over several laps of a closed one."""
    path = OFFSETS[name]
    length = path.length_m if math.isfinite(path.length_m) else 1000.0
    gammas = [-250.0, -1e-9, 0.0, 1e-9, 3.7, length / 3.0, length - 1e-9, length,
              length + 17.25, 3.5 * length + 0.1]
    if isinstance(path.reference, CompositePath):
        gammas += list(path.reference._starts)  # the joints themselves
    for g in gammas:
        got = path.position_derivative(g)
        assert got == (path.position(g), path.derivative(g)), g
