# A survey by three cpfuav (JSBSim, 20 m/s) flying a lawnmower pattern line abreast. Calm air;
# lawnmower_jsbsim_turbulence.yaml is the same mission in light turbulence.
#
# Geometry. Five legs of 600 m heading North and South, 240 m apart, joined by half circles
# of 120 m radius (spacing / 2) turning right, then left, ... The aircraft fly 25 m apart
# (d = −25, 0, +25 m), so in a turn the inner aircraft flies a 95 m and the outer a 145 m
# radius: both offsets lie well outside the turn radius (the mission check refuses
# |d| ≥ 120 m), and the formation's speed ratio 1 − κ d stays within 0.79-1.21, i.e. ground
# speeds 15.8-24.2 m/s at v_d = 20 m/s, inside the 14-28 m/s envelope with room for
# v_r,max = 2 m/s. Steady banks in the turns: 22° outer, 18° middle, 15° inner, against the
# 45° limit (at 20 m/s the tightest turn is 41 m). Where a leg meets a turn the curvature
# jumps: the bank loop needs about a second to roll in, which shows as a cross-track
# excursion of a few metres at every turn entry and exit.
# The aircraft start 100-220 m short of the first leg, 10-25 m off their lines.
#
# Guidance and coordination as in default.yaml (ε1 = 15 m, K_p = 0.4/s; complete graph,
# k_c = 0.2/s, v_r,max = 2 m/s, β = 0.3, μ = 0.1 m, T_max = 5 s).
name: lawnmower_jsbsim
description: Three cpfuav on JSBSim, lawnmower survey, line-abreast formation, self-triggered
seed: 3
origin: {lat_deg: 38.7, lon_deg: -9.14, alt_m: 50.0}
path:
  type: lawnmower
  start_ne_m: [0.0, 0.0]
  heading_deg: 0.0
  leg_m: 600.0
  spacing_m: 240.0
  legs: 5
  first_turn_right: true
speed:
  vd_mps: 20.0
guidance:
  rate_hz: 20
  epsilon_m: [15.0, 0.0]
  kp_per_s: [0.4, 0.4]
  feedforward: full
  use_wind: true
coordination:
  mode: self
  protocol: broadcast
  beta: 0.3
  mu_m: 0.1
  refresh_s: 5.0
  gain_per_s: 0.2
  vr_max_mps: 2.0
  topology: complete
aircraft:
  - {id: 1, airframe: cpfuav, lateral_m: -25.0, altitude_m: 100.0,
     start: {north_m: -150.0, east_m: -40.0, heading_deg: 10.0, airspeed_mps: 20.0}}
  - {id: 2, airframe: cpfuav, lateral_m: 0.0, altitude_m: 110.0,
     start: {north_m: -100.0, east_m: 10.0, heading_deg: -5.0, airspeed_mps: 20.0}}
  - {id: 3, airframe: cpfuav, lateral_m: 25.0, altitude_m: 120.0,
     start: {north_m: -220.0, east_m: 40.0, heading_deg: 0.0, airspeed_mps: 20.0}}
model:
  default: jsbsim
  jsbsim: {rate_hz: 120}
environment:
  noise: {position_m: 0.2, velocity_mps: 0.05, attitude_deg: 0.2, airspeed_mps: 0.2}
session:
  duration_s: 220.0
evaluation:
  settle_band_m: 1.0
  cross_track_band_m: 5.0
