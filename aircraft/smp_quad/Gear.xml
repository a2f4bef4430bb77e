<?xml version="1.0"?>
<!--
  Four skid feet (BOGEY, high rolling friction: they do not roll) 6.5 cm below the CG, so the
  rotor discs sit 9 cm above the ground at rest, plus STRUCTURE points at the four motor pods and
  on top of the body so that a tip-over or an inverted crash rests on the frame.
  Springs are sized for a 1.4 kg vehicle at 360 Hz: 4 x 2000 N/m (static deflection ~1.7 mm,
  natural frequency ~12 Hz, well below the physics rate), damping ~0.75 of critical on
  compression and more on rebound, so hard impacts do not bounce.
-->
<ground_reactions>
  <contact type="BOGEY" name="skid_front_right">
    <location unit="M"> <x>-0.10</x> <y>0.10</y> <z>-0.065</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <rolling_friction>0.6</rolling_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
    <max_steer unit="DEG">0</max_steer>
    <brake_group>NONE</brake_group>
    <retractable>0</retractable>
  </contact>
  <contact type="BOGEY" name="skid_aft_left">
    <location unit="M"> <x>0.10</x> <y>-0.10</y> <z>-0.065</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <rolling_friction>0.6</rolling_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
    <max_steer unit="DEG">0</max_steer>
    <brake_group>NONE</brake_group>
    <retractable>0</retractable>
  </contact>
  <contact type="BOGEY" name="skid_front_left">
    <location unit="M"> <x>-0.10</x> <y>-0.10</y> <z>-0.065</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <rolling_friction>0.6</rolling_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
    <max_steer unit="DEG">0</max_steer>
    <brake_group>NONE</brake_group>
    <retractable>0</retractable>
  </contact>
  <contact type="BOGEY" name="skid_aft_right">
    <location unit="M"> <x>0.10</x> <y>0.10</y> <z>-0.065</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <rolling_friction>0.6</rolling_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
    <max_steer unit="DEG">0</max_steer>
    <brake_group>NONE</brake_group>
    <retractable>0</retractable>
  </contact>
  <contact type="STRUCTURE" name="pod_front_right">
    <location unit="M"> <x>-0.1651</x> <y>0.1651</y> <z>0.025</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
  </contact>
  <contact type="STRUCTURE" name="pod_aft_left">
    <location unit="M"> <x>0.1651</x> <y>-0.1651</y> <z>0.025</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
  </contact>
  <contact type="STRUCTURE" name="pod_front_left">
    <location unit="M"> <x>-0.1651</x> <y>-0.1651</y> <z>0.025</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
  </contact>
  <contact type="STRUCTURE" name="pod_aft_right">
    <location unit="M"> <x>0.1651</x> <y>0.1651</y> <z>0.025</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
  </contact>
  <contact type="STRUCTURE" name="top">
    <location unit="M"> <x>0.0</x> <y>0.0</y> <z>0.06</z> </location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.6</dynamic_friction>
    <spring_coeff unit="N/M">2000</spring_coeff>
    <damping_coeff unit="N/M/SEC">40</damping_coeff>
    <damping_coeff_rebound unit="N/M/SEC">80</damping_coeff_rebound>
  </contact>
</ground_reactions>
