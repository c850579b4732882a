# The paper's Fig. 2 study: one aircraft following a straight line under estimation noise,
# for autopilot lags λ = λ_v = λ_φ of 5, 10 and 15 1/s. The file flies λ = 15; run the three
# with tools/paper_fig2.py (or --set model.unicycle.lambda_v=5 --set model.unicycle.lambda_phi=5).
name: paper_fig2
description: Paper Fig. 2 — one unicycle, straight line, noisy estimates, λ = 5, 10, 15
seed: 2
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
  mode: periodic
aircraft:
  - id: 1
    airframe: unicycle
    lateral_m: 0.0
    gamma0_m: 0.0
    altitude_m: 100.0
    start: {north_m: 0.0, east_m: -10.0, heading_deg: 45.0, airspeed_mps: 5.0}
    limits: {bank_limit_deg: 80.0, airspeed_min_mps: 0.5, airspeed_max_mps: 30.0}
model:
  default: unicycle
  unicycle: {lambda_v: 15.0, lambda_phi: 15.0, dt_s: 0.01}
environment:
  noise: {position_m: 0.02}
session:
  duration_s: 20.0
evaluation:
  cross_track_band_m: 0.2
