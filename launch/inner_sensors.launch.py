"""One ultrasonic_driver per height sensor between a preset's outer two (its `sensors.inner`; none for a
preset without), as `boom-slope sim` and boom_slope.graph start them. An XML launch file cannot loop
over a preset's sensors, so sim.launch.xml and machine.launch.xml include this one:

    <include file="$(find-pkg-share boom_slope)/launch/inner_sensors.launch.py">
      <arg name="params" value="$(var params)"/> <arg name="backend" value="sim"/> ...
    </include>

On the machine each inner sensor needs its serial port: inner_devices:=centre=/dev/ttyUSB2 (ID=PORT,
comma separated); a missing one stops the launch, named. A parameter file that does not exist starts
none here: the graph's other nodes then refuse the preset by name.
"""
from __future__ import annotations

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "params": "the preset's parameter file (config/PRESET.yaml)",
    "preset": "the preset's name, given to each driver as the graph's other nodes get it",
    "backend": "sim or serial",
    "use_sim_time": "true against the simulator",
    "inner_devices": "serial: each inner height sensor's port, ID=PORT, comma separated",
}


def _drivers(context):
    from boom_slope.graph import launched_inner_drivers
    from boom_slope.sim.compose import preset_inner_sensor_ids

    arguments = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params = Path(arguments["params"])
    inner = preset_inner_sensor_ids(params) if params.is_file() else []
    nodes = launched_inner_drivers(arguments, inner)
    return [Node(package="boom_slope", executable=n.executable, name=n.name, output="screen",
                 parameters=[*n.params_files, n.parameters]) for n in nodes]


def generate_launch_description() -> LaunchDescription:
    defaults = {"preset": "lab_cable", "backend": "sim", "use_sim_time": "false", "inner_devices": ""}
    return LaunchDescription([
        *(DeclareLaunchArgument(name, description=text, **({"default_value": defaults[name]} if name in defaults else {}))
          for name, text in ARGUMENTS.items()),
        OpaqueFunction(function=_drivers),
    ])
