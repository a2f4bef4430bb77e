<?xml version="1.0"?>
<!--
  ground-effect: extra lift (T_IGE - T_OGE) along body up, magnitude from the FCS
                 (fcs/smp/ground-effect-force-lbs), acting at the CG.
  push-north/east/down: external disturbance force in the local NED frame, set by the harness
                 (external_reactions/push-*/magnitude, lbs), held until changed.
-->
<external_reactions>
  <force name="ground-effect" frame="BODY">
    <function>
      <property>fcs/smp/ground-effect-force-lbs</property>
    </function>
    <location unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
    <direction> <x>0.0</x> <y>0.0</y> <z>-1.0</z> </direction>
  </force>
  <force name="push-north" frame="LOCAL">
    <location unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
    <direction> <x>1.0</x> <y>0.0</y> <z>0.0</z> </direction>
  </force>
  <force name="push-east" frame="LOCAL">
    <location unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
    <direction> <x>0.0</x> <y>1.0</y> <z>0.0</z> </direction>
  </force>
  <force name="push-down" frame="LOCAL">
    <location unit="M"> <x>0.0</x> <y>0.0</y> <z>0.0</z> </location>
    <direction> <x>0.0</x> <y>0.0</y> <z>1.0</z> </direction>
  </force>
</external_reactions>
