"""Topic, service and frame names of the node graph (DESIGN.md), relative to the node namespace."""

DEFAULT_NAMESPACE = "/boom"
SIDES = ("left", "right")


def absolute(name: str) -> str:
    """A topic, service or node name of the graph in its default namespace: 'roll/estimate' ->
    '/boom/roll/estimate' (tools outside the namespace, bags and parameter files use these)."""
    return name if name.startswith("/") else f"{DEFAULT_NAMESPACE}/{name}"


def range_topic(side: str) -> str:
    return f"ultrasonic/{side}/range"


def sim_ultrasonic_raw_topic(side: str) -> str:
    return f"sim/ultrasonic/{side}/raw"


ROLL_ESTIMATE = "roll/estimate"
# sensor_msgs/Imu (REP 145), each optional: any ROS IMU driver feeds them by a remap
IMU_FRAME = "imu/frame"  # on the tractor frame / centre section
IMU_BOOM = "imu/boom"    # on the boom
IMU = IMU_BOOM           # the boom IMU's topic (older name of this constant)
ACTUATOR_COMMAND = "actuator/command"
ACTUATOR_STATE = "actuator/state"
CONTROLLER_STATUS = "controller/status"
# ActuatorCommand from an outside run (commissioning): relayed by the slope_controller in OFF only, while fresh
CONTROLLER_EXTERNAL_COMMAND = "controller/external_command"
SIM_ACTUATOR_RAW_IN = "sim/actuator/raw_in"  # bytes to the (emulated) motor controller
SIM_ACTUATOR_RAW_OUT = "sim/actuator/raw_out"  # bytes from the (emulated) motor controller
SIM_STATE = "sim/state"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
SET_MODE_SERVICE = "controller/set_mode"

FRAME_BASE = "base_link"
FRAME_BOOM = "boom_link"
# the IMUs' own frames (REP 145: a sensor_msgs/Imu is in its sensor's frame)
FRAME_IMU = {"frame": "imu_frame_link", "boom": "imu_boom_link"}
IMU_TOPICS = {"frame": IMU_FRAME, "boom": IMU_BOOM}


def sonar_frame(side: str) -> str:
    return f"sonar_{side}"


# Node names (the executables start these by default; two ultrasonic drivers are renamed per side).
NODE_ULTRASONIC = {side: f"ultrasonic_{side}" for side in SIDES}
NODE_ROLL_ESTIMATOR = "roll_estimator"
NODE_SLOPE_CONTROLLER = "slope_controller"
NODE_ACTUATOR_DRIVER = "actuator_driver"
NODE_SUSPENSION_SIM = "suspension_sim"
