# commissioning: the machine on level, still ground for `boom-slope commission` against the running
# graph (the set-up of boom_slope.commission.simlink's in-process run): nothing moves the frame or the
# ground, the ranges alone (no IMUs), so that everything the boom does is the actuator's doing, which
# the commissioning run drives through the slope_controller in OFF.
#
#   boom-slope sim --scenario commissioning --preset lab_cable --mode off --duration 900 &
#   boom-slope commission --preset lab_cable -o runs/commission_graph --yes
#
# The default duration covers the run's default plan (checks about 80 s, a lead-in, 1 + 4 periods of
# 100 s of excitation, the way back) with room to spare; --duration changes it.
description: "commissioning: level, still ground, ranges alone; the actuator driven by boom-slope commission"
kind: slant
duration: 900.0                  # s
seed: 6
variants: [passive]
slant:
  slope: 0.0
imu:
  boom: false
  frame: false
timing:
  record_rate: 50.0
