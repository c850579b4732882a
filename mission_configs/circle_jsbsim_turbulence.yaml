# circle_jsbsim_turbulence: circle_jsbsim.yaml in light turbulence (Tustin), no steady wind: on a circle a
# steady wind would ask the inner aircraft for less than 14 m/s of airspeed downwind.
#
# Three cpfuav (JSBSim, 20 m/s) on concentric circles keeping a radial line: θ_i − θ_j → 0
# means the same bearing from the centre. Calm air; circle_jsbsim_turbulence.yaml is the same
# mission in light turbulence.
#
# Geometry. Reference circle of 150 m radius, clockwise; offsets d = −25, 0, +25 m (positive
# is to the right of the direction of travel, i.e. towards the centre of a clockwise circle),
# so radii 175, 150 and 125 m. Holding the radial line means ground speeds in proportion to
# the radius: v_d (1 − κ d) = 23.3, 20 and 16.7 m/s, inside the 14-28 m/s envelope with
# room for v_r,max = 2 m/s (scaled by the same factor) and for catching up. Steady banks
# atan(v² / (g R)): 17.6° outer, 15.2° middle, 12.8° inner; the 45° limit leaves room.
# The aircraft start near the south point, flying west, 60-130 m apart along the circle and
# 5-25 m off their circles.
#
# Guidance as in default.yaml (ε1 = 15 m, K_p = 0.4/s). With the look-ahead point on the
# circle the aircraft itself rides a chord, ε1²/(2R) = 0.6-0.9 m inside its circle: a steady
# cross-track error of that size is the law's, not the airframe's. Coordination: chain 1–2–3 (λ2 = 1), k_c = 0.2/s,
# v_r,max = 2 m/s, β = 0.3, μ = 0.1 m, T_max = 5 s.
name: circle_jsbsim_turbulence
description: Three cpfuav on JSBSim, concentric circles, radial formation, self-triggered, light turbulence
seed: 2
origin: {lat_deg: 38.7, lon_deg: -9.14, alt_m: 50.0}
path:
  type: circle
  center_ne_m: [0.0, 0.0]
  radius_m: 150.0
  clockwise: true
  start_bearing_deg: 180.0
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
  topology: chain
aircraft:
  - {id: 1, airframe: cpfuav, lateral_m: -25.0, altitude_m: 100.0,
     start: {north_m: -190.0, east_m: 60.0, heading_deg: 280.0, airspeed_mps: 20.0}}
  - {id: 2, airframe: cpfuav, lateral_m: 0.0, altitude_m: 110.0,
     start: {north_m: -145.0, east_m: -20.0, heading_deg: 265.0, airspeed_mps: 20.0}}
  - {id: 3, airframe: cpfuav, lateral_m: 25.0, altitude_m: 120.0,
     start: {north_m: -110.0, east_m: 90.0, heading_deg: 290.0, airspeed_mps: 20.0}}
model:
  default: jsbsim
  jsbsim: {rate_hz: 120}
environment:
  turbulence: {model: tustin, severity: light}   # MIL-F-8785C light: 25 ft/s at 20 ft, index 3
  noise: {position_m: 0.2, velocity_mps: 0.05, attitude_deg: 0.2, airspeed_mps: 0.2}
session:
  duration_s: 180.0
evaluation:
  settle_band_m: 1.0
  cross_track_band_m: 5.0
