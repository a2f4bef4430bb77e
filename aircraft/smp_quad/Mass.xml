<?xml version="1.0"?>
<!-- F450 data. Structural frame: x aft, y right, z up; the CG is the origin. -->
<mass_balance>
  <ixx unit="KG*M2">0.0190</ixx>
  <iyy unit="KG*M2">0.0190</iyy>
  <izz unit="KG*M2">0.0252</izz>
  <ixy unit="KG*M2">0.0</ixy>
  <ixz unit="KG*M2">0.0</ixz>
  <iyz unit="KG*M2">0.0</iyz>
  <emptywt unit="KG">1.4</emptywt>
  <location name="CG" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
  <!-- Payload at the CG, weight set at run time (inertia/pointmass-weight-lbs[0]). -->
  <pointmass name="payload">
    <weight unit="KG">0.0</weight>
    <location unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
  </pointmass>
</mass_balance>
