<?xml version="1.0"?>
<!--
  cpfuav_motor: an outrunner brushless DC motor on a 6S LiPo pack, for cpfuav.

  JSBSim's brushless_dc_motor (Drela's first-order motor model):
    I = (throttle * maxvolts - RPM / Kv) / R,   Q = (I - I0) / Kv
  Kv 380 rpm/V is the class of 5-6 kg, 16" propeller UAV motors. R = 0.16 ohm lumps the
  winding (~0.05 ohm), the ESC, the wiring and the pack's internal resistance, and is chosen
  so that full throttle gives about 900 W electrical at 20 m/s (climb about 6 m/s at 5 kg);
  see aircraft/cpfuav/README.md for the sizing.
-->
<brushless_dc_motor name="cpfuav_motor">
  <velocityconstant> 380 </velocityconstant>
  <coilresistance> 0.16 </coilresistance>
  <noloadcurrent> 1.0 </noloadcurrent>
  <maxvolts> 22.2 </maxvolts>
</brushless_dc_motor>
