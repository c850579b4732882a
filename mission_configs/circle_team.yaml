# Three unicycles on concentric circles (radius 80 m reference; offsets −15, 0, +15 m, so the
# outer aircraft flies 95 m and the inner 65 m) keeping a radial line formation: θ_i − θ_j → 0
# means equal path parameter, i.e. the same bearing from the centre. Self-triggered, μ = 0.01.
name: circle_team
description: Three unicycles, concentric circles, radial formation, self-triggered
seed: 5
path:
  type: circle
  center_ne_m: [0.0, 0.0]
  radius_m: 80.0
  clockwise: true
  start_bearing_deg: 180.0
speed:
  vd_mps: 8.0
guidance:
  rate_hz: 50
  epsilon_m: [4.0, 0.0]
  kp_per_s: [0.6, 0.6]
  feedforward: full
  use_wind: false
coordination:
  mode: self
  beta: 0.3
  mu_m: 0.01
  gain_per_s: 0.3
  vr_max_mps: 3.0
  topology: chain
aircraft:
  - {id: 1, airframe: unicycle, lateral_m: -15.0, altitude_m: 100.0,
     start: {north_m: -95.0, east_m: -20.0, heading_deg: 270.0, airspeed_mps: 8.0}}
  - {id: 2, airframe: unicycle, lateral_m: 0.0, altitude_m: 110.0,
     start: {north_m: -70.0, east_m: 10.0, heading_deg: 270.0, airspeed_mps: 8.0}}
  - {id: 3, airframe: unicycle, lateral_m: 15.0, altitude_m: 120.0,
     start: {north_m: -60.0, east_m: 30.0, heading_deg: 270.0, airspeed_mps: 8.0}}
model:
  default: unicycle
  unicycle: {lambda_v: 5.0, lambda_phi: 5.0, dt_s: 0.01}
environment:
  noise: {position_m: 0.05}
session:
  duration_s: 120.0
evaluation:
  settle_band_m: 0.5
  cross_track_band_m: 1.0
