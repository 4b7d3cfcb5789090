<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>boom_slope</name>
  <version>0.1.0</version>
  <description>
    Slow-active slope following for crop-sprayer booms: ultrasonic drivers, roll estimator, slope
    controller, actuator driver and a simulated suspension, plus the model, identify, design, simulate,
    record and analyse toolchain that tunes the controller to the suspension.
  </description>
  <maintainer email="dev@boom-slope.org">boom_slope developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>boom_slope_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- the launch files: XML, with one Python file they include (launch/inner_sensors.launch.py) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_xml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- python-control and rosbags have no rosdep key: `pip install control rosbags` (README) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
