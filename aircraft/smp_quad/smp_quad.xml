<?xml version="1.0"?>
<!--
  smp_quad: X-frame quadrotor with the physical data of JSBSim's shipped F450
  (1.4 kg, Ixx = Iyy = 0.019, Izz = 0.0252 kg m^2, arms 0.1651 m, DJI E305 motors, DJI 9450 props).
  The attitude-stabilised inner loop, dead band, motor lag and ground effect live in
  FlightControl.xml (JSBSim FCS, runs at the physics rate, before propulsion reads it).
  See aircraft/README.md for every number and property.
-->
<fdm_config name="smp_quad" version="2.0" release="BETA">
  <fileheader>
    <author>smp-sitl</author>
    <description>Quadrotor for the smp-sitl harness (F450 physical data)</description>
  </fileheader>

  <metrics file="Metrics"/>
  <mass_balance file="Mass"/>
  <ground_reactions file="Gear"/>
  <propulsion file="Propulsion"/>
  <flight_control file="FlightControl"/>
  <aerodynamics file="Aero"/>
  <external_reactions file="External"/>
</fdm_config>
