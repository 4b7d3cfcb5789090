# Roll of the boom relative to the ground, estimated from 2 to 6 ultrasonic ranges (a ground line
# fitted robustly through them) fused with an optional boom IMU and an optional frame IMU.
# left/right fields are the outermost sensors on each side.
# REP 103: x forward, y left, z up; positive roll = left tip up.

uint8 STATUS_OK = 0           # both sides fresh and accepted
uint8 STATUS_COASTING = 1     # riding through a short dropout or a rejected outlier on a side
uint8 STATUS_STALE = 2        # a side has had no accepted sample within the timeout (invalid)
uint8 STATUS_NO_DATA = 3      # nothing received yet on a side (invalid)

std_msgs/Header header        # stamp: newest sample taken (range or IMU); frame_id: boom_link
bool valid                    # false: never control on this estimate
uint8 status                  # one of STATUS_*
float64 roll_to_ground        # rad, atan2(height_left - height_right, y_left - y_right)
float64 roll_to_ground_rate   # rad/s; ranges only: filtered time derivative of roll_to_ground; boom
                              # gyro fused: the gyro's rate less its estimated bias, i.e. the boom's own
                              # roll rate (a turning ground under a still boom is not in it)
float64 height_left           # m, left sensor to the ground, vertical in the boom frame
float64 height_right          # m, right sensor to the ground
float64 height_difference     # m, height_left - height_right
float64 height_mean           # m, mean of the two heights
float64 height_rate           # m/s, filtered time derivative of height_mean
float64 age_left              # s, age of the left sample at header.stamp
float64 age_right             # s, age of the right sample at header.stamp
uint32 rejected_left          # left samples rejected by the outlier gate since start
uint32 rejected_right         # right samples rejected by the outlier gate since start
bool imu_fused                # true when boom_roll and field_slope come from a boom IMU
float64 boom_roll             # rad, absolute boom roll; NaN when imu_fused is false
float64 field_slope           # rad, cross-slope = boom_roll - roll_to_ground; NaN without IMU

uint8 SOURCE_RANGES = 1       # bits of `sources`
uint8 SOURCE_BOOM_IMU = 2
uint8 SOURCE_FRAME_IMU = 4
uint8 sources                 # SOURCE_* bits fused into this estimate
float64 boom_roll_rate        # rad/s, absolute boom roll rate (boom gyro); NaN without a boom IMU
float64 frame_roll            # rad, absolute roll of the frame (frame IMU); NaN without a frame IMU
float64 frame_roll_rate       # rad/s, frame roll rate (frame gyro); NaN without a frame IMU
float64 tip_height_left       # m, left boom tip above the fitted ground line; NaN when unknown
float64 tip_height_right      # m, right boom tip above the fitted ground line; NaN when unknown
string[] sensor_ids           # the height sensors, left to right
float64[] sensor_y            # m, their lateral positions in boom_link
float64[] sensor_heights      # m, each sensor's latest accepted height (NaN: none)
bool[] sensor_used            # the sensor entered this estimate's ground fit
float64 ground_fit_residual   # m, RMS residual of the ground-line fit (0 with two sensors)
