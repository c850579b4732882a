<?xml version="1.0"?>
<!--
  cpfuav_prop16x10: a generic 16 x 10 inch two-blade fixed-pitch propeller for cpfuav.

  Written for cpf-guidance from a two-parameter shape, not from measured data:
    C_T(J) = 0.100 (1 - (J/0.85)^1.6)            for J <= 0.85 (zero thrust at J = 0.85,
             -0.160 (J - 0.85)/0.85               beyond: windmilling)
    C_P(J) = 0.053 (1 - 0.727 (J/0.85)^2)        (zero power near J = 1.0)
  giving a peak efficiency J C_T / C_P of about 0.76 at J = 0.6, the order of thin electric
  propellers of that pitch/diameter ratio (0.63). See aircraft/cpfuav/README.md.

  Ixx: a real 16" propeller plus motor rotor is about 4e-4 kg m^2. JSBSim's trim marches the
  engine to a steady state with a 0.5 s explicit step (FGPropulsion::GetSteadyState), which
  diverges for a stiff, light rotor (JSBSim issue #191): with this motor the trim fails at
  0.001 slug ft^2 and succeeds from 0.002 (measured). 0.006 slug ft^2 (0.0081 kg m^2)
  keeps a 3x margin and the project's rule (>= 0.005); the price is a slower RPM
  response (t63 about 1.3 s) and a larger gyroscopic moment than the real propeller's.
-->
<propeller name="cpfuav_prop16x10">
  <ixx unit="SLUG*FT2"> 0.006 </ixx>
  <diameter unit="IN"> 16 </diameter>
  <numblades> 2 </numblades>
  <constspeed> 0 </constspeed>

  <table name="C_THRUST" type="internal">
    <tableData>
        0.00    0.1000
        0.10    0.0967
        0.20    0.0901
        0.30    0.0811
        0.40    0.0701
        0.50    0.0572
        0.60    0.0427
        0.70    0.0267
        0.80    0.0092
        0.90   -0.0094
        1.00   -0.0282
        1.10   -0.0471
        1.20   -0.0659
        1.30   -0.0847
        1.40   -0.1035
    </tableData>
  </table>

  <table name="C_POWER" type="internal">
    <tableData>
        0.00    0.0530
        0.10    0.0525
        0.20    0.0509
        0.30    0.0482
        0.40    0.0445
        0.50    0.0397
        0.60    0.0338
        0.70    0.0269
        0.80    0.0189
        0.90    0.0098
        1.00   -0.0003
        1.10   -0.0115
        1.20   -0.0238
        1.30   -0.0371
        1.40   -0.0515
    </tableData>
  </table>
</propeller>
