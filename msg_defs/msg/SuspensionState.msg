# Ground truth of the simulated machine, published by suspension_sim.
# REP 103: x forward, y left, z up; positive roll and slope = left side up.

std_msgs/Header header        # stamp: simulation time; frame_id: base_link
string scenario               # name of the running scenario
float64 distance              # m, travelled along the field
float64 speed                 # m/s, driving speed
float64 field_slope           # rad, cross-slope of the field plane under the boom
float64 frame_roll            # rad, tractor frame roll
float64 frame_roll_rate       # rad/s
float64 boom_roll             # rad, absolute boom roll
float64 boom_roll_rate        # rad/s
float64 roll_to_field         # rad, boom_roll - field_slope
float64 roll_to_ground        # rad, atan2 of the true sensor heights (local undulations included)
float64 actuator_position     # rad or m, actuator coordinate
float64 actuator_velocity     # rad/s or m/s
float64 actuator_power        # W, mechanical power delivered by the actuator
float64 height_left           # m, true height of the left sensor above the ground below it
float64 height_right          # m, true height of the right sensor above the ground below it
float64 tip_height_left       # m, true height of the left boom tip above the ground below it
float64 tip_height_right      # m, true height of the right boom tip above the ground below it
# Tip-ground contact (the simulator's TipContact: a stiff, lossy one-sided contact, see sim/physics.py)
bool tip_contact_left         # the left tip is at or below the ground under it (a tip strike)
bool tip_contact_right        # the right tip is at or below the ground under it
float64 tip_contact_force_left   # N, the ground's vertical force on the left tip
float64 tip_contact_force_right  # N, the ground's vertical force on the right tip
# Cable suspensions: the tension in each cable half (models/cables.py); a cable cannot push, so a
# tension at or below 0 is that half gone slack. NaN for the other suspensions.
float64 cable_tension_left    # N
float64 cable_tension_right   # N
