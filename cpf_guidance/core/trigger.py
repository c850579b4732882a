"""Trigger rules of the event- and self-triggered consensus (Section III).

Notation (MATH.md): q_i(t) = Σ_{j∈N_i}(θ_i − θ_j); at agent i's event t_k the held value
q_k = q_i(t_k) is sampled; the measurement error is q̃_i(t) = q_k − q_i(t).

- Mixed rule (17), with an absolute floor μ ≥ 0 (μ = 0 is the paper's rule):
      the event is due as soon as  |q̃_i(t)| > β_i |q_i(t)| + μ.
- Between changes of the neighbours' (or one's own) held corrections, q_i is linear in time:
  q_i(t) = q_now + ξ (t − t_now), ξ = Σ_j (v_r,i − v_r,j) (the paper's ξ_i).
  Both sides of the rule are then piecewise linear in y = t − t_now, so the first violation
  is found exactly by walking the at most three linear pieces (:func:`time_to_violation`).
  The paper's quadratic (21)-(25) gives the same root for μ = 0 (:func:`paper_root`).
- Lower bound (13): t_{k+1} − t_k ≥ b_i = β_i / (N (1 + β_i)) rules out Zeno behaviour.
- Refresh: t_{k+1} − t_k ≤ T_max when set (bounds staleness under message loss).
"""

from __future__ import annotations

import math

__all__ = [
    "rule_violated",
    "rule_margin",
    "time_to_violation",
    "paper_root",
    "lower_bound",
]


def rule_margin(q_ref: float, q_now: float, beta: float, mu: float) -> float:
    """|q̃| − (β|q| + μ): positive when the mixed rule is violated."""
    return abs(q_ref - q_now) - beta * abs(q_now) - mu


def rule_violated(q_ref: float, q_now: float, beta: float, mu: float) -> bool:
    """The event condition of the mixed rule, checked at one instant."""
    return rule_margin(q_ref, q_now, beta, mu) > 0.0


def time_to_violation(q_ref: float, q_now: float, xi: float, beta: float, mu: float) -> float:
    """Smallest y ≥ 0 at which the mixed rule reaches its bound, q(t_now + y) = q_now + ξ y.

    Returns 0 when the rule is already violated (or sits on its bound and is about to be), and
    ``math.inf`` when it never will be (ξ = 0). Exact: f(y) = |A − ξ y| − β|q_now + ξ y| − μ with
    A = q_ref − q_now is linear between its breakpoints y = A/ξ and y = −q_now/ξ.
    """
    if not 0.0 <= beta < 1.0:
        raise ValueError(f"beta must lie in [0, 1), got {beta}")
    a = q_ref - q_now

    def f(y: float) -> float:
        return abs(a - xi * y) - beta * abs(q_now + xi * y) - mu

    f0 = f(0.0)
    if f0 > 0.0:
        return 0.0
    if xi == 0.0:
        return math.inf
    breaks = sorted(y for y in (a / xi, -q_now / xi) if y > 0.0)
    knots = [0.0, *breaks]
    for k, lo in enumerate(knots):
        hi = knots[k + 1] if k + 1 < len(knots) else math.inf
        # slope of f on (lo, hi) from the signs of the two linear terms at an interior point
        mid = lo + 1.0 if math.isinf(hi) else 0.5 * (lo + hi)
        s1 = math.copysign(1.0, a - xi * mid) if a - xi * mid != 0.0 else 0.0
        s2 = math.copysign(1.0, q_now + xi * mid) if q_now + xi * mid != 0.0 else 0.0
        slope = -xi * s1 - beta * xi * s2
        f_lo = f(lo)
        if f_lo >= 0.0 and slope > 0.0:
            return lo
        if slope > 0.0:
            root = lo - f_lo / slope
            if root <= hi:
                return root
    # unreachable for ξ ≠ 0: f grows like (1 − β)|ξ| y for large y
    return math.inf


def paper_root(q_ref: float, xi_acc: float, xi: float, beta: float) -> float:
    """The paper's closed form (21)-(25) for μ = 0: the first y > 0 solving
    |Ξ_p + ξ y| = β |q_k + Ξ_p + ξ y| via a y² + b y + c = 0 with
    a = (1 − β²)ξ², b = 2ξΞ_p − 2β²ξ(q_k + Ξ_p), c = Ξ_p² − β²(q_k + Ξ_p)²,
    y = (−b + √(b² − 4ac)) / 2a. ``xi_acc`` is Ξ_p = q(τ_p) − q_k."""
    if xi == 0.0:
        return math.inf
    a = (1.0 - beta * beta) * xi * xi
    b = 2.0 * xi * xi_acc - 2.0 * beta * beta * xi * (q_ref + xi_acc)
    c = xi_acc * xi_acc - beta * beta * (q_ref + xi_acc) ** 2
    disc = max(b * b - 4.0 * a * c, 0.0)
    return (-b + math.sqrt(disc)) / (2.0 * a)


def lower_bound(beta: float, n_agents: int) -> float:
    """b_i = β_i / (N (1 + β_i)), s (13)."""
    return beta / (n_agents * (1.0 + beta))
