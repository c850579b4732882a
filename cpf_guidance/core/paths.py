"""Reference paths parametrized by arc length, and the formation's offset paths.

Conventions (MATH.md): local planar frame x = North, y = East, metres. A path maps its
parameter γ (metres of arc length along the *reference* path) to a point p(γ) = (n, e).
Heading χ(γ) is the direction of the unit tangent t = (cos χ, sin χ), from North, positive
clockwise. The normal is the right-hand normal n = (−sin χ, cos χ) (to the right of the
direction of travel). Signed curvature κ = dχ/dγ is positive in a right turn, so that
dt/dγ = κ n and dn/dγ = −κ t.

A formation path (MATH.md, "Virtual target and formation geometry") is
    p_d,i(γ) = p_ref(γ) + d_i n_ref(γ),   ∂p_d,i/∂γ = t_ref(γ) (1 − κ(γ) d_i),
with d_i the lateral offset (positive to the right). It is valid while 1 − κ d_i > 0 along
the whole path: :func:`offset_margin` gives the smallest value, and
:class:`OffsetPath` refuses an offset inside a turn's radius.

Every path type answers ``position``, ``derivative`` (∂p/∂γ), ``heading``, ``curvature``
(of the reference geometry at γ) and ``nearest`` (the parameter of the closest point near a
hint); :func:`check_conformance` is the one check they all pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence

__all__ = [
    "Path",
    "Line",
    "Arc",
    "CompositePath",
    "OffsetPath",
    "circle",
    "racetrack",
    "lawnmower",
    "offset_margin",
    "check_conformance",
    "PathError",
]

TWO_PI = 2.0 * math.pi


class PathError(ValueError):
    """A path that cannot be built as asked (bad geometry, offset inside a turn)."""


class Path(Protocol):
    """The contract every path satisfies (γ in metres of the reference arc length)."""

    length_m: float  # math.inf for an unbounded path
    closed: bool  # True when p(γ + length) = p(γ)

    def position(self, gamma: float) -> tuple[float, float]: ...

    def derivative(self, gamma: float) -> tuple[float, float]: ...

    def heading(self, gamma: float) -> float: ...

    def curvature(self, gamma: float) -> float: ...

    def nearest(self, north_m: float, east_m: float, hint: float,
                window_m: float = math.inf) -> float: ...


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


@dataclass(frozen=True)
class Line:
    """A straight line through ``start`` with heading ``heading_rad``, unbounded both ways
    unless ``length_m`` is finite (then γ beyond either end continues on the same line)."""

    start_n_m: float
    start_e_m: float
    heading_rad: float
    length_m: float = math.inf
    closed: bool = field(default=False, init=False)

    def position(self, gamma: float) -> tuple[float, float]:
        return (
            self.start_n_m + gamma * math.cos(self.heading_rad),
            self.start_e_m + gamma * math.sin(self.heading_rad),
        )

    def derivative(self, gamma: float) -> tuple[float, float]:
        return (math.cos(self.heading_rad), math.sin(self.heading_rad))

    def heading(self, gamma: float) -> float:
        return self.heading_rad

    def curvature(self, gamma: float) -> float:
        return 0.0

    def nearest(self, north_m: float, east_m: float, hint: float = 0.0,
                window_m: float = math.inf) -> float:
        return (north_m - self.start_n_m) * math.cos(self.heading_rad) + (
            east_m - self.start_e_m
        ) * math.sin(self.heading_rad)

    @property
    def end(self) -> tuple[float, float]:
        return self.position(self.length_m)


@dataclass(frozen=True)
class Arc:
    """A circular arc about ``center`` of ``radius_m``, starting at bearing ``start_bearing_rad``
    (the direction from the centre to the start point, from North), swept by ``sweep_rad``:
    positive sweep turns right (clockwise seen from above), negative left. Beyond its ends,
    γ continues on the same circle (so a full-sweep arc is a circle)."""

    center_n_m: float
    center_e_m: float
    radius_m: float
    start_bearing_rad: float
    sweep_rad: float

    def __post_init__(self) -> None:
        if not self.radius_m > 0.0:
            raise PathError(f"arc radius must be > 0 m, got {self.radius_m}")
        if self.sweep_rad == 0.0:
            raise PathError("arc sweep must be non-zero")

    @property
    def direction(self) -> float:
        """+1 for a right (clockwise) turn, −1 for a left one."""
        return 1.0 if self.sweep_rad > 0.0 else -1.0

    @property
    def length_m(self) -> float:
        return abs(self.sweep_rad) * self.radius_m

    @property
    def closed(self) -> bool:
        return math.isclose(abs(self.sweep_rad), TWO_PI)

    def _bearing(self, gamma: float) -> float:
        return self.start_bearing_rad + self.direction * gamma / self.radius_m

    def position(self, gamma: float) -> tuple[float, float]:
        b = self._bearing(gamma)
        return (
            self.center_n_m + self.radius_m * math.cos(b),
            self.center_e_m + self.radius_m * math.sin(b),
        )

    def heading(self, gamma: float) -> float:
        return _wrap_pi(self._bearing(gamma) + self.direction * math.pi / 2.0)

    def derivative(self, gamma: float) -> tuple[float, float]:
        h = self.heading(gamma)
        return (math.cos(h), math.sin(h))

    def curvature(self, gamma: float) -> float:
        return self.direction / self.radius_m

    def nearest(self, north_m: float, east_m: float, hint: float = 0.0,
                window_m: float = math.inf) -> float:
        """The parameter of the closest point on the circle, the one nearest to ``hint``."""
        b = math.atan2(east_m - self.center_e_m, north_m - self.center_n_m)
        # angle travelled from the start, in the arc's direction, in [0, 2π)
        travelled = ((b - self.start_bearing_rad) * self.direction) % TWO_PI
        g0 = travelled * self.radius_m
        circ = TWO_PI * self.radius_m
        k = round((hint - g0) / circ)
        return g0 + k * circ

    @property
    def end(self) -> tuple[float, float]:
        return self.position(self.length_m)


def circle(center_n_m: float, center_e_m: float, radius_m: float,
           start_bearing_rad: float = math.pi, clockwise: bool = True) -> Arc:
    """A full circle: an :class:`Arc` with a sweep of ±2π (γ keeps going round)."""
    return Arc(center_n_m, center_e_m, radius_m, start_bearing_rad,
               TWO_PI if clockwise else -TWO_PI)


Segment = Line | Arc


@dataclass(frozen=True)
class CompositePath:
    """Lines and arcs joined end to start with a continuous tangent.

    γ runs over the segments in order; a closed composite (end meets start with the same
    heading) repeats with period ``length_m``; an open one continues straight along its first
    and last tangents beyond its ends.
    """

    segments: tuple[Segment, ...]
    tolerance_m: float = 1e-6

    def __post_init__(self) -> None:
        if not self.segments:
            raise PathError("a composite path needs at least one segment")
        for k, seg in enumerate(self.segments):
            if not math.isfinite(seg.length_m):
                raise PathError(f"segment {k}: every segment of a composite path must be finite")
        for k in range(len(self.segments) - 1):
            a, b = self.segments[k], self.segments[k + 1]
            _check_join(a, b, f"segments {k}→{k + 1}", self.tolerance_m)
        starts = [0.0]
        for seg in self.segments:
            starts.append(starts[-1] + seg.length_m)
        object.__setattr__(self, "_starts", tuple(starts))
        first, last = self.segments[0], self.segments[-1]
        end = last.position(last.length_m)
        start = first.position(0.0)
        closed = (math.dist(end, start) <= self.tolerance_m
                  and abs(_wrap_pi(last.heading(last.length_m) - first.heading(0.0))) < 1e-6)
        object.__setattr__(self, "_closed", closed)

    @property
    def length_m(self) -> float:
        return self._starts[-1]  # type: ignore[attr-defined]

    @property
    def closed(self) -> bool:
        return self._closed  # type: ignore[attr-defined]

    def _locate(self, gamma: float) -> tuple[Segment | Line, float]:
        """The segment that holds γ and the local parameter on it."""
        starts: tuple[float, ...] = self._starts  # type: ignore[attr-defined]
        total = starts[-1]
        if self.closed:
            gamma = gamma % total
        elif gamma < 0.0:
            first = self.segments[0]
            n, e = first.position(0.0)
            return Line(n, e, first.heading(0.0)), gamma
        elif gamma >= total:
            last = self.segments[-1]
            n, e = last.position(last.length_m)
            return Line(n, e, last.heading(last.length_m)), gamma - total
        # binary search over the segment starts
        lo, hi = 0, len(self.segments) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if starts[mid] <= gamma:
                lo = mid
            else:
                hi = mid - 1
        return self.segments[lo], gamma - starts[lo]

    def position(self, gamma: float) -> tuple[float, float]:
        seg, s = self._locate(gamma)
        return seg.position(s)

    def derivative(self, gamma: float) -> tuple[float, float]:
        seg, s = self._locate(gamma)
        return seg.derivative(s)

    def heading(self, gamma: float) -> float:
        seg, s = self._locate(gamma)
        return seg.heading(s)

    def curvature(self, gamma: float) -> float:
        seg, s = self._locate(gamma)
        return seg.curvature(s)

    def nearest(self, north_m: float, east_m: float, hint: float = 0.0,
                window_m: float = math.inf) -> float:
        """The parameter of the closest point, searched over the segments (and the straight
        continuations of an open path); only candidates within ``window_m`` of ``hint`` count
        when there are any, so that a survey leg is not confused with its neighbour."""
        starts: tuple[float, ...] = self._starts  # type: ignore[attr-defined]
        total = starts[-1]
        lap = math.floor(hint / total) * total if self.closed else 0.0
        cands: list[float] = []
        for k, seg in enumerate(self.segments):
            s = seg.nearest(north_m, east_m, hint - lap - starts[k])
            cands.append(lap + starts[k] + min(max(s, 0.0), seg.length_m))
        if self.closed:
            cands = [g + round((hint - g) / total) * total for g in cands]
        else:
            first, last = self.segments[0], self.segments[-1]
            before = Line(*first.position(0.0), first.heading(0.0))
            after = Line(*last.position(last.length_m), last.heading(last.length_m))
            cands.append(min(before.nearest(north_m, east_m), 0.0))
            cands.append(total + max(after.nearest(north_m, east_m), 0.0))
        near = [g for g in cands if abs(g - hint) <= window_m] or cands

        def score(g: float) -> tuple[float, float]:
            pn, pe = self.position(g)
            return (round(math.hypot(north_m - pn, east_m - pe), 9), abs(g - hint))

        return min(near, key=score)


def _check_join(a: Segment, b: Segment, where: str, tol: float) -> None:
    end = a.position(a.length_m)
    start = b.position(0.0)
    gap = math.dist(end, start)
    if gap > tol:
        raise PathError(f"{where}: gap of {gap:.3g} m between segments")
    dh = abs(_wrap_pi(a.heading(a.length_m) - b.heading(0.0)))
    if dh > 1e-6:
        raise PathError(f"{where}: tangent jumps by {math.degrees(dh):.3g} deg")


def racetrack(center_n_m: float, center_e_m: float, heading_rad: float, straight_m: float,
              radius_m: float, clockwise: bool = True) -> CompositePath:
    """A closed racetrack: two straights of ``straight_m`` along ``heading_rad`` joined by two
    half circles of ``radius_m``; the first straight is on the left of the centre line for a
    clockwise (right-turning) track, and starts half a straight behind the centre."""
    if straight_m <= 0 or radius_m <= 0:
        raise PathError("racetrack straight and radius must be > 0")
    sgn = 1.0 if clockwise else -1.0
    ch, sh = math.cos(heading_rad), math.sin(heading_rad)
    # right normal of the heading
    rn, re = -sh, ch
    # first straight runs on the side opposite to the turn direction
    n0 = center_n_m - sgn * radius_m * rn - 0.5 * straight_m * ch
    e0 = center_e_m - sgn * radius_m * re - 0.5 * straight_m * sh
    l1 = Line(n0, e0, heading_rad, straight_m)
    en, ee = l1.end
    c1 = (en + sgn * radius_m * rn, ee + sgn * radius_m * re)
    b1 = math.atan2(ee - c1[1], en - c1[0])
    a1 = Arc(c1[0], c1[1], radius_m, b1, sgn * math.pi)
    an, ae = a1.end
    l2 = Line(an, ae, _wrap_pi(heading_rad + math.pi), straight_m)
    en2, ee2 = l2.end
    c2 = (en2 - sgn * radius_m * rn, ee2 - sgn * radius_m * re)
    b2 = math.atan2(ee2 - c2[1], en2 - c2[0])
    a2 = Arc(c2[0], c2[1], radius_m, b2, sgn * math.pi)
    return CompositePath((l1, a1, l2, a2), tolerance_m=1e-6 * max(1.0, straight_m))


def lawnmower(start_n_m: float, start_e_m: float, heading_rad: float, leg_m: float,
              spacing_m: float, legs: int, first_turn_right: bool = True) -> CompositePath:
    """A survey (boustrophedon) pattern: ``legs`` parallel legs of ``leg_m`` along
    ``heading_rad`` and its reverse, ``spacing_m`` apart, joined by half circles of radius
    spacing/2 that alternate right and left. Open: beyond the last leg it continues straight."""
    if legs < 1 or leg_m <= 0 or spacing_m <= 0:
        raise PathError("lawnmower needs legs ≥ 1, leg_m > 0 and spacing_m > 0")
    r = spacing_m / 2.0
    segs: list[Segment] = []
    n, e, h = start_n_m, start_e_m, heading_rad
    right = first_turn_right
    for k in range(legs):
        line = Line(n, e, h, leg_m)
        segs.append(line)
        n, e = line.end
        if k == legs - 1:
            break
        sgn = 1.0 if right else -1.0
        rn, re = -math.sin(h), math.cos(h)
        cn, ce = n + sgn * r * rn, e + sgn * r * re
        arc = Arc(cn, ce, r, math.atan2(e - ce, n - cn), sgn * math.pi)
        segs.append(arc)
        n, e = arc.end
        h = _wrap_pi(h + math.pi)
        right = not right
    return CompositePath(tuple(segs), tolerance_m=1e-6 * max(1.0, leg_m))


def offset_margin(path: Path, lateral_m: float, step_m: float | None = None) -> float:
    """min over the path of 1 − κ(γ) d: must stay > 0 for the offset path to exist."""
    if isinstance(path, Line):
        return 1.0
    if isinstance(path, Arc):
        return 1.0 - path.curvature(0.0) * lateral_m
    if isinstance(path, CompositePath):
        return min(offset_margin(seg, lateral_m) for seg in path.segments)
    # generic path: sample
    step = step_m or 1.0
    length = path.length_m if math.isfinite(path.length_m) else 1000.0
    n = max(2, int(length / step))
    return min(1.0 - path.curvature(k * length / n) * lateral_m for k in range(n + 1))


@dataclass(frozen=True)
class OffsetPath:
    """The path of one aircraft of the formation: ``reference`` displaced by ``lateral_m``
    along its right normal. γ stays the reference path's parameter, so |∂p/∂γ| = 1 − κ d."""

    reference: Path
    lateral_m: float
    min_margin: float = 1e-3

    def __post_init__(self) -> None:
        m = offset_margin(self.reference, self.lateral_m)
        if not m > self.min_margin:
            raise PathError(
                f"lateral offset {self.lateral_m:g} m lies inside a turn of the reference path "
                f"(1 − κ·d reaches {m:.3g}; the turn radius must exceed the offset)"
            )
        # on a line everything but γ·t is constant: the tangent (cos χ, sin χ), d·n and
        # ∂p/∂γ = t (1 − 0·d), computed once, each with the operations of the general case
        line = None
        ref = self.reference
        if type(ref) is Line:
            ch, sh = math.cos(ref.heading_rad), math.sin(ref.heading_rad)
            d = self.lateral_m
            f = 1.0 - ref.curvature(0.0) * d
            line = (ref.start_n_m, ref.start_e_m, ch, sh, d * sh, d * ch, (ch * f, sh * f))
        object.__setattr__(self, "_line", line)

    @property
    def length_m(self) -> float:
        return self.reference.length_m

    @property
    def closed(self) -> bool:
        return self.reference.closed

    def position(self, gamma: float) -> tuple[float, float]:
        n, e = self.reference.position(gamma)
        h = self.reference.heading(gamma)
        return (n - self.lateral_m * math.sin(h), e + self.lateral_m * math.cos(h))

    def derivative(self, gamma: float) -> tuple[float, float]:
        tn, te = self.reference.derivative(gamma)
        f = 1.0 - self.reference.curvature(gamma) * self.lateral_m
        return (tn * f, te * f)

    def position_derivative(self, gamma: float) -> tuple[tuple[float, float],
                                                         tuple[float, float]]:
        """((p_n, p_e), (∂p_n/∂γ, ∂p_e/∂γ)) at γ: :meth:`position` and :meth:`derivative` in one
        call, bit for bit. For lines and arcs (alone or in a composite) the segment is found
        once and its tangent (cos χ, sin χ) computed once: their ``derivative`` is exactly
        that tangent, and a line's position is its start plus γ times it."""
        line = self._line  # type: ignore[attr-defined]
        if line is not None:
            n0, e0, ch, sh, dsh, dch, dpd = line
            return ((n0 + gamma * ch - dsh, e0 + gamma * sh + dch), dpd)
        ref = self.reference
        kind = type(ref)
        if kind is CompositePath:
            seg, s = ref._locate(gamma)
        elif kind is Line or kind is Arc:
            seg, s = ref, gamma
        else:  # a path of another kind: the two calls
            return (self.position(gamma), self.derivative(gamma))
        h = seg.heading(s)
        ch, sh = math.cos(h), math.sin(h)
        if type(seg) is Line:
            n, e = seg.start_n_m + s * ch, seg.start_e_m + s * sh
        else:
            n, e = seg.position(s)
        d = self.lateral_m
        f = 1.0 - seg.curvature(s) * d
        return ((n - d * sh, e + d * ch), (ch * f, sh * f))

    def heading(self, gamma: float) -> float:
        return self.reference.heading(gamma)

    def curvature(self, gamma: float) -> float:
        """Curvature of the offset curve itself: κ / (1 − κ d)."""
        k = self.reference.curvature(gamma)
        return k / (1.0 - k * self.lateral_m)

    def nearest(self, north_m: float, east_m: float, hint: float = 0.0,
                window_m: float = math.inf) -> float:
        # parallel curves share their normals: the closest point on the offset path lies on
        # the normal through the closest point of the reference
        return self.reference.nearest(north_m, east_m, hint, window_m)

    def cross_track(self, north_m: float, east_m: float, hint: float = 0.0,
                    window_m: float = math.inf) -> tuple[float, float]:
        """(signed cross-track error in m, positive right of the path; parameter γ*)."""
        g = self.nearest(north_m, east_m, hint, window_m)
        pn, pe = self.position(g)
        h = self.heading(g)
        return (-(north_m - pn) * math.sin(h) + (east_m - pe) * math.cos(h), g)


