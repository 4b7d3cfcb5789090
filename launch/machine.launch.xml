<!-- The boom_slope graph on the real machine: serial ultrasonic sensors and motor controller,
     wall-clock time, no simulator (ROS 2 installs):
       ros2 launch boom_slope machine.launch.xml preset:=inuma_sprayer \
         left:=/dev/serial/by-id/...-sonar-left right:=/dev/serial/by-id/...-sonar-right \
         actuator:=/dev/serial/by-id/...-jrk
     The controller designs the preset's default at start-up unless controller:=FILE gives a design
     (from `boom-slope design -o FILE`); it starts in mode:=OFF (the passive suspension) until asked
     for AUTO through /boom/controller/set_mode. Every node's errors (a missing device, an unknown
     preset) are on the console.
     A preset with height sensors between the outer two (sensors.inner) runs one more ultrasonic_driver
     per inner sensor (name ultrasonic_<id>, sensor_id:=<id>), started by inner_sensors.launch.py from
     the preset; give each its port: inner_devices:=centre=/dev/serial/by-id/...-sonar-centre
     (ID=PORT, comma separated), as boom_slope.graph.machine_graph lists them. -->
<launch>
  <arg name="preset" default="lab_cable" description="machine preset (config/PRESET.yaml)"/>
  <arg name="left" default="/dev/ttyUSB0" description="serial device of the left ultrasonic sensor"/>
  <arg name="right" default="/dev/ttyUSB1" description="serial device of the right ultrasonic sensor"/>
  <arg name="actuator" default="/dev/ttyACM0" description="serial device of the motor controller"/>
  <arg name="inner_devices" default="" description="serial devices of the height sensors between the outer two: ID=PORT, comma separated"/>
  <arg name="mode" default="OFF" description="controller mode from the start: OFF, AUTO, MANUAL or HOLD (any case, or 0-3)"/>
  <arg name="controller" default="$(find-pkg-share boom_slope)/config/$(var preset).yaml"
       description="parameter file of the controller's design (boom-slope design -o FILE); default: the preset's own default design"/>
  <let name="params" value="$(find-pkg-share boom_slope)/config/$(var preset).yaml"/>

  <group>
    <push_ros_namespace namespace="boom"/>
    <node pkg="boom_slope" exec="ultrasonic_driver" name="ultrasonic_left" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="side" value="left"/>
      <param name="backend" value="serial"/>
      <param name="device" value="$(var left)"/>
    </node>
    <node pkg="boom_slope" exec="ultrasonic_driver" name="ultrasonic_right" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="side" value="right"/>
      <param name="backend" value="serial"/>
      <param name="device" value="$(var right)"/>
    </node>
    <!-- one more driver per height sensor between the outer two: the preset's sensors.inner -->
    <include file="$(find-pkg-share boom_slope)/launch/inner_sensors.launch.py">
      <arg name="params" value="$(var params)"/>
      <arg name="preset" value="$(var preset)"/>
      <arg name="backend" value="serial"/>
      <arg name="inner_devices" value="$(var inner_devices)"/>
    </include>
    <node pkg="boom_slope" exec="actuator_driver" name="actuator_driver" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="backend" value="serial"/>
      <param name="device" value="$(var actuator)"/>
    </node>
    <node pkg="boom_slope" exec="roll_estimator" name="roll_estimator" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
    </node>
    <node pkg="boom_slope" exec="slope_controller" name="slope_controller" output="screen">
      <param from="$(var params)"/>
      <param name="preset" value="$(var preset)"/>
      <param name="design.from_preset" value="true"/>
      <param name="mode_on_start" value="$(var mode)"/>
      <param from="$(var controller)"/>
    </node>
  </group>
</launch>
