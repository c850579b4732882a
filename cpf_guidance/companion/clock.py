"""The companion's time base: the autopilot's boot clock, or a team clock from GPS time.

Coordination messages carry their sender's time stamp, and a receiver predicts
θ_j(t) = θ_j + (v_d + v_r,j)(t − stamp): every companion of a team must run on the same
clock. :class:`TeamClock` gives a companion its guidance time t (integer µs) from its
autopilot's telemetry, in one of two modes (:class:`ClockMode`):

- ``autopilot``: t = GLOBAL_POSITION_INT.time_boot_ms · 1000, the autopilot's time since
  its boot. Right for one aircraft, and for the SITL, whose stand-ins share one simulated
  clock; between real aircraft each clock starts at its own boot, so the stamps of two
  aircraft are not comparable (an aircraft booted Δ s later predicts its neighbours Δ s too
  far ahead: a formation error of about v_d·Δ).
- ``unix``: t = time_boot_ms · 1000 + unix_at_boot − TEAM_EPOCH_UNIX_US, with
  unix_at_boot = SYSTEM_TIME.time_unix_usec − SYSTEM_TIME.time_boot_ms · 1000 (the UNIX
  time of the autopilot's boot, learnt from its GPS time) and :data:`TEAM_EPOCH_UNIX_US`
  (2020-01-01T00:00:00Z) a constant of this code: every companion of a team must use the
  same one, i.e. the same release of this module. Every aircraft then runs on UNIX time.

Learning the offset (``unix``):

- SYSTEM_TIME with time_unix_usec = 0 carries no UNIX time (ArduPilot sends 0 until its
  RTC is set, by default from GPS only: RTC_TYPES): ignored and counted. So is a UNIX time
  before the team epoch (not a real clock: counted as ``before_epoch``).
- The first valid value is adopted and kept: later SYSTEM_TIMEs that agree within
  ``jump_us`` (1 s) change nothing (their deviation is only recorded), so t advances with
  the autopilot's own clock, without steps. ArduPilot computes time_unix_usec as its
  boot clock plus a shift it sets once per time source and never backwards
  (AP_RTC::set_utc_usec), so the candidates differ only by time_boot_ms's truncation
  (< 1 ms) as long as the source does not change.
- A candidate more than ``jump_us`` away is re-adopted and counted (``jumps``): the RTC was
  set from a worse source first and then from GPS, or the autopilot rebooted (its
  time_boot_ms restarted; the UNIX time of the new boot is later).
- Until a value is adopted the companion has no time base and does not step its guidance
  (:class:`~cpf_guidance.companion.core.CompanionCore` waits, as it waits for
  telemetry).

Sans-IO: no clock is read here; times come from the autopilot's messages.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from cpf_guidance.core.types import TEAM_EPOCH_UNIX_US

__all__ = ["ClockMode", "TEAM_EPOCH_UNIX_US", "JUMP_US", "ClockCounters", "TeamClock"]


#: A learnt UNIX time of boot that moves by more than this is re-adopted (counted).
JUMP_US = 1_000_000


class ClockMode(enum.Enum):
    """Which clock a companion runs its guidance and its time stamps on."""

    AUTOPILOT = "autopilot"  # time_boot_ms: the autopilot's time since its own boot
    UNIX = "unix"  # GPS/UNIX time from SYSTEM_TIME, counted from TEAM_EPOCH_UNIX_US


@dataclass
class ClockCounters:
    """What a :class:`TeamClock` has seen of SYSTEM_TIME."""

    system_times: int = 0  # SYSTEM_TIME messages taken
    no_unix_time: int = 0  # time_unix_usec = 0 (no GPS time yet): ignored
    before_epoch: int = 0  # a UNIX time before TEAM_EPOCH_UNIX_US: ignored
    jumps: int = 0  # re-adoptions: the UNIX time of boot moved by more than jump_us
    max_deviation_us: int = 0  # largest |candidate − adopted| not taken (below jump_us)
    # (time_boot_ms · 1000 of the SYSTEM_TIME, unix_at_boot_us adopted), first one first
    adopted: list[tuple[int, int]] = field(default_factory=list)


class TeamClock:
    """A companion's guidance time from its autopilot's telemetry (see the module).

    Parameters
    ----------
    mode : ``autopilot`` (t = time_boot) or ``unix`` (t from GPS time, SYSTEM_TIME).
    jump_us : how far a new UNIX time of boot must be from the adopted one to be taken.
    """

    def __init__(self, mode: ClockMode = ClockMode.AUTOPILOT, jump_us: int = JUMP_US) -> None:
        self.mode = ClockMode(mode)
        self.jump_us = int(jump_us)
        self.counters = ClockCounters()
        self._unix_at_boot_us: int | None = None

    @property
    def unix_at_boot_us(self) -> int | None:
        """The adopted UNIX time (µs) of the autopilot's boot; None until one is known."""
        return self._unix_at_boot_us

    @property
    def known(self) -> bool:
        """Whether guidance time can be given (always in ``autopilot`` mode)."""
        return self.mode is ClockMode.AUTOPILOT or self._unix_at_boot_us is not None

    @property
    def offset_us(self) -> int | None:
        """Guidance time minus autopilot time (µs): 0 in ``autopilot`` mode,
        unix_at_boot − TEAM_EPOCH_UNIX_US in ``unix`` mode, None while unknown."""
        if self.mode is ClockMode.AUTOPILOT:
            return 0
        if self._unix_at_boot_us is None:
            return None
        return self._unix_at_boot_us - TEAM_EPOCH_UNIX_US

    def guidance_us(self, autopilot_us: int) -> int | None:
        """The guidance time of autopilot time ``autopilot_us`` (time_boot_ms · 1000), or
        None while the time base is unknown."""
        off = self.offset_us
        return None if off is None else autopilot_us + off

    def on_system_time(self, time_unix_usec: int, time_boot_ms: int) -> bool:
        """Take one SYSTEM_TIME; True if it changed the time base (first adoption or a
        jump). Nothing changes in ``autopilot`` mode."""
        if self.mode is ClockMode.AUTOPILOT:
            return False
        c = self.counters
        c.system_times += 1
        unix_us, boot_us = int(time_unix_usec), int(time_boot_ms) * 1000
        if unix_us == 0:
            c.no_unix_time += 1
            return False
        if unix_us < TEAM_EPOCH_UNIX_US:
            c.before_epoch += 1
            return False
        candidate = unix_us - boot_us
        if self._unix_at_boot_us is not None:
            dev = abs(candidate - self._unix_at_boot_us)
            if dev <= self.jump_us:
                c.max_deviation_us = max(c.max_deviation_us, dev)
                return False
            c.jumps += 1
        self._unix_at_boot_us = candidate
        c.adopted.append((boot_us, candidate))
        return True

    def report(self) -> dict:
        """The clock's state and counters, for a run's summary (JSON-ready)."""
        c = self.counters
        out: dict = {"mode": self.mode.value}
        if self.mode is ClockMode.UNIX:
            off = self.offset_us
            out.update(epoch_unix_us=TEAM_EPOCH_UNIX_US, unix_at_boot_us=self._unix_at_boot_us,
                       offset_s=None if off is None else off / 1e6,
                       system_times=c.system_times, no_unix_time=c.no_unix_time,
                       before_epoch=c.before_epoch, jumps=c.jumps,
                       max_deviation_us=c.max_deviation_us,
                       adopted=[list(a) for a in c.adopted])
        return out
