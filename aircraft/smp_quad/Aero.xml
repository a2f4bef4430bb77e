<?xml version="1.0"?>
<!--
  Body drag only, opposite the air-relative velocity (JSBSim's DRAG axis):
  D = qbar * S * CD (S = 0.04 m^2, CD = 1: 0.0245 N/(m/s)^2 at sea level)
    + k_lin * V (k_lin = 0.25 N/(m/s): rotor/induced drag, makes small pushes decay).
-->
<aerodynamics>
  <axis name="DRAG">
    <function name="aero/force/smp-drag-quadratic">
      <description>quadratic body drag</description>
      <product>
        <property>aero/qbar-area</property>
        <value>1.0</value>
      </product>
    </function>
    <function name="aero/force/smp-drag-linear">
      <description>linear drag, 0.25 N/(m/s) = 0.017128 lbf/(ft/s)</description>
      <product>
        <property>velocities/vt-fps</property>
        <value>0.017128</value>
      </product>
    </function>
  </axis>
  <!-- No aerodynamic moments. The empty axis only declares the moment frame (body, JSBSim's
       default), so that JSBSim does not print its "set by default" notice on stdout, where it
       broke the JSON output of the benchmarks. -->
  <axis name="ROLL"/>
</aerodynamics>
