"""The guidance agent of one aircraft: path following plus coordination, one step at a time.

``Agent.step(t, estimate, inbox) -> (AutopilotCommand, [Outbound])`` is the whole interface.
It holds no socket and no clock of its own: time is what the caller passes (the autopilot's
clock), messages are what the caller delivered. The same object runs inside the in-process
simulation and inside a MAVLink companion process.

Per step (MATH.md):
1. coordination: take the messages, decide an event, hold v_r,i; γ_i(t) follows (12);
2. path following: ê from the estimate, u = [v_f, ω] from law (6) with the course and
   ground speed for ψ and v (the law is kinematic over the ground);
3. commands: φ_r = atan2(v_f ω, g) clipped to the bank limit; the airspeed that gives v_f
   over the ground in the estimated wind, clipped to the envelope (equivalent airspeed:
   [min, max]·eas2tas in true airspeed); the formation altitude.
Time spent at each limit is accumulated (saturation breaks Theorem 1's assumptions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cpf_guidance.core.coordination import CoordinationParams, Coordinator
from cpf_guidance.core.frozen import builder
from cpf_guidance.core.guard import GuardLimits, MessageGuard, OwnTheta
from cpf_guidance.core.following import (
    Feedforward, FollowingGains, airspeed_for_groundspeed_rot, following_law_rot, path_error_rot,
    roll_from_turn_rate,
)
from cpf_guidance.core.paths import OffsetPath
from cpf_guidance.core.types import (
    AutopilotCommand, CoordMessage, Outbound, VehicleEstimate, course_over_ground_rad,
)

__all__ = ["Limits", "AgentParams", "AgentStatus", "Agent"]


@dataclass(frozen=True, slots=True)
class Limits:
    """What the autopilot may be asked for: bank limit (rad), airspeed envelope (m/s,
    equivalent airspeed, as the autopilot's AIRSPEED_MIN/MAX)."""

    bank_limit_rad: float
    airspeed_min_mps: float
    airspeed_max_mps: float

    def __post_init__(self) -> None:
        if not 0.0 < self.bank_limit_rad < math.pi / 2:
            raise ValueError("bank limit must lie in (0, 90) deg")
        if not 0.0 < self.airspeed_min_mps < self.airspeed_max_mps:
            raise ValueError("airspeed envelope must satisfy 0 < min < max")


@dataclass(frozen=True)
class AgentParams:
    """Everything one agent needs, frozen. ``gamma0_m`` None: start at the path point nearest
    to the aircraft; ``priors``: neighbours' θ at engagement when the mission fixes them."""

    agent_id: int
    path: OffsetPath
    altitude_m: float
    gains: FollowingGains
    limits: Limits
    coordination: CoordinationParams
    gamma0_m: float | None = None
    priors: tuple[tuple[int, float], ...] = ()
    use_wind: bool = True
    nearest_window_m: float = 500.0
    roster: tuple[int, ...] = ()  # every aircraft id of the mission (empty: no guard)
    guard: GuardLimits | None = None  # bounds on what a neighbour's message may say


@dataclass(frozen=True, slots=True)
class AgentStatus:
    """A snapshot of the agent after a step, for logs and plots.

    Every step builds one with :data:`make_status` (:func:`~cpf_guidance.core.frozen.builder`:
    the same object as the constructor's, without its per-field ``object.__setattr__``).
    """

    t_s: float
    gamma_m: float
    theta_m: float
    vr_mps: float
    q_m: float
    q_ref_m: float
    bound_m: float  # β|q| + μ, the right side of the rule
    e1_m: float
    e2_m: float
    speed_cmd_mps: float  # v_f (ground)
    turn_rate_rps: float
    roll_cmd_rad: float
    airspeed_cmd_mps: float
    roll_saturated: bool
    airspeed_saturated: bool
    event: bool


#: ``AgentStatus(...)``, as the constructor builds it, cheaper (one per step)
make_status = builder(AgentStatus)


class Agent:
    """Thin stateful runner around the pure laws; see the module docstring."""

    def __init__(self, params: AgentParams) -> None:
        self.p = params
        self.coord = Coordinator(params.coordination)
        self.status: AgentStatus | None = None
        self.roll_saturated_s = 0.0
        self.airspeed_saturated_s = 0.0
        self._t_prev: float | None = None
        self._last_sat = (False, False)
        self.guard = None
        # the frozen parameters a step reads, looked up once
        self._vd_mps = params.coordination.vd_mps
        self._along_m = params.coordination.along_m
        self._path_pd = params.path.position_derivative
        self._gains = params.gains
        self._full_feedforward = params.gains.feedforward is Feedforward.FULL
        self._use_wind = params.use_wind
        self._airspeed_min_mps = params.limits.airspeed_min_mps
        self._airspeed_max_mps = params.limits.airspeed_max_mps
        self._bank_limit_rad = params.limits.bank_limit_rad
        self._altitude_m = params.altitude_m
        self._engaged_s = 0.0  # when the coordination started (the guard's first contact)
        if params.guard is not None:
            self.guard = MessageGuard(params.agent_id, frozenset(params.roster),
                                      frozenset(params.coordination.neighbours), params.guard)

    def _screen(self, t_s: float, inbox: list[CoordMessage],
                theta_m: float) -> list[CoordMessage]:
        """Only what passes the guard reaches the coordinator (rejections are counted);
        ``theta_m`` is this agent's own θ now, for a neighbour's first message."""
        if self.guard is None or not inbox:
            return inbox
        return self.guard.filter(inbox, t_s, OwnTheta(theta_m, self._engaged_s))

    def absorb(self, t_s: float, inbox: list[CoordMessage]) -> list[Outbound]:
        """Take neighbours' news while not flying the aircraft (out of GUIDED): knowledge stays
        current, nothing is commanded."""
        if not self.coord.started:
            return []
        return self.coord.step(t_s, self._screen(t_s, inbox, self.coord.theta(t_s)))

    @property
    def rejected(self) -> dict[str, int]:
        """Messages refused, by reason: by the guard and by the coordinator."""
        out = dict(self.guard.rejected) if self.guard is not None else {}
        for k, v in self.coord.counters.ignored.items():
            out[k] = out.get(k, 0) + v
        return out

    @property
    def id(self) -> int:
        return self.p.agent_id

    def step(self, t_s: float, est: VehicleEstimate,
             inbox: list[CoordMessage]) -> tuple[AutopilotCommand, list[Outbound]]:
        c = self.coord
        counters = c.counters
        events_before = counters.events
        if not c.started:
            p = self.p
            g0 = p.gamma0_m
            if g0 is None:
                g0 = p.path.nearest(est.north_m, est.east_m, 0.0)
            self._engaged_s = t_s
            inbox = self._screen(t_s, inbox, g0 - p.coordination.along_m)
            out = c.start(t_s, g0, dict(p.priors) or None, inbox)
        else:  # an empty inbox needs no screening (nor θ for it)
            out = c.step(t_s, self._screen(t_s, inbox, c.theta(t_s)) if inbox else inbox)
        t_prev = self._t_prev
        if t_prev is not None:
            dt = max(t_s - t_prev, 0.0)
            self.roll_saturated_s += dt * self._last_sat[0]
            self.airspeed_saturated_s += dt * self._last_sat[1]
        self._t_prev = t_s

        vd, vr = self._vd_mps, c.vr
        gamma = c.gamma(t_s)
        pd, dpd = self._path_pd(gamma)
        psi = course_over_ground_rad(est.vn_mps, est.ve_mps, est.yaw_rad)
        cos_psi, sin_psi = math.cos(psi), math.sin(psi)
        g = self._gains
        e1, e2 = path_error_rot(est.north_m, est.east_m, cos_psi, sin_psi, pd, g.eps1_m,
                                g.eps2_m)
        v_ff = vd + vr if self._full_feedforward else vd
        v_f, omega = following_law_rot(e1, e2, cos_psi, sin_psi, dpd, v_ff, g)

        w_along = 0.0
        if self._use_wind:
            wind_n, wind_e = est.wind_n_mps, est.wind_e_mps
            air = airspeed_for_groundspeed_rot(v_f, cos_psi, sin_psi, wind_n, wind_e)
            if v_f < 0.0:
                air = 0.0  # asks to go backwards: as slow as allowed
            w_along = wind_n * cos_psi + wind_e * sin_psi
        else:
            air = v_f
        # the envelope is equivalent airspeed: in true airspeed it widens with altitude;
        # clip(x, lo, hi) written as max(lo, min(hi, x)) does: min(hi, x) is x only when
        # x < hi, max(lo, y) is y only when y > lo (a NaN gives the bound)
        r = est.eas2tas
        air_hi = self._airspeed_max_mps * r
        air_lo = self._airspeed_min_mps * r
        air_c = air if air < air_hi else air_hi
        if not air_c > air_lo:
            air_c = air_lo
        # bank for the turn rate at the speed that will be flown: v_f itself inside the
        # envelope (φ = atan2(v_f ω, g)), else the ground speed of the clipped airspeed (a
        # negative v_f would otherwise flip the sign of the bank), max(x, ½ air_c)
        if air_c == air:
            v_turn = v_f
        else:
            v_turn = air_c + w_along
            half = 0.5 * air_c
            if half > v_turn:
                v_turn = half
        roll = roll_from_turn_rate(v_turn, omega)
        bank = self._bank_limit_rad
        roll_c = roll if roll < bank else bank
        if not roll_c > -bank:
            roll_c = -bank
        roll_sat, air_sat = roll_c != roll, air_c != air
        self._last_sat = (roll_sat, air_sat)

        theta = gamma - self._along_m  # c.theta(t_s), from this γ
        q = c.q_of_theta(t_s, theta)
        cp = c.p
        self.status = make_status(
            t_s, gamma, theta, vr, q, c.q_ref, cp.beta * abs(q) + cp.mu_m, e1, e2, v_f,
            omega, roll_c, air_c, roll_sat, air_sat, counters.events > events_before)
        return AutopilotCommand(roll_c, air_c, self._altitude_m), out

    def disengage(self, t_s: float) -> list[Outbound]:
        """The aircraft leaves the guidance (out of GUIDED, autopilot lost): tell the team."""
        self._t_prev = None
        return self.coord.leave(t_s)

    def reengage(self, t_s: float) -> list[Outbound]:
        return self.coord.rejoin(t_s)
