<?xml version="1.0"?>
<!--
  cpfuav: the cpf-guidance project's own small electric fixed-wing UAV.

  Written from scratch for cpf-guidance (no third-party aircraft file was copied): a 2.5 m
  span, 5.0 kg, high-wing tractor monoplane with a conventional tail, cruising at 20 m/s.
  Every number below is an estimate or a hand calculation; aircraft/cpfuav/README.md says
  where each one comes from, and gives the trimmed envelope as measured by
  tools/airframe_envelope.py.

  Structural frame (JSBSim): x aft from the nose, y right, z up, metres.
  The aerodynamic reference point is the centre of gravity, so Cm(alpha) carries the static
  margin (13 % of the chord).
-->
<fdm_config name="cpfuav" version="2.0" release="ALPHA">

  <fileheader>
    <author> cpf-guidance </author>
    <filecreationdate> 2026-01-01 </filecreationdate>
    <version> 1.0 </version>
    <description> Small electric fixed-wing UAV, 2.5 m span, 5 kg, cruise 20 m/s </description>
    <note> Estimated data for simulation research; not a flying aircraft. </note>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.75 </wingarea>
    <wingspan unit="M"> 2.5 </wingspan>
    <chord unit="M"> 0.30 </chord>
    <htailarea unit="M2"> 0.14 </htailarea>
    <htailarm unit="M"> 0.875 </htailarm>
    <vtailarea unit="M2"> 0.08 </vtailarea>
    <vtailarm unit="M"> 0.875 </vtailarm>
    <location name="AERORP" unit="M">
      <x> 0.50 </x> <y> 0 </y> <z> 0 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.10 </x> <y> 0 </y> <z> 0.05 </z>
    </location>
    <location name="VRP" unit="M">
      <x> 0.50 </x> <y> 0 </y> <z> 0 </z>
    </location>
  </metrics>

  <mass_balance>
    <!-- radii-of-gyration estimate, see README: wing 1.4 kg spread over the span,
         motor forward and tail aft along a 1.5 m fuselage -->
    <ixx unit="KG*M2"> 0.75 </ixx>
    <iyy unit="KG*M2"> 0.60 </iyy>
    <izz unit="KG*M2"> 1.30 </izz>
    <ixy unit="KG*M2"> 0 </ixy>
    <ixz unit="KG*M2"> 0 </ixz>
    <iyz unit="KG*M2"> 0 </iyz>
    <emptywt unit="KG"> 5.0 </emptywt>
    <location name="CG" unit="M">
      <x> 0.50 </x> <y> 0 </y> <z> 0 </z>
    </location>
  </mass_balance>

  <!-- no landing gear: the aircraft starts and ends in the air; these points only keep a
       crashed aircraft from passing through the ground -->
  <ground_reactions>
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> 0.0 </x> <y> 0 </y> <z> -0.08 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="BELLY">
      <location unit="M"> <x> 0.50 </x> <y> 0 </y> <z> -0.10 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="M"> <x> 1.45 </x> <y> 0 </y> <z> -0.04 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_TIP">
      <location unit="M"> <x> 0.50 </x> <y> -1.25 </y> <z> 0.08 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_TIP">
      <location unit="M"> <x> 0.50 </x> <y> 1.25 </y> <z> 0.08 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.4 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <engine file="cpfuav_motor">
      <thruster file="cpfuav_prop16x10">
        <location unit="M"> <x> -0.03 </x> <y> 0 </y> <z> 0 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 0 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <!-- the project's inner loops (bank, altitude, airspeed hold, yaw damper) -->
  <system file="cpf_inner_loops"/>

  <flight_control name="cpfuav FCS">
    <!-- servos: first-order lag 40 rad/s (25 ms) and 10 (norm)/s rate limit -->
    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input>fcs/elevator-cmd-norm</input>
        <input>fcs/pitch-trim-cmd-norm</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>
      <actuator name="fcs/elevator-actuator">
        <input>fcs/pitch-trim-sum</input>
        <lag>40</lag>
        <rate_limit>10</rate_limit>
        <clipto> <min>-1</min> <max>1</max> </clipto>
        <output>fcs/elevator-pos-norm</output>
      </actuator>
      <pure_gain name="fcs/elevator-scale">
        <input>fcs/elevator-pos-norm</input>
        <gain>0.4363</gain> <!-- +-25 deg, trailing edge down for positive command -->
        <output>fcs/elevator-pos-rad</output>
      </pure_gain>
    </channel>

    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input>fcs/aileron-cmd-norm</input>
        <input>fcs/roll-trim-cmd-norm</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>
      <actuator name="fcs/aileron-actuator">
        <input>fcs/roll-trim-sum</input>
        <lag>40</lag>
        <rate_limit>10</rate_limit>
        <clipto> <min>-1</min> <max>1</max> </clipto>
        <output>fcs/left-aileron-pos-norm</output>
      </actuator>
      <pure_gain name="fcs/left-aileron-scale">
        <input>fcs/left-aileron-pos-norm</input>
        <gain>0.3491</gain> <!-- +-20 deg, left aileron down for positive command -->
        <output>fcs/left-aileron-pos-rad</output>
      </pure_gain>
      <pure_gain name="fcs/right-aileron-scale">
        <input>fcs/left-aileron-pos-norm</input>
        <gain>-0.3491</gain>
        <output>fcs/right-aileron-pos-rad</output>
      </pure_gain>
    </channel>

    <channel name="Yaw">
      <summer name="fcs/yaw-trim-sum">
        <input>fcs/rudder-cmd-norm</input>
        <input>fcs/yaw-trim-cmd-norm</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>
      <actuator name="fcs/rudder-actuator">
        <input>fcs/yaw-trim-sum</input>
        <lag>40</lag>
        <rate_limit>10</rate_limit>
        <clipto> <min>-1</min> <max>1</max> </clipto>
        <output>fcs/rudder-pos-norm</output>
      </actuator>
      <pure_gain name="fcs/rudder-scale">
        <input>fcs/rudder-pos-norm</input>
        <gain>0.4363</gain> <!-- +-25 deg, trailing edge left for positive command -->
        <output>fcs/rudder-pos-rad</output>
      </pure_gain>
    </channel>
  </flight_control>

  <aerodynamics>

    <axis name="DRAG">
      <function name="aero/coefficient/CD_alpha">
        <description>Drag vs alpha: CD0 0.028 + CL^2/(pi e AR), e 0.8, AR 8.33; separated flow past stall</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
              -1.5708   1.300
              -0.7854   0.950
              -0.3500   0.300
              -0.2600   0.180
              -0.2094   0.100
              -0.1745   0.0488
              -0.0873   0.0300
               0.0000   0.0310
               0.0873   0.0517
               0.1396   0.0735
               0.1745   0.0879
               0.2094   0.0968
               0.2443   0.140
               0.2793   0.200
               0.3500   0.300
               0.5236   0.550
               0.7854   0.950
               1.5708   1.300
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/CD_beta">
        <description>Drag due to sideslip</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/mag-beta-rad</property>
          <value>0.15</value>
        </product>
      </function>
      <function name="aero/coefficient/CD_de">
        <description>Drag due to elevator deflection</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/mag-elevator-pos-rad</property>
          <value>0.03</value>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/coefficient/CY_beta">
        <description>Side force due to sideslip (fin and fuselage)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/beta-rad</property>
          <value>-0.35</value>
        </product>
      </function>
      <function name="aero/coefficient/CY_dr">
        <description>Side force due to rudder</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>0.14</value>
        </product>
      </function>
      <function name="aero/coefficient/CY_p">
        <description>Side force due to roll rate</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <value>-0.05</value>
        </product>
      </function>
      <function name="aero/coefficient/CY_r">
        <description>Side force due to yaw rate</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <value>0.20</value>
        </product>
      </function>
    </axis>

    <axis name="LIFT">
      <function name="aero/coefficient/CL_alpha">
        <description>Lift vs alpha: CL0 0.25, 5.2 /rad, CLmax 1.20 at 12 deg, gentle break</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
              -1.5708   0.000
              -0.7854  -0.700
              -0.3500  -0.600
              -0.2600  -0.780
              -0.2094  -0.800
              -0.1745  -0.660
              -0.0873  -0.204
               0.0000   0.250
               0.0873   0.704
               0.1396   0.976
               0.1745   1.120
               0.2094   1.200
               0.2443   1.100
               0.2793   0.950
               0.3500   0.850
               0.5236   0.850
               0.7854   0.750
               1.5708   0.000
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/CL_de">
        <description>Lift due to elevator</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/elevator-pos-rad</property>
          <value>0.34</value>
        </product>
      </function>
      <function name="aero/coefficient/CL_q">
        <description>Lift due to pitch rate</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value>4.0</value>
        </product>
      </function>
      <function name="aero/coefficient/CL_adot">
        <description>Lift due to alpha rate</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/ci2vel</property>
          <property>aero/alphadot-rad_sec</property>
          <value>1.5</value>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/coefficient/Cl_beta">
        <description>Roll due to sideslip (dihedral 3 deg, high wing)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/beta-rad</property>
          <value>-0.07</value>
        </product>
      </function>
      <function name="aero/coefficient/Cl_p">
        <description>Roll damping</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <value>-0.55</value>
        </product>
      </function>
      <function name="aero/coefficient/Cl_r">
        <description>Roll due to yaw rate: 0.02 + CL/4</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
              -0.2094  -0.180
              -0.0873  -0.031
               0.0000   0.0825
               0.0873   0.196
               0.1396   0.264
               0.2094   0.320
               0.3500   0.2325
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/Cl_da">
        <description>Roll due to aileron (50-95 % semispan, 25 % chord)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/left-aileron-pos-rad</property>
          <value>0.25</value>
        </product>
      </function>
      <function name="aero/coefficient/Cl_dr">
        <description>Roll due to rudder</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>0.009</value>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/coefficient/Cm_alpha">
        <description>Pitch vs alpha: -0.70 /rad (13 % static margin), nose-down break past stall; zero at alpha 0 (tail incidence)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
              -1.5708   1.200
              -0.6000   0.600
              -0.3500   0.315
              -0.2100   0.147
               0.0000   0.000
               0.2100  -0.147
               0.3500  -0.315
               0.6000  -0.600
               1.5708  -1.200
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/Cm_q">
        <description>Pitch damping</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value>-12.0</value>
        </product>
      </function>
      <function name="aero/coefficient/Cm_adot">
        <description>Pitch due to alpha rate (downwash lag)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/ci2vel</property>
          <property>aero/alphadot-rad_sec</property>
          <value>-4.8</value>
        </product>
      </function>
      <function name="aero/coefficient/Cm_de">
        <description>Pitch due to elevator</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>fcs/elevator-pos-rad</property>
          <value>-1.0</value>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/coefficient/Cn_beta">
        <description>Weathercock stability (fin minus fuselage)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/beta-rad</property>
          <value>0.07</value>
        </product>
      </function>
      <function name="aero/coefficient/Cn_p">
        <description>Yaw due to roll rate: -CL/8</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
              -0.2094   0.100
              -0.0873   0.0255
               0.0000  -0.0312
               0.0873  -0.088
               0.1396  -0.122
               0.2094  -0.150
               0.3500  -0.106
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/coefficient/Cn_r">
        <description>Yaw damping</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <value>-0.09</value>
        </product>
      </function>
      <function name="aero/coefficient/Cn_da">
        <description>Adverse yaw due to aileron</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/left-aileron-pos-rad</property>
          <value>-0.012</value>
        </product>
      </function>
      <function name="aero/coefficient/Cn_dr">
        <description>Yaw due to rudder</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>-0.052</value>
        </product>
      </function>
    </axis>

  </aerodynamics>

</fdm_config>
