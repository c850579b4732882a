# unicycle: the paper's kinematic aircraft (unicycle + first-order lags). Limits only: no
# JSBSim model, no inner loops. Airspeed 1-30 m/s as the core's own unicycle defaults.
name: unicycle
limits:
  bank_limit_deg: 60
  airspeed_min_mps: 1.0
  airspeed_cruise_mps: 5.0
  airspeed_max_mps: 30.0
  stall_speed_mps: 0.5
  climb_rate_max_mps: 5.0
  sink_rate_max_mps: 5.0
