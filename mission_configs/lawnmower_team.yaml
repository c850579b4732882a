# Coastal-mapping survey: three unicycles sweep a lawnmower pattern side by side (legs of
# 400 m, 150 m apart, so the team covers a 150 m swath per leg with aircraft 40 m apart).
# The turns are half circles of 75 m radius: the ±40 m offsets stay outside them (the mission
# check refuses an offset of 75 m or more).
name: lawnmower_team
description: Three unicycles, lawnmower survey, line-abreast formation, self-triggered
seed: 6
path:
  type: lawnmower
  start_ne_m: [0.0, 0.0]
  heading_deg: 0.0
  leg_m: 400.0
  spacing_m: 150.0
  legs: 4
  first_turn_right: true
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
  topology: complete
aircraft:
  - {id: 1, airframe: unicycle, lateral_m: -40.0, altitude_m: 100.0,
     start: {north_m: -30.0, east_m: -50.0, heading_deg: 0.0, airspeed_mps: 8.0}}
  - {id: 2, airframe: unicycle, lateral_m: 0.0, altitude_m: 110.0,
     start: {north_m: -10.0, east_m: 5.0, heading_deg: 10.0, airspeed_mps: 8.0}}
  - {id: 3, airframe: unicycle, lateral_m: 40.0, altitude_m: 120.0,
     start: {north_m: -50.0, east_m: 35.0, heading_deg: 0.0, airspeed_mps: 8.0}}
model:
  default: unicycle
  unicycle: {lambda_v: 5.0, lambda_phi: 5.0, dt_s: 0.01}
environment:
  noise: {position_m: 0.05}
session:
  duration_s: 240.0
evaluation:
  settle_band_m: 0.5
  cross_track_band_m: 1.0
