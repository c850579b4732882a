"""The mission's fault timeline, as the runners apply it frame by frame.

A mission lists fault events (``faults:``; see :class:`cpf_guidance.mission.FaultEvent`).
:class:`FaultTimeline` answers, for a guidance frame at ``t_us``, which aircraft have lost
their companion, their autopilot link or their coordination voice, and which flight-mode
changes a pilot makes at that frame. Times are frame times (integer µs); an event at t_s
takes effect at the first frame at or after it, and a span [t, t + duration) covers the
frames inside it. Both the in-process runner and the SITL session read the same timeline.

:func:`network_faults` builds the mission's coordination link faults (``network``): the
in-process bus and the SITL's receiving companions draw them from the same per-link streams.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cpf_guidance.mission.schema import FaultKind, Mission
from cpf_guidance.seeding import rng as seeded_rng

__all__ = ["FaultKind", "FaultTimeline", "LinkFaults", "ModeChange", "NetworkFaults",
           "network_faults"]


@dataclass(frozen=True, slots=True)
class LinkFaults:
    loss: float = 0.0  # probability a datagram is lost
    delay_s: float = 0.0  # mean one-way delay added to the frame hand-off
    jitter_s: float = 0.0  # standard deviation of the added delay
    duplicate: float = 0.0  # probability a datagram arrives twice
    reorder: float = 0.0  # probability a datagram is held back by one extra frame

    @property
    def perfect(self) -> bool:
        return not (self.loss or self.delay_s or self.jitter_s or self.duplicate or self.reorder)

    def draw(self, g: np.random.Generator, frame_us: int) -> tuple[int, int]:
        """The fate of one datagram: (copies delivered, 0 if lost; extra delay in µs, whole
        frames). A perfect link draws nothing. The order of the draws is part of the
        contract (the bus and the SITL's receivers make the same ones)."""
        if self.perfect:
            return 1, 0
        if self.loss and g.random() < self.loss:
            return 0, 0
        copies = 1
        if self.duplicate and g.random() < self.duplicate:
            copies = 2
        delay = self.delay_s + (self.jitter_s * g.standard_normal() if self.jitter_s else 0.0)
        extra = max(delay, 0.0) * 1e6
        if self.reorder and g.random() < self.reorder:
            extra += frame_us
        return copies, int(math.ceil(extra / frame_us - 1e-9)) * frame_us


class NetworkFaults:
    """The coordination faults of every directed link, each with its own seeded stream.

    ``per_link`` overrides ``default`` for (src, dest) pairs. Streams come from the mission
    seed, one per link (``seed``), or, for tests, from one shared generator (``rng``).
    """

    def __init__(self, frame_us: int, default: LinkFaults = LinkFaults(),
                 per_link: Mapping[tuple[int, int], LinkFaults] | None = None, *,
                 seed: int | None = None, rng: np.random.Generator | None = None) -> None:
        self.frame_us = frame_us
        self.default = default
        self.per_link = dict(per_link or {})
        self.seed = seed
        self._shared = rng if rng is not None or seed is not None else np.random.default_rng(0)
        self._streams: dict[tuple[int, int], np.random.Generator] = {}
        self.lost = 0
        self.duplicated = 0

    @property
    def perfect(self) -> bool:
        return self.default.perfect and all(f.perfect for f in self.per_link.values())

    def faults(self, src: int, dest: int) -> LinkFaults:
        return self.per_link.get((src, dest), self.default)

    def stream(self, src: int, dest: int) -> np.random.Generator:
        if self.seed is None:
            assert self._shared is not None
            return self._shared
        g = self._streams.get((src, dest))
        if g is None:
            g = self._streams[(src, dest)] = seeded_rng(self.seed, src, f"network->{dest}")
        return g

    def draw(self, src: int, dest: int) -> tuple[int, int]:
        """(copies, extra µs) of the next datagram on src → dest (counted)."""
        f = self.faults(src, dest)
        if f.perfect:
            return 1, 0
        copies, extra = f.draw(self.stream(src, dest), self.frame_us)
        if copies == 0:
            self.lost += 1
        self.duplicated += max(copies - 1, 0)
        return copies, extra


def network_faults(mission: Mission) -> NetworkFaults:
    """The mission's coordination faults, all links and per link, one stream per link."""
    def faults(spec) -> LinkFaults:
        return LinkFaults(spec.loss, spec.delay_s, spec.jitter_s, spec.duplicate, spec.reorder)

    per_link: dict[tuple[int, int], LinkFaults] = {}
    for link in mission.network.links:
        per_link[(link.from_id, link.to_id)] = faults(link)
        if link.both_ways:
            per_link[(link.to_id, link.from_id)] = faults(link)
    return NetworkFaults(mission.frame_us, faults(mission.network), per_link, seed=mission.seed)


@dataclass(frozen=True, slots=True)
class ModeChange:
    aircraft: int
    mode: str  # ArduPlane mode name (PlaneMode member name)


def _frame_at_or_after(t_s: float, frame_us: int) -> int:
    return int(math.ceil(round(t_s * 1_000_000) / frame_us)) * frame_us


class FaultTimeline:
    """Which faults hold at each frame of a run, by :class:`FaultKind`:

    - KILL_COMPANION: ``killed`` from the event's frame on (the earliest, if several);
    - AUTOPILOT_LINK_CUT: ``link_cut`` on the frames of [t, t + duration);
    - SILENCE: ``silenced`` on the frames of [t, t + duration);
    - LEAVE_GUIDED: ``modes_at`` the event's frame gives its ``mode``, at the end's GUIDED.
    """

    def __init__(self, mission: Mission) -> None:
        f = mission.frame_us
        self.kills: dict[int, int] = {}
        self.cuts: list[tuple[int, int, int]] = []  # (aircraft, start_us, end_us)
        self.silences: list[tuple[int, int, int]] = []
        self.mode_changes: dict[int, list[ModeChange]] = {}
        for e in mission.faults:
            start = _frame_at_or_after(e.t_s, f)
            end = _frame_at_or_after(e.t_s + (e.duration_s or 0.0), f)
            match e.kind:
                case FaultKind.KILL_COMPANION:
                    self.kills[e.aircraft] = min(start, self.kills.get(e.aircraft, start))
                case FaultKind.AUTOPILOT_LINK_CUT:
                    self.cuts.append((e.aircraft, start, end))
                case FaultKind.SILENCE:
                    self.silences.append((e.aircraft, start, end))
                case FaultKind.LEAVE_GUIDED:
                    self.mode_changes.setdefault(start, []).append(ModeChange(e.aircraft, e.mode))
                    self.mode_changes.setdefault(end, []).append(ModeChange(e.aircraft, "GUIDED"))
                case _:
                    raise ValueError(f"faults: no timeline rule for kind {e.kind!r}")

    def killed(self, aid: int, t_us: int) -> bool:
        return aid in self.kills and t_us >= self.kills[aid]

    def link_cut(self, aid: int, t_us: int) -> bool:
        return any(a == aid and s <= t_us < e for a, s, e in self.cuts)

    def silenced(self, aid: int, t_us: int) -> bool:
        return any(a == aid and s <= t_us < e for a, s, e in self.silences)

    def modes_at(self, t_us: int) -> list[ModeChange]:
        return self.mode_changes.get(t_us, [])

    @property
    def needs_autopilot(self) -> bool:
        """Mode changes and link cuts only exist where there is an autopilot."""
        return bool(self.cuts or self.mode_changes)
