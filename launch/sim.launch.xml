<!-- The whole boom_slope graph against the simulator, on simulated time (ROS 2 installs), as
     `boom-slope sim` runs it (boom_slope.graph.sim_graph): the controller's default design for the
     preset in the scenario's loop (or controller:=FILE from `boom-slope design -o FILE`), AUTO from the
     start (mode:=OFF for the passive suspension alone):
       ros2 launch boom_slope sim.launch.xml preset:=lab_cable scenario:=hill_drive
     Record with `ros2 bag record -a` or `boom-slope record` (each with its use-sim-time option);
     `boom-slope sim` also records and analyses. The simulator waits for a call of
     /boom/suspension_sim/start when autostart:=false. When the simulator ends (or dies) the whole
     launch shuts down; a node that refuses its parameters (an unknown preset) says why on the console.
     A preset with height sensors between the outer two (sensors.inner) runs one more ultrasonic_driver
     per inner sensor (name ultrasonic_<id>, sensor_id:=<id>), started by inner_sensors.launch.py from
     the preset, as `boom-slope sim` starts them (boom_slope.graph). -->
<launch>
  <arg name="preset" default="lab_cable" description="machine preset (config/PRESET.yaml)"/>
  <arg name="scenario" default="hill_drive" description="scenario name (config/scenarios/)"/>
  <arg name="rate_factor" default="1.0" description="simulated seconds per wall second"/>
  <arg name="duration" default="0.0" description="simulated seconds (0: the scenario's own)"/>
  <arg name="seed" default="-1" description="seed of every random draw (-1: the scenario's own)"/>
  <arg name="autostart" default="true" description="start the scenario without waiting for sim/start"/>
  <arg name="mode" default="AUTO" description="controller mode from the start: AUTO, OFF, MANUAL or HOLD (any case, or 0-3)"/>
  <arg name="controller" default="$(find-pkg-share boom_slope)/config/$(var preset).yaml"
       description="parameter file of the controller's design (boom-slope design -o FILE); default: the preset's own default design"/>
  <let name="params" value="$(find-pkg-share boom_slope)/config/$(var preset).yaml"/>

  <group>
    <push_ros_namespace namespace="boom"/>
    <node pkg="boom_slope" exec="suspension_sim" name="suspension_sim" output="screen" on_exit="shutdown">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="scenario" value="$(var scenario)"/>
      <param name="rate_factor" value="$(var rate_factor)"/>
      <param name="duration" value="$(var duration)"/>
      <param name="seed" value="$(var seed)"/>
      <param name="autostart" value="$(var autostart)"/>
      <!-- this file starts the whole loop: the simulator waits for each stage from the start -->
      <param name="lockstep_expect" value="estimator,controller,driver"/>
    </node>
    <node pkg="boom_slope" exec="ultrasonic_driver" name="ultrasonic_left" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="use_sim_time" value="true"/>
      <param name="side" value="left"/>
      <param name="backend" value="sim"/>
    </node>
    <node pkg="boom_slope" exec="ultrasonic_driver" name="ultrasonic_right" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="use_sim_time" value="true"/>
      <param name="side" value="right"/>
      <param name="backend" value="sim"/>
    </node>
    <!-- one more driver per height sensor between the outer two: the preset's sensors.inner -->
    <include file="$(find-pkg-share boom_slope)/launch/inner_sensors.launch.py">
      <arg name="params" value="$(var params)"/>
      <arg name="preset" value="$(var preset)"/>
      <arg name="backend" value="sim"/>
      <arg name="use_sim_time" value="true"/>
    </include>
    <node pkg="boom_slope" exec="actuator_driver" name="actuator_driver" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="use_sim_time" value="true"/>
      <param name="backend" value="sim"/>
    </node>
    <node pkg="boom_slope" exec="roll_estimator" name="roll_estimator" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="use_sim_time" value="true"/>
    </node>
    <node pkg="boom_slope" exec="slope_controller" name="slope_controller" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="use_sim_time" value="true"/>
      <param name="design.from_preset" value="true"/>
      <param name="design.scenario" value="$(var scenario)"/>
      <param name="mode_on_start" value="$(var mode)"/>
      <param from="$(var controller)"/>
    </node>
  </group>
</launch>
