# default_turbulence: default.yaml in light turbulence (JSBSim's Tustin Dryden model, the one
# ArduPilot's SITL uses) with a 4 m/s steady crosswind from the west (the law is kinematic
# over the ground: course and ground speed, airspeed from the wind estimate).
#
# The default mission (DESIGN.md): the paper's three-aircraft parallel-line formation (Fig. 3)
# flown at a realistic speed by three of the project's own UAVs (aircraft/cpfuav: cruise
# 20 m/s, 14-28 m/s, bank limit 45°) on JSBSim, self-triggered coordination.
#
# Geometry. Reference line heading North through the origin; the aircraft fly parallel lines
# 40 m apart (d = −40, 0, +40 m), line abreast (s_i = 0), 10 m apart in height. They start
# spread out along the track (150 m between first and last) and across it (10-30 m off their
# lines, headings off by up to 20°), trimmed at cruise speed; γ_i(0) is the nearest point of
# each aircraft's line, so θ starts 150 m apart.
#
# Path following, tuned for a 20 m/s fixed wing with a 45° bank limit (MATH.md: the paper's
# ε1 = 0.3 m, K_p = I is not flyable). ε1 = 15 m is the look-ahead: the heading converges at
# about v/ε1 = 1.3 rad/s, below the bank loop's ≈ 2 rad/s (t63 0.5 s); a 10 m cross-track
# error asks for about 30° of bank (ω = k2 e2 / ε1). Larger ε1 is smoother but, on curved
# paths, the aircraft rides a chord ε1²/(2R) inside the curve (the look-ahead point is on the
# path): 2 m at R = 150 m for ε1 = 25 m; smaller ε1 (10-12 m) starts to saturate the bank and
# reacts more to turbulence (measured, see tools/jsbsim_table.py). K_p = 0.4/s: an
# along-track error of 15 m already asks for the whole 14-28 m/s envelope.
#
# Coordination. v_r = sat(−k_c q, ±v_r,max): k_c = 0.2/s (the slowest consensus mode of the
# paper's star topology 1–2, 1–3 has λ2 = 1, so a 5 s time constant), v_r,max = 3 m/s so that
# v_d + v_r stays within 17-23 m/s and the aircraft keep 3-5 m/s of airspeed envelope to
# catch their virtual targets. β = 0.3, μ = 0.1 m (the mixed rule's floor: a quiet steady
# state, final spread well inside 1 m), T_max = 5 s (a refresh bounds a neighbour's view's
# age when messages are lost).
#
# Sensors: small EKF-like errors on position, velocity, attitude and airspeed. Calm air; see
# default_turbulence.yaml for the same mission in light turbulence.
name: default_turbulence
description: Three cpfuav on JSBSim, paper Fig. 3 parallel lines at 20 m/s, self-triggered, light turbulence + 4 m/s crosswind
seed: 1
origin: {lat_deg: 38.7, lon_deg: -9.14, alt_m: 50.0}
path:
  type: line
  start_ne_m: [0.0, 0.0]
  heading_deg: 0.0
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
  lower_bound_s: auto
  refresh_s: 5.0
  gain_per_s: 0.2
  vr_max_mps: 3.0
  topology:
    edges: [[1, 2], [1, 3]]
aircraft:
  - {id: 1, airframe: cpfuav, lateral_m: -40.0, altitude_m: 100.0,
     start: {north_m: -60.0, east_m: -60.0, heading_deg: 15.0, airspeed_mps: 20.0}}
  - {id: 2, airframe: cpfuav, lateral_m: 0.0, altitude_m: 110.0,
     start: {north_m: 0.0, east_m: 25.0, heading_deg: -20.0, airspeed_mps: 20.0}}
  - {id: 3, airframe: cpfuav, lateral_m: 40.0, altitude_m: 120.0,
     start: {north_m: -150.0, east_m: 30.0, heading_deg: 0.0, airspeed_mps: 20.0}}
model:
  default: jsbsim
  jsbsim: {rate_hz: 120}
environment:
  wind: {north_mps: 0.0, east_mps: 4.0, down_mps: 0.0}   # air moving east: from the west
  turbulence: {model: tustin, severity: light}   # MIL-F-8785C light: 25 ft/s at 20 ft, index 3
  noise: {position_m: 0.2, velocity_mps: 0.05, attitude_deg: 0.2, airspeed_mps: 0.2}
session:
  duration_s: 180.0
evaluation:
  settle_band_m: 1.0
  cross_track_band_m: 5.0
