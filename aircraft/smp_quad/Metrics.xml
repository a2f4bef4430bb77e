<?xml version="1.0"?>
<!-- Reference area for body drag: 0.04 m^2 with CD = 1 (see Aero.xml). -->
<metrics>
  <wingarea unit="M2">0.04</wingarea>
  <wingspan unit="M">0.45</wingspan>
  <chord unit="M">0.1</chord>
  <location name="AERORP" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
  <location name="EYEPOINT" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
  <location name="VRP" unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
</metrics>
