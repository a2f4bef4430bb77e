<?xml version="1.0"?>
<!--
  smp_quad inner loop, all in JSBSim's FCS (runs every physics step, before propulsion reads
  fcs/throttle-pos-norm[i], so a command written before run() acts in that same step):

    angle (or body-rate) command -> P angle loop -> rate reference -> PID rate loop
    -> X mixer -> clip [idle, 1] -> first-order motor/ESC lag -> motor gain -> throttle-pos-norm[i]

  thrust-cmd-norm in [0, 1] maps to the collective throttle with a dead band:
    cmd <= deadband:  throttle = idle, attitude loop off (rate errors gated, integrators reset)
    cmd >  deadband:  throttle = idle + (cmd - deadband) / (1 - deadband) * (1 - idle)
  Ground effect (Cheeseman-Bennett, bounded at 1.25) adds (gain - 1) * rotor thrust along body
  up through external_reactions/ground-effect.
  Motor order: 1 FR, 2 AL, 3 FL, 4 AR (as the F450). Numbers and properties: aircraft/README.md.
-->
<flight_control name="smp_quad inner loop">

  <!-- ===== interface: commands (written by harness/dynamics/fdm.py) ===== -->
  <property value="0.0">fcs/smp/roll-cmd-rad</property>
  <property value="0.0">fcs/smp/pitch-cmd-rad</property>
  <property value="0.0">fcs/smp/yaw-cmd-rad</property>
  <property value="0.0">fcs/smp/yaw-rate-cmd-radps</property>
  <property value="1.0">fcs/smp/yaw-mode</property>
  <property value="0.0">fcs/smp/attitude-mode</property>
  <property value="0.0">fcs/smp/roll-rate-cmd-radps</property>
  <property value="0.0">fcs/smp/pitch-rate-cmd-radps</property>
  <property value="0.0">fcs/smp/thrust-cmd-norm</property>
  <property value="1.0">fcs/smp/motor-gain-1</property>
  <property value="1.0">fcs/smp/motor-gain-2</property>
  <property value="1.0">fcs/smp/motor-gain-3</property>
  <property value="1.0">fcs/smp/motor-gain-4</property>
  <property value="1.0">fcs/smp/ground-effect-enable</property>

  <!-- ===== parameters (may be changed at run time) ===== -->
  <property value="0.40">fcs/smp/deadband-norm</property>
  <property value="0.05">fcs/smp/idle-throttle-norm</property>

  <property value="10.0">fcs/smp/gain/roll-angle-kp</property>
  <property value="10.0">fcs/smp/gain/pitch-angle-kp</property>
  <property value="5.0">fcs/smp/gain/yaw-angle-kp</property>
  <property value="0.06">fcs/smp/gain/roll-rate-kp</property>
  <property value="0.02">fcs/smp/gain/roll-rate-ki</property>
  <property value="0.006">fcs/smp/gain/roll-rate-kd</property>
  <property value="0.06">fcs/smp/gain/pitch-rate-kp</property>
  <property value="0.02">fcs/smp/gain/pitch-rate-ki</property>
  <property value="0.006">fcs/smp/gain/pitch-rate-kd</property>
  <property value="0.4">fcs/smp/gain/yaw-rate-kp</property>
  <property value="0.2">fcs/smp/gain/yaw-rate-ki</property>
  <property value="0.0">fcs/smp/gain/yaw-rate-kd</property>
  <property value="100.0">fcs/smp/gain/motor-lag-c1</property>

  <channel name="collective">
    <fcs_function name="fcs/smp/active">
      <description>1 above the dead band (attitude loop on), 0 inside it</description>
      <function>
        <ifthen>
          <gt> <property>fcs/smp/thrust-cmd-norm</property> <property>fcs/smp/deadband-norm</property> </gt>
          <value>1.0</value>
          <value>0.0</value>
        </ifthen>
      </function>
      <output>fcs/smp/active</output>
    </fcs_function>
    <fcs_function name="fcs/smp/pid-trigger">
      <description>0 while active (integrate), -1 in the dead band (reset the integrators)</description>
      <function>
        <difference> <property>fcs/smp/active</property> <value>1.0</value> </difference>
      </function>
      <output>fcs/smp/pid-trigger</output>
    </fcs_function>
    <fcs_function name="fcs/smp/collective-norm">
      <function>
        <sum>
          <property>fcs/smp/idle-throttle-norm</property>
          <product>
            <max>
              <value>0.0</value>
              <difference>
                <min> <property>fcs/smp/thrust-cmd-norm</property> <value>1.0</value> </min>
                <property>fcs/smp/deadband-norm</property>
              </difference>
            </max>
            <quotient>
              <difference> <value>1.0</value> <property>fcs/smp/idle-throttle-norm</property> </difference>
              <difference> <value>1.0</value> <property>fcs/smp/deadband-norm</property> </difference>
            </quotient>
          </product>
        </sum>
      </function>
      <output>fcs/smp/collective-norm</output>
    </fcs_function>
  </channel>

  <channel name="attitude">
    <summer name="fcs/smp/roll-err-rad">
      <input>fcs/smp/roll-cmd-rad</input>
      <input>-attitude/phi-rad</input>
      <output>fcs/smp/roll-err-rad</output>
    </summer>
    <pure_gain name="fcs/smp/roll-rate-from-angle-radps">
      <input>fcs/smp/roll-err-rad</input>
      <gain>fcs/smp/gain/roll-angle-kp</gain>
      <output>fcs/smp/roll-rate-from-angle-radps</output>
    </pure_gain>
    <switch name="fcs/smp/roll-rate-ref-radps">
      <default value="fcs/smp/roll-rate-from-angle-radps"/>
      <test value="fcs/smp/roll-rate-cmd-radps">
        fcs/smp/attitude-mode GE 0.5
      </test>
      <clipto> <min>-6.0</min> <max>6.0</max> </clipto>
      <output>fcs/smp/roll-rate-ref-radps</output>
    </switch>

    <summer name="fcs/smp/pitch-err-rad">
      <input>fcs/smp/pitch-cmd-rad</input>
      <input>-attitude/theta-rad</input>
      <output>fcs/smp/pitch-err-rad</output>
    </summer>
    <pure_gain name="fcs/smp/pitch-rate-from-angle-radps">
      <input>fcs/smp/pitch-err-rad</input>
      <gain>fcs/smp/gain/pitch-angle-kp</gain>
      <output>fcs/smp/pitch-rate-from-angle-radps</output>
    </pure_gain>
    <switch name="fcs/smp/pitch-rate-ref-radps">
      <default value="fcs/smp/pitch-rate-from-angle-radps"/>
      <test value="fcs/smp/pitch-rate-cmd-radps">
        fcs/smp/attitude-mode GE 0.5
      </test>
      <clipto> <min>-6.0</min> <max>6.0</max> </clipto>
      <output>fcs/smp/pitch-rate-ref-radps</output>
    </switch>

    <fcs_function name="fcs/smp/yaw-err-rad">
      <description>yaw error wrapped to [-pi, pi]</description>
      <function>
        <atan2>
          <sin> <difference> <property>fcs/smp/yaw-cmd-rad</property> <property>attitude/psi-rad</property> </difference> </sin>
          <cos> <difference> <property>fcs/smp/yaw-cmd-rad</property> <property>attitude/psi-rad</property> </difference> </cos>
        </atan2>
      </function>
      <output>fcs/smp/yaw-err-rad</output>
    </fcs_function>
    <pure_gain name="fcs/smp/yaw-rate-from-angle-radps">
      <input>fcs/smp/yaw-err-rad</input>
      <gain>fcs/smp/gain/yaw-angle-kp</gain>
      <output>fcs/smp/yaw-rate-from-angle-radps</output>
    </pure_gain>
    <switch name="fcs/smp/yaw-rate-ref-radps">
      <default value="fcs/smp/yaw-rate-cmd-radps"/>
      <test value="fcs/smp/yaw-rate-from-angle-radps">
        fcs/smp/yaw-mode LT 0.5
      </test>
      <clipto> <min>-3.0</min> <max>3.0</max> </clipto>
      <output>fcs/smp/yaw-rate-ref-radps</output>
    </switch>
  </channel>

  <channel name="rates">
    <summer name="fcs/smp/roll-rate-err-radps">
      <input>fcs/smp/roll-rate-ref-radps</input>
      <input>-velocities/p-rad_sec</input>
      <output>fcs/smp/roll-rate-err-radps</output>
    </summer>
    <pure_gain name="fcs/smp/roll-rate-err-gated">
      <input>fcs/smp/roll-rate-err-radps</input>
      <gain>fcs/smp/active</gain>
      <output>fcs/smp/roll-rate-err-gated</output>
    </pure_gain>
    <pid name="fcs/smp/roll-torque-cmd">
      <input>fcs/smp/roll-rate-err-gated</input>
      <kp>fcs/smp/gain/roll-rate-kp</kp>
      <ki>fcs/smp/gain/roll-rate-ki</ki>
      <kd>fcs/smp/gain/roll-rate-kd</kd>
      <trigger>fcs/smp/pid-trigger</trigger>
      <clipto> <min>-0.5</min> <max>0.5</max> </clipto>
      <output>fcs/smp/roll-torque-cmd</output>
    </pid>

    <summer name="fcs/smp/pitch-rate-err-radps">
      <input>fcs/smp/pitch-rate-ref-radps</input>
      <input>-velocities/q-rad_sec</input>
      <output>fcs/smp/pitch-rate-err-radps</output>
    </summer>
    <pure_gain name="fcs/smp/pitch-rate-err-gated">
      <input>fcs/smp/pitch-rate-err-radps</input>
      <gain>fcs/smp/active</gain>
      <output>fcs/smp/pitch-rate-err-gated</output>
    </pure_gain>
    <pid name="fcs/smp/pitch-torque-cmd">
      <input>fcs/smp/pitch-rate-err-gated</input>
      <kp>fcs/smp/gain/pitch-rate-kp</kp>
      <ki>fcs/smp/gain/pitch-rate-ki</ki>
      <kd>fcs/smp/gain/pitch-rate-kd</kd>
      <trigger>fcs/smp/pid-trigger</trigger>
      <clipto> <min>-0.5</min> <max>0.5</max> </clipto>
      <output>fcs/smp/pitch-torque-cmd</output>
    </pid>

    <summer name="fcs/smp/yaw-rate-err-radps">
      <input>fcs/smp/yaw-rate-ref-radps</input>
      <input>-velocities/r-rad_sec</input>
      <output>fcs/smp/yaw-rate-err-radps</output>
    </summer>
    <pure_gain name="fcs/smp/yaw-rate-err-gated">
      <input>fcs/smp/yaw-rate-err-radps</input>
      <gain>fcs/smp/active</gain>
      <output>fcs/smp/yaw-rate-err-gated</output>
    </pure_gain>
    <pid name="fcs/smp/yaw-torque-cmd">
      <input>fcs/smp/yaw-rate-err-gated</input>
      <kp>fcs/smp/gain/yaw-rate-kp</kp>
      <ki>fcs/smp/gain/yaw-rate-ki</ki>
      <kd>fcs/smp/gain/yaw-rate-kd</kd>
      <trigger>fcs/smp/pid-trigger</trigger>
      <clipto> <min>-0.3</min> <max>0.3</max> </clipto>
      <output>fcs/smp/yaw-torque-cmd</output>
    </pid>

  </channel>

  <channel name="mixer and motors">
    <fcs_function name="fcs/smp/mix-1">
      <description>motor 1 (FR) before lag: collective -roll +pitch +yaw</description>
      <function>
        <sum>
          <property>fcs/smp/collective-norm</property>
          <product> <value>-1.0</value> <property>fcs/smp/roll-torque-cmd</property> </product>
          <property>fcs/smp/pitch-torque-cmd</property>
          <property>fcs/smp/yaw-torque-cmd</property>
        </sum>
      </function>
      <clipto> <min>fcs/smp/idle-throttle-norm</min> <max>1.0</max> </clipto>
      <output>fcs/smp/mix-1</output>
    </fcs_function>
    <lag_filter name="fcs/smp/motor-lag-1">
      <description>motor/ESC lag C1/(s + C1), tau = 1/C1</description>
      <input>fcs/smp/mix-1</input>
      <c1>fcs/smp/gain/motor-lag-c1</c1>
      <output>fcs/smp/motor-lag-1</output>
    </lag_filter>
    <pure_gain name="fcs/smp/motor-1">
      <input>fcs/smp/motor-lag-1</input>
      <gain>fcs/smp/motor-gain-1</gain>
      <output>fcs/smp/motor-1</output>
      <output>fcs/throttle-pos-norm[0]</output>
    </pure_gain>

    <fcs_function name="fcs/smp/mix-2">
      <description>motor 2 (AL) before lag: collective +roll -pitch +yaw</description>
      <function>
        <sum>
          <property>fcs/smp/collective-norm</property>
          <property>fcs/smp/roll-torque-cmd</property>
          <product> <value>-1.0</value> <property>fcs/smp/pitch-torque-cmd</property> </product>
          <property>fcs/smp/yaw-torque-cmd</property>
        </sum>
      </function>
      <clipto> <min>fcs/smp/idle-throttle-norm</min> <max>1.0</max> </clipto>
      <output>fcs/smp/mix-2</output>
    </fcs_function>
    <lag_filter name="fcs/smp/motor-lag-2">
      <description>motor/ESC lag C1/(s + C1), tau = 1/C1</description>
      <input>fcs/smp/mix-2</input>
      <c1>fcs/smp/gain/motor-lag-c1</c1>
      <output>fcs/smp/motor-lag-2</output>
    </lag_filter>
    <pure_gain name="fcs/smp/motor-2">
      <input>fcs/smp/motor-lag-2</input>
      <gain>fcs/smp/motor-gain-2</gain>
      <output>fcs/smp/motor-2</output>
      <output>fcs/throttle-pos-norm[1]</output>
    </pure_gain>

    <fcs_function name="fcs/smp/mix-3">
      <description>motor 3 (FL) before lag: collective +roll +pitch -yaw</description>
      <function>
        <sum>
          <property>fcs/smp/collective-norm</property>
          <property>fcs/smp/roll-torque-cmd</property>
          <property>fcs/smp/pitch-torque-cmd</property>
          <product> <value>-1.0</value> <property>fcs/smp/yaw-torque-cmd</property> </product>
        </sum>
      </function>
      <clipto> <min>fcs/smp/idle-throttle-norm</min> <max>1.0</max> </clipto>
      <output>fcs/smp/mix-3</output>
    </fcs_function>
    <lag_filter name="fcs/smp/motor-lag-3">
      <description>motor/ESC lag C1/(s + C1), tau = 1/C1</description>
      <input>fcs/smp/mix-3</input>
      <c1>fcs/smp/gain/motor-lag-c1</c1>
      <output>fcs/smp/motor-lag-3</output>
    </lag_filter>
    <pure_gain name="fcs/smp/motor-3">
      <input>fcs/smp/motor-lag-3</input>
      <gain>fcs/smp/motor-gain-3</gain>
      <output>fcs/smp/motor-3</output>
      <output>fcs/throttle-pos-norm[2]</output>
    </pure_gain>

    <fcs_function name="fcs/smp/mix-4">
      <description>motor 4 (AR) before lag: collective -roll -pitch -yaw</description>
      <function>
        <sum>
          <property>fcs/smp/collective-norm</property>
          <product> <value>-1.0</value> <property>fcs/smp/roll-torque-cmd</property> </product>
          <product> <value>-1.0</value> <property>fcs/smp/pitch-torque-cmd</property> </product>
          <product> <value>-1.0</value> <property>fcs/smp/yaw-torque-cmd</property> </product>
        </sum>
      </function>
      <clipto> <min>fcs/smp/idle-throttle-norm</min> <max>1.0</max> </clipto>
      <output>fcs/smp/mix-4</output>
    </fcs_function>
    <lag_filter name="fcs/smp/motor-lag-4">
      <description>motor/ESC lag C1/(s + C1), tau = 1/C1</description>
      <input>fcs/smp/mix-4</input>
      <c1>fcs/smp/gain/motor-lag-c1</c1>
      <output>fcs/smp/motor-lag-4</output>
    </lag_filter>
    <pure_gain name="fcs/smp/motor-4">
      <input>fcs/smp/motor-lag-4</input>
      <gain>fcs/smp/motor-gain-4</gain>
      <output>fcs/smp/motor-4</output>
      <output>fcs/throttle-pos-norm[3]</output>
    </pure_gain>

  </channel>

  <channel name="ground effect">
    <fcs_function name="fcs/smp/rotor-height-m">
      <description>rotor disc height above ground, clamped so that the gain stays at or below 1.25</description>
      <function>
        <max>
          <value>0.066735</value>
          <sum>
            <product> <property>position/h-agl-ft</property> <value>0.3048</value> </product>
            <value>0.025</value>
          </sum>
        </max>
      </function>
      <output>fcs/smp/rotor-height-m</output>
    </fcs_function>
    <fcs_function name="fcs/smp/ground-effect-gain">
      <description>Cheeseman-Bennett T_IGE/T_OGE = 1/(1 - (R/4z)^2), R = 0.11938 m</description>
      <function>
        <sum>
          <value>1.0</value>
          <product>
            <property>fcs/smp/ground-effect-enable</property>
            <difference>
              <quotient>
                <value>1.0</value>
                <difference>
                  <value>1.0</value>
                  <pow>
                    <quotient> <value>0.029845</value> <property>fcs/smp/rotor-height-m</property> </quotient>
                    <value>2.0</value>
                  </pow>
                </difference>
              </quotient>
              <value>1.0</value>
            </difference>
          </product>
        </sum>
      </function>
      <output>fcs/smp/ground-effect-gain</output>
    </fcs_function>
    <fcs_function name="fcs/smp/rotor-thrust-lbs">
      <description>sum of the four rotor thrusts out of ground effect (from the previous step)</description>
      <function>
        <product> <value>-1.0</value> <property>forces/fbz-prop-lbs</property> </product>
      </function>
      <output>fcs/smp/rotor-thrust-lbs</output>
    </fcs_function>
    <fcs_function name="fcs/smp/ground-effect-force-lbs">
      <function>
        <product>
          <property>fcs/smp/rotor-thrust-lbs</property>
          <difference> <property>fcs/smp/ground-effect-gain</property> <value>1.0</value> </difference>
        </product>
      </function>
      <output>fcs/smp/ground-effect-force-lbs</output>
    </fcs_function>
    <fcs_function name="fcs/smp/thrust-total-lbs">
      <function>
        <product>
          <property>fcs/smp/rotor-thrust-lbs</property>
          <property>fcs/smp/ground-effect-gain</property>
        </product>
      </function>
      <output>fcs/smp/thrust-total-lbs</output>
    </fcs_function>
  </channel>

</flight_control>
