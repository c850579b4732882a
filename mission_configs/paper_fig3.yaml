# The paper's Fig. 3 scenario (MATH.md, "What the paper reports"): three aircraft on straight
# parallel lines 10, 20 and 30 m to the right of a reference line heading North, all starting
# at the origin, γ(0) = [0, 2, 4], v_d = 5 m/s, β_i = 1/N, topology 1–2 and 1–3,
# K_p = I, ε = [0.3, 0], λ_v = λ_φ = 15, 20 s at 0.01 s steps. μ = 0 is the paper's rule;
# run with --set coordination.mu_m=0.01 for the absolute floor.
name: paper_fig3
description: Paper Fig. 3 — three unicycles, parallel lines, self-triggered consensus
seed: 3
path:
  type: line
  start_ne_m: [0.0, 0.0]
  heading_deg: 0.0
speed:
  vd_mps: 5.0
guidance:
  rate_hz: 100
  epsilon_m: [0.3, 0.0]
  kp_per_s: [1.0, 1.0]
  feedforward: paper
  use_wind: false
coordination:
  mode: self
  protocol: broadcast
  beta: 0.3333333333333333
  mu_m: 0.0
  lower_bound_s: auto
  gain_per_s: 1.0
  topology:
    edges: [[1, 2], [1, 3]]
aircraft:
  - {id: 1, airframe: unicycle, lateral_m: 10.0, gamma0_m: 0.0, altitude_m: 100.0,
     start: {north_m: 0.0, east_m: 0.0, heading_deg: 0.0, airspeed_mps: 5.0},
     limits: {bank_limit_deg: 80.0, airspeed_min_mps: 0.5, airspeed_max_mps: 30.0}}
  - {id: 2, airframe: unicycle, lateral_m: 20.0, gamma0_m: 2.0, altitude_m: 100.0,
     start: {north_m: 0.0, east_m: 0.0, heading_deg: 0.0, airspeed_mps: 5.0},
     limits: {bank_limit_deg: 80.0, airspeed_min_mps: 0.5, airspeed_max_mps: 30.0}}
  - {id: 3, airframe: unicycle, lateral_m: 30.0, gamma0_m: 4.0, altitude_m: 100.0,
     start: {north_m: 0.0, east_m: 0.0, heading_deg: 0.0, airspeed_mps: 5.0},
     limits: {bank_limit_deg: 80.0, airspeed_min_mps: 0.5, airspeed_max_mps: 30.0}}
model:
  default: unicycle
  unicycle: {lambda_v: 15.0, lambda_phi: 15.0, dt_s: 0.01}
session:
  duration_s: 20.0
evaluation:
  settle_band_m: 0.05
  cross_track_band_m: 0.5
