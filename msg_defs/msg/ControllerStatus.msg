# State of the slope controller, published at its loop rate.

uint8 MODE_OFF = 0            # passive: actuator held, the suspension alone
uint8 MODE_AUTO = 1           # slope following
uint8 MODE_MANUAL = 2         # operator tilt
uint8 MODE_HOLD = 3           # actuator held (asked for, or the estimate is stale or invalid)

std_msgs/Header header        # stamp: time of this controller step
uint8 mode                    # mode in effect, one of MODE_*
uint8 requested_mode          # mode asked for (AUTO stays requested while held for a stale estimate)
string reason                 # why mode differs from requested_mode, or ""
string design                 # name of the controller design in use
float64 setpoint              # rad, wanted roll to ground (0 in AUTO, the tilt in MANUAL)
float64 roll_to_ground        # rad, measurement used in this step
float64 error                 # rad, setpoint - roll_to_ground, after the deadband
float64 command_position      # rad or m, actuator target sent
float64 command_velocity      # rad/s or m/s, feed-forward velocity sent
float64 actuator_position     # rad or m, last reported actuator position
bool saturated_position       # the command was clipped at the stroke limit
bool saturated_velocity       # the command was clipped at the speed limit
float64 sensitivity           # operator sensitivity, 1 (gentle) to 10 (sharp)
float64 loop_period           # s, measured time since the previous step
float64 estimate_age          # s, age of the roll estimate used

# Tip protection (slope_controller's min_tip_height): a tip predicted to come below it is lifted first.
uint8 TIP_GUARD_NONE = 0        # no tip low (or heights unknown)
uint8 TIP_GUARD_LIFT_LEFT = 1   # the left tip is low: the boom is rolled to lift it
uint8 TIP_GUARD_LIFT_RIGHT = 2  # the right tip is low: the boom is rolled to lift it
uint8 TIP_GUARD_BOTH_LOW = 3    # both tips low: rolling cannot help, the boom as a whole is too low
uint8 tip_guard                 # one of TIP_GUARD_*
string tip_guard_reason         # what the guard saw, or ""
float64 min_tip_height          # m, the parameter in effect
float64 tip_height_left         # m, left tip above the ground as the estimate gave it (NaN unknown)
float64 tip_height_right        # m
float64 tip_predicted_left      # m, left tip predicted tip_horizon ahead from its falling rate (NaN unknown)
float64 tip_predicted_right     # m
