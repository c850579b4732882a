<?xml version="1.0"?>
<!--
  cpf_inner_loops.xml: the autopilot inner loops of cpf-guidance, one file for every airframe.

  It stands in for the attitude/TECS layer of a real autopilot (ArduPlane in GUIDED mode):
  the guidance commands a bank angle, an altitude and an airspeed; these loops turn them into
  aileron, elevator, rudder and throttle. Include it in an aircraft file BEFORE its
  <flight_control> (so that the FCS sees this frame's commands):

      <system file="cpf_inner_loops"/>

  Every gain and limit is a property, so one file serves a 5 kg UAV and a C172; the values
  come from aircraft/<airframe>/airframe.yaml and are written from Python after loading
  (cpf_guidance.vehicles.jsbsim). The defaults below are placeholders that fly no
  aircraft well.

  Units: SI and radians everywhere in ap/ (JSBSim's own properties are converted here).
  Sign conventions: positive bank = right wing down; positive aileron-cmd rolls right;
  positive elevator-cmd is nose DOWN (JSBSim's convention); positive rudder-cmd yaws the nose
  LEFT (trailing edge left, Cn_dr < 0) on both airframes shipped with the project. An airframe
  with other conventions uses negative gains.

  ==== Commands (written by the user of the loops) ====
  ap/enable             0 = loops passive: the four fcs/*-cmd-norm properties are passed
                        through untouched (trim and manual control write them), and every
                        integrator is held. 1 = loops fly the aircraft.
  ap/roll-cmd-rad       bank angle command, rad (clipped to +-ap/limits/bank-max-rad here).
  ap/altitude-cmd-m     altitude command, m above the WGS-84 ellipsoid (compared with
                        position/geod-alt-ft). The Python wrapper adds the mission origin.
  ap/airspeed-cmd-mps   true airspeed command, m/s (compared with velocities/vt-fps).

  ==== Loops ====
  Roll:     e_phi = clip(phi_cmd) - phi;  p_cmd = clip(roll-kp * e_phi, +-roll-rate-max);
            aileron = PID(p_cmd - phidot)  [kp roll-rate-kp, ki roll-rate-ki, kd roll-rate-kd]
  Altitude: hdot_cmd = clip(alt-kp * (h_cmd - h), -sink-rate-max, climb-rate-max);
            theta_cmd = clip(PID(hdot_cmd - hdot), pitch-min, pitch-max)  [climb-kp, climb-ki]
            q_cmd = clip(pitch-kp * (theta_cmd - theta) + g sin(phi) tan(phi) / V, +-pitch-rate-max)
            effort = PID(q_cmd - q)  [pitch-rate-kp, pitch-rate-ki]   (nose-up positive)
            elevator = -(effort + elevator-bank-ff * (1/cos(phi) - 1))
  Airspeed: throttle = clip(PID(V_cmd - V) + throttle-climb-ff * hdot_cmd, throttle-min, throttle-max)
            [speed-kp, speed-ki]
  Yaw:      rudder = yaw-rate-kr * washout(r; yaw-washout-rad_s) - yaw-beta-k * beta
  Every command to a surface is clipped to +-ap/limits/<surface>-max (normalized units).

  ==== Anti-windup ====
  Each PID has a <trigger>: its integrator is held while ap/enable is 0, and while its
  (previous frame's) unclipped output is beyond the clip limit with the error pushing further
  out (conditional integration). The climb-rate integrator is also held while the elevator
  saturates, so the outer loop does not wind up behind a saturated inner loop.

  ==== Bumpless engagement ====
  Before setting ap/enable = 1, set the commands to the current state (bank, altitude,
  airspeed) and seed the integrators with the current actuator values:
    ap/roll/rate-pid/initial-integrator-value        = fcs/aileron-cmd-norm
    ap/alt/climb-pid/initial-integrator-value        = attitude/theta-rad
    ap/alt/pitch-rate-pid/initial-integrator-value   = -fcs/elevator-cmd-norm
    ap/speed/pid/initial-integrator-value            = fcs/throttle-cmd-norm
  (JsbsimAircraft.engage() does exactly this after the trim.)

  ==== Gains and limits (all writable) ====
  ap/gains/roll-kp              1/s        roll-rate command per bank error
  ap/gains/roll-rate-kp         s/rad      aileron (norm) per roll-rate error
  ap/gains/roll-rate-ki         1/rad      aileron (norm) per integrated roll-rate error
  ap/gains/roll-rate-kd         s^2/rad    aileron (norm) per roll-rate-error derivative
  ap/gains/alt-kp               1/s        climb-rate command per altitude error
  ap/gains/climb-kp             rad s/m    pitch command per climb-rate error
  ap/gains/climb-ki             rad/m      pitch command per integrated climb-rate error
  ap/gains/pitch-kp             1/s        pitch-rate command per pitch error
  ap/gains/pitch-rate-kp        s/rad      elevator (norm) per pitch-rate error
  ap/gains/pitch-rate-ki        1/rad      elevator (norm) per integrated pitch-rate error
  ap/gains/elevator-bank-ff     -          elevator (norm) per unit of (1/cos(phi) - 1)
  ap/gains/speed-kp             s/m        throttle per airspeed error
  ap/gains/speed-ki             1/m        throttle per integrated airspeed error
  ap/gains/throttle-climb-ff    s/m        throttle per commanded climb rate
  ap/gains/yaw-rate-kr          s/rad      rudder (norm) per washed-out yaw rate
  ap/gains/yaw-washout-rad_s    rad/s      washout corner frequency (1/time constant)
  ap/gains/yaw-beta-k           1/rad      rudder (norm) per sideslip
  ap/limits/bank-max-rad        rad        bank command limit (symmetric)
  ap/limits/roll-rate-max-rad_s rad/s      roll-rate command limit (symmetric)
  ap/limits/climb-rate-max-mps  m/s        climb-rate command limit (positive up)
  ap/limits/sink-rate-max-mps   m/s        sink-rate command limit (positive number)
  ap/limits/pitch-min-rad       rad        pitch command lower limit (negative)
  ap/limits/pitch-max-rad       rad        pitch command upper limit
  ap/limits/pitch-rate-max-rad_s rad/s     pitch-rate command limit (symmetric)
  ap/limits/throttle-min, ap/limits/throttle-max     throttle clip, [0, 1]
  ap/limits/aileron-max, ap/limits/elevator-max, ap/limits/rudder-max   surface clip, norm

  ==== Outputs (read-only signals worth logging) ====
  ap/roll/rate-cmd-rad_s, ap/alt/climb-cmd-mps, ap/alt/pitch-cmd-rad, ap/alt/pitch-rate-cmd-rad_s,
  ap/aileron-norm, ap/elevator-norm, ap/rudder-norm, ap/throttle-norm (what the loops ask,
  before the enable switch), and the windup flags ap/*/windup.
-->
<system name="cpf inner loops">

  <!-- Commands -->
  <property value="0">ap/enable</property>
  <property value="0">ap/roll-cmd-rad</property>
  <property value="0">ap/altitude-cmd-m</property>
  <property value="0">ap/airspeed-cmd-mps</property>

  <!-- Gains: placeholders, overwritten per airframe -->
  <property value="0">ap/gains/roll-kp</property>
  <property value="0">ap/gains/roll-rate-kp</property>
  <property value="0">ap/gains/roll-rate-ki</property>
  <property value="0">ap/gains/roll-rate-kd</property>
  <property value="0">ap/gains/alt-kp</property>
  <property value="0">ap/gains/climb-kp</property>
  <property value="0">ap/gains/climb-ki</property>
  <property value="0">ap/gains/pitch-kp</property>
  <property value="0">ap/gains/pitch-rate-kp</property>
  <property value="0">ap/gains/pitch-rate-ki</property>
  <property value="0">ap/gains/elevator-bank-ff</property>
  <property value="0">ap/gains/speed-kp</property>
  <property value="0">ap/gains/speed-ki</property>
  <property value="0">ap/gains/throttle-climb-ff</property>
  <property value="0">ap/gains/yaw-rate-kr</property>
  <property value="1">ap/gains/yaw-washout-rad_s</property>
  <property value="0">ap/gains/yaw-beta-k</property>

  <!-- Limits -->
  <property value="0.785">ap/limits/bank-max-rad</property>
  <property value="1.0">ap/limits/roll-rate-max-rad_s</property>
  <property value="3.0">ap/limits/climb-rate-max-mps</property>
  <property value="3.0">ap/limits/sink-rate-max-mps</property>
  <property value="-0.26">ap/limits/pitch-min-rad</property>
  <property value="0.35">ap/limits/pitch-max-rad</property>
  <property value="0.5">ap/limits/pitch-rate-max-rad_s</property>
  <property value="0">ap/limits/throttle-min</property>
  <property value="1">ap/limits/throttle-max</property>
  <property value="1">ap/limits/aileron-max</property>
  <property value="1">ap/limits/elevator-max</property>
  <property value="1">ap/limits/rudder-max</property>

  <!-- ================================================================== roll -->
  <channel name="cpf roll">

    <pure_gain name="ap/roll/cmd-clipped-rad">
      <input>ap/roll-cmd-rad</input>
      <gain>1.0</gain>
      <clipto>
        <min>-ap/limits/bank-max-rad</min>
        <max>ap/limits/bank-max-rad</max>
      </clipto>
    </pure_gain>

    <summer name="ap/roll/error-rad">
      <input>ap/roll/cmd-clipped-rad</input>
      <input>-attitude/phi-rad</input>
    </summer>

    <pure_gain name="ap/roll/rate-cmd-rad_s">
      <input>ap/roll/error-rad</input>
      <gain>ap/gains/roll-kp</gain>
      <clipto>
        <min>-ap/limits/roll-rate-max-rad_s</min>
        <max>ap/limits/roll-rate-max-rad_s</max>
      </clipto>
    </pure_gain>

    <summer name="ap/roll/rate-error-rad_s">
      <input>ap/roll/rate-cmd-rad_s</input>
      <input>-velocities/phidot-rad_sec</input>
    </summer>

    <!-- hold while disengaged, or while the aileron saturates with the error pushing out -->
    <fcs_function name="ap/roll/windup">
      <function>
        <or>
          <lt> <property>ap/enable</property> <value>0.5</value> </lt>
          <and>
            <gt>
              <abs> <property>ap/roll/rate-pid</property> </abs>
              <property>ap/limits/aileron-max</property>
            </gt>
            <gt>
              <product>
                <property>ap/roll/rate-error-rad_s</property>
                <property>ap/roll/rate-pid</property>
              </product>
              <value>0</value>
            </gt>
          </and>
        </or>
      </function>
    </fcs_function>

    <pid name="ap/roll/rate-pid">
      <input>ap/roll/rate-error-rad_s</input>
      <kp>ap/gains/roll-rate-kp</kp>
      <ki type="rect">ap/gains/roll-rate-ki</ki>
      <kd>ap/gains/roll-rate-kd</kd>
      <trigger>ap/roll/windup</trigger>
    </pid>

    <pure_gain name="ap/aileron-norm">
      <input>ap/roll/rate-pid</input>
      <gain>1.0</gain>
      <clipto>
        <min>-ap/limits/aileron-max</min>
        <max>ap/limits/aileron-max</max>
      </clipto>
    </pure_gain>

    <switch name="ap/roll/aileron-switch">
      <default value="fcs/aileron-cmd-norm"/>
      <test value="ap/aileron-norm">
        ap/enable GE 0.5
      </test>
      <output>fcs/aileron-cmd-norm</output>
    </switch>

  </channel>

  <!-- ============================================================== altitude -->
  <channel name="cpf altitude">

    <fcs_function name="ap/alt/error-m">
      <function>
        <difference>
          <property>ap/altitude-cmd-m</property>
          <product>
            <property>position/geod-alt-ft</property>
            <value>0.3048</value>
          </product>
        </difference>
      </function>
    </fcs_function>

    <pure_gain name="ap/alt/climb-cmd-mps">
      <input>ap/alt/error-m</input>
      <gain>ap/gains/alt-kp</gain>
      <clipto>
        <min>-ap/limits/sink-rate-max-mps</min>
        <max>ap/limits/climb-rate-max-mps</max>
      </clipto>
    </pure_gain>

    <fcs_function name="ap/alt/climb-error-mps">
      <function>
        <difference>
          <property>ap/alt/climb-cmd-mps</property>
          <product>
            <property>velocities/h-dot-fps</property>
            <value>0.3048</value>
          </product>
        </difference>
      </function>
    </fcs_function>

    <!-- the elevator's own saturation flag, from the previous frame's unclipped command -->
    <fcs_function name="ap/alt/elevator-windup">
      <function>
        <and>
          <gt>
            <abs> <property>ap/alt/elevator-unclipped</property> </abs>
            <property>ap/limits/elevator-max</property>
          </gt>
          <lt>
            <product>
              <property>ap/alt/pitch-rate-error-rad_s</property>
              <property>ap/alt/elevator-unclipped</property>
            </product>
            <value>0</value>
          </lt>
        </and>
      </function>
    </fcs_function>

    <fcs_function name="ap/alt/climb-windup">
      <function>
        <or>
          <lt> <property>ap/enable</property> <value>0.5</value> </lt>
          <property>ap/alt/elevator-windup</property>
          <and>
            <gt> <property>ap/alt/climb-pid</property> <property>ap/limits/pitch-max-rad</property> </gt>
            <gt> <property>ap/alt/climb-error-mps</property> <value>0</value> </gt>
          </and>
          <and>
            <lt> <property>ap/alt/climb-pid</property> <property>ap/limits/pitch-min-rad</property> </lt>
            <lt> <property>ap/alt/climb-error-mps</property> <value>0</value> </lt>
          </and>
        </or>
      </function>
    </fcs_function>

    <pid name="ap/alt/climb-pid">
      <input>ap/alt/climb-error-mps</input>
      <kp>ap/gains/climb-kp</kp>
      <ki type="rect">ap/gains/climb-ki</ki>
      <trigger>ap/alt/climb-windup</trigger>
    </pid>

    <pure_gain name="ap/alt/pitch-cmd-rad">
      <input>ap/alt/climb-pid</input>
      <gain>1.0</gain>
      <clipto>
        <min>ap/limits/pitch-min-rad</min>
        <max>ap/limits/pitch-max-rad</max>
      </clipto>
    </pure_gain>

    <!-- pitch-rate command: pitch error, plus the body pitch rate of a level coordinated turn
         q = g sin(phi) tan(phi) / V (cos(phi) floored at 0.3, V at 5 m/s) -->
    <fcs_function name="ap/alt/pitch-rate-cmd-rad_s">
      <function>
        <sum>
          <product>
            <property>ap/gains/pitch-kp</property>
            <difference>
              <property>ap/alt/pitch-cmd-rad</property>
              <property>attitude/theta-rad</property>
            </difference>
          </product>
          <quotient>
            <product>
              <value>9.80665</value>
              <sin> <property>attitude/phi-rad</property> </sin>
              <sin> <property>attitude/phi-rad</property> </sin>
            </product>
            <product>
              <max>
                <cos> <property>attitude/phi-rad</property> </cos>
                <value>0.3</value>
              </max>
              <max>
                <product> <property>velocities/vt-fps</property> <value>0.3048</value> </product>
                <value>5.0</value>
              </max>
            </product>
          </quotient>
        </sum>
      </function>
      <clipto>
        <min>-ap/limits/pitch-rate-max-rad_s</min>
        <max>ap/limits/pitch-rate-max-rad_s</max>
      </clipto>
    </fcs_function>

    <summer name="ap/alt/pitch-rate-error-rad_s">
      <input>ap/alt/pitch-rate-cmd-rad_s</input>
      <input>-velocities/q-rad_sec</input>
    </summer>

    <fcs_function name="ap/alt/pitch-rate-windup">
      <function>
        <or>
          <lt> <property>ap/enable</property> <value>0.5</value> </lt>
          <property>ap/alt/elevator-windup</property>
        </or>
      </function>
    </fcs_function>

    <pid name="ap/alt/pitch-rate-pid">
      <input>ap/alt/pitch-rate-error-rad_s</input>
      <kp>ap/gains/pitch-rate-kp</kp>
      <ki type="rect">ap/gains/pitch-rate-ki</ki>
      <trigger>ap/alt/pitch-rate-windup</trigger>
    </pid>

    <!-- elevator = -(effort + ff (1/cos(phi) - 1)); positive elevator is nose down -->
    <fcs_function name="ap/alt/elevator-unclipped">
      <function>
        <product>
          <value>-1.0</value>
          <sum>
            <property>ap/alt/pitch-rate-pid</property>
            <product>
              <property>ap/gains/elevator-bank-ff</property>
              <difference>
                <quotient>
                  <value>1.0</value>
                  <max>
                    <cos> <property>attitude/phi-rad</property> </cos>
                    <value>0.5</value>
                  </max>
                </quotient>
                <value>1.0</value>
              </difference>
            </product>
          </sum>
        </product>
      </function>
    </fcs_function>

    <pure_gain name="ap/elevator-norm">
      <input>ap/alt/elevator-unclipped</input>
      <gain>1.0</gain>
      <clipto>
        <min>-ap/limits/elevator-max</min>
        <max>ap/limits/elevator-max</max>
      </clipto>
    </pure_gain>

    <switch name="ap/alt/elevator-switch">
      <default value="fcs/elevator-cmd-norm"/>
      <test value="ap/elevator-norm">
        ap/enable GE 0.5
      </test>
      <output>fcs/elevator-cmd-norm</output>
    </switch>

  </channel>

  <!-- ============================================================== airspeed -->
  <channel name="cpf airspeed">

    <fcs_function name="ap/speed/error-mps">
      <function>
        <difference>
          <property>ap/airspeed-cmd-mps</property>
          <product>
            <property>velocities/vt-fps</property>
            <value>0.3048</value>
          </product>
        </difference>
      </function>
    </fcs_function>

    <fcs_function name="ap/speed/windup">
      <function>
        <or>
          <lt> <property>ap/enable</property> <value>0.5</value> </lt>
          <and>
            <gt> <property>ap/speed/throttle-unclipped</property> <property>ap/limits/throttle-max</property> </gt>
            <gt> <property>ap/speed/error-mps</property> <value>0</value> </gt>
          </and>
          <and>
            <lt> <property>ap/speed/throttle-unclipped</property> <property>ap/limits/throttle-min</property> </lt>
            <lt> <property>ap/speed/error-mps</property> <value>0</value> </lt>
          </and>
        </or>
      </function>
    </fcs_function>

    <pid name="ap/speed/pid">
      <input>ap/speed/error-mps</input>
      <kp>ap/gains/speed-kp</kp>
      <ki type="rect">ap/gains/speed-ki</ki>
      <trigger>ap/speed/windup</trigger>
    </pid>

    <fcs_function name="ap/speed/throttle-unclipped">
      <function>
        <sum>
          <property>ap/speed/pid</property>
          <product>
            <property>ap/gains/throttle-climb-ff</property>
            <property>ap/alt/climb-cmd-mps</property>
          </product>
        </sum>
      </function>
    </fcs_function>

    <pure_gain name="ap/throttle-norm">
      <input>ap/speed/throttle-unclipped</input>
      <gain>1.0</gain>
      <clipto>
        <min>ap/limits/throttle-min</min>
        <max>ap/limits/throttle-max</max>
      </clipto>
    </pure_gain>

    <switch name="ap/speed/throttle-switch">
      <default value="fcs/throttle-cmd-norm"/>
      <test value="ap/throttle-norm">
        ap/enable GE 0.5
      </test>
      <output>fcs/throttle-cmd-norm</output>
    </switch>

  </channel>

  <!-- =================================================== yaw damper / turn coordination -->
  <channel name="cpf yaw">

    <washout_filter name="ap/yaw/r-washout-rad_s">
      <input>velocities/r-rad_sec</input>
      <c1>ap/gains/yaw-washout-rad_s</c1>
    </washout_filter>

    <fcs_function name="ap/yaw/rudder-unclipped">
      <function>
        <difference>
          <product>
            <property>ap/gains/yaw-rate-kr</property>
            <property>ap/yaw/r-washout-rad_s</property>
          </product>
          <product>
            <property>ap/gains/yaw-beta-k</property>
            <property>aero/beta-rad</property>
          </product>
        </difference>
      </function>
    </fcs_function>

    <pure_gain name="ap/rudder-norm">
      <input>ap/yaw/rudder-unclipped</input>
      <gain>1.0</gain>
      <clipto>
        <min>-ap/limits/rudder-max</min>
        <max>ap/limits/rudder-max</max>
      </clipto>
    </pure_gain>

    <switch name="ap/yaw/rudder-switch">
      <default value="fcs/rudder-cmd-norm"/>
      <test value="ap/rudder-norm">
        ap/enable GE 0.5
      </test>
      <output>fcs/rudder-cmd-norm</output>
    </switch>

  </channel>

</system>