def check_conformance(path: Path, gammas: Sequence[float], h: float = 1e-4,
                      tol: float = 1e-5) -> list[str]:
    """The shared check every path type passes; returns the list of violations (empty = ok).

    At each γ: the derivative is finite and points along the heading; the tangent of the
    reference geometry is a unit vector (for an :class:`OffsetPath`, |∂p/∂γ| = 1 − κ d);
    the derivative agrees with a central finite difference of ``position``; the curvature is
    finite and agrees with a finite difference of the heading; ``nearest`` of a point on
    the path returns that point.
    """
    problems: list[str] = []
    for g in gammas:
        d = path.derivative(g)
        if not all(math.isfinite(x) for x in d):
            problems.append(f"γ={g}: non-finite derivative {d}")
            continue
        speed = math.hypot(*d)
        if isinstance(path, OffsetPath):
            expected = 1.0 - path.reference.curvature(g) * path.lateral_m
        else:
            expected = 1.0
        if abs(speed - expected) > tol:
            problems.append(f"γ={g}: |∂p/∂γ| = {speed}, expected {expected}")
        hd = path.heading(g)
        if speed > 0 and abs(_wrap_pi(math.atan2(d[1], d[0]) - hd)) > 1e-6:
            problems.append(f"γ={g}: derivative not along heading")
        p1, p, p0 = path.position(g + h), path.position(g), path.position(g - h)
        # one-sided differences: at a line/arc joint of an offset path the magnitude of the
        # derivative steps (1 → 1 − κd) while the tangent direction stays continuous
        fwd = ((p1[0] - p[0]) / h, (p1[1] - p[1]) / h)
        bwd = ((p[0] - p0[0]) / h, (p[1] - p0[1]) / h)
        err = min(math.hypot(fwd[0] - d[0], fwd[1] - d[1]), math.hypot(bwd[0] - d[0], bwd[1] - d[1]))
        if err > max(tol, 10 * h):
            problems.append(f"γ={g}: derivative {d} vs finite differences {fwd}, {bwd}")
        if max(math.dist(p1, p), math.dist(p, p0)) > h * 1.0001 * max(expected, 1.0) + 1e-9:
            problems.append(f"γ={g}: position jumps near γ")
        k = path.curvature(g)
        if not math.isfinite(k):
            problems.append(f"γ={g}: non-finite curvature")
        else:
            k_ref = (path.reference.curvature(g) if isinstance(path, OffsetPath) else k)
            dh = _wrap_pi(path.heading(g + h) - path.heading(g - h)) / (2 * h)
            # the heading's rate in γ is the reference curvature; at a joint it may step
            k_before = (path.reference if isinstance(path, OffsetPath) else path).curvature(g - h)
            k_after = (path.reference if isinstance(path, OffsetPath) else path).curvature(g + h)
            lo, hi = min(k_ref, k_before, k_after), max(k_ref, k_before, k_after)
            if not lo - 1e-6 <= dh <= hi + 1e-6:
                problems.append(f"γ={g}: curvature {k_ref} vs heading rate {dh}")
        pn, pe = path.position(g)
        g_star = path.nearest(pn, pe, g)
        q = path.position(g_star)
        if math.dist(q, (pn, pe)) > 1e-6:
            problems.append(f"γ={g}: nearest() returns a point {math.dist(q, (pn, pe))} m away")
    return problems
