# A full-size team: three of JSBSim's own Cessna 172P (aircraft/c172p: cruise 50 m/s, 33-58 m/s,
# bank limit 35°) flown with the same inner-loop system file as the project's UAV, on the
# paper's parallel-line formation scaled to the airframe. What changes from default.yaml is
# only what the airframe asks for: lines 150 m apart, v_d = 50 m/s, a longer look-ahead
# ε1 = 50 m (the heading converges at about v/ε1 = 1 rad/s, under the c172p's bank loop,
# t63 ≈ 0.75 s) with K_p = 0.25/s (an along-track error of 16 m asks for 4 m/s, half the
# room to the envelope), a coordination gain k_c = 0.1/s and v_r,max = 5 m/s so that
# v_d + v_r stays within 45-55 m/s. The aircraft start 300 m apart along the track.
name: c172p_team
description: Three JSBSim c172p on parallel lines at 50 m/s, self-triggered
seed: 4
origin: {lat_deg: 38.7, lon_deg: -9.14, alt_m: 50.0}
path:
  type: line
  start_ne_m: [0.0, 0.0]
  heading_deg: 0.0
speed:
  vd_mps: 50.0
guidance:
  rate_hz: 20
  epsilon_m: [50.0, 0.0]
  kp_per_s: [0.25, 0.25]
  feedforward: full
  use_wind: true
coordination:
  mode: self
  beta: 0.3
  mu_m: 0.2
  refresh_s: 5.0
  gain_per_s: 0.1
  vr_max_mps: 5.0
  topology:
    edges: [[1, 2], [1, 3]]
aircraft:
  - {id: 1, airframe: c172p, lateral_m: -150.0, altitude_m: 300.0,
     start: {north_m: -100.0, east_m: -170.0, heading_deg: 10.0, airspeed_mps: 50.0}}
  - {id: 2, airframe: c172p, lateral_m: 0.0, altitude_m: 330.0,
     start: {north_m: 0.0, east_m: 40.0, heading_deg: -10.0, airspeed_mps: 50.0}}
  - {id: 3, airframe: c172p, lateral_m: 150.0, altitude_m: 360.0,
     start: {north_m: -300.0, east_m: 150.0, heading_deg: 0.0, airspeed_mps: 50.0}}
model:
  default: jsbsim
  jsbsim: {rate_hz: 120}
environment:
  noise: {position_m: 0.5, velocity_mps: 0.1, attitude_deg: 0.2, airspeed_mps: 0.3}
session:
  duration_s: 240.0
evaluation:
  settle_band_m: 2.0
  cross_track_band_m: 5.0
