# identification: measure the suspension's boom roll / actuator transfer function, as the reference
# paper does for its Fig. 9 ("measurement of the frequency response function between the rotation
# of the pulley, measured by a potentiometer, and theta"), to design the controller from.
#
# The machine stands on level, still ground (the lab set-up on its shaker table, held still), the
# slope controller OFF. The actuator is driven open-loop along a random-phase multisine: the motor
# controller takes its target from the excitation (a Jrk G2 with its input mode set to analog, a
# signal source on its input; it then ignores the actuator driver's targets), so the actuator driver
# only reads the potentiometer (actuator/state) and the roll estimator turns the two ultrasonic
# ranges, with their noise, dropouts and false echoes, into the boom's roll (roll/estimate): what
# `boom-slope identify` reads, as from a bag of the machine.
#
# The multisine is the one `boom-slope identify --design-excitation` designs for the preset's actuator
# (boom_slope.sim.excitation): 100 log-spaced lines from 0.02 to 2 Hz (the lab boom's resonance near
# 0.2 Hz and its anti-resonance near 0.7 Hz, with room on both sides), one every 0.01 Hz at the low
# end so that the resonance's half-power band (2 zeta fn = 0.02 Hz for zeta = 0.05) holds two lines;
# within a quarter of the distance to the nearer end stop and below half the DC motor's no-load
# speed (its peak power under load); centred on the actuator's rest position, where the linear
# model holds; its lines held down where the preset's linear model amplifies (within +-15 % of its
# resonance, which a model may miss by that much) and the boom's predicted roll kept within 3 deg,
# so that it stays in its small-signal range and its tips off the ground. One period of 100 s
# settles the transient (zeta omega_n = 0.07 1/s: e^-6.7 after a period; identify skips it with its
# default --skip-periods 1), five more are averaged: 602 s in all (2 s for the estimator's first pairs).
#
# Run it and identify it (the excitation file names its lines; --period 100 alone finds them too):
#   boom-slope identify --design-excitation ms.yaml --preset lab_cable --scenario identification
#   boom-slope simulate identification --preset lab_cable --record runs/ident/bag
#   boom-slope sim --scenario identification --preset lab_cable --mode off --record runs/ident_graph/bag
#   boom-slope identify runs/ident/bag --excitation ms.yaml --preset lab_cable --output-delay 0.01375 \
#       -o lab_model.yaml
# (--output-delay: the ultrasonic sensor's latency from its ping to the stamp its driver gives the
# range: the simulated sensor's 20 ms to the frame's end, less the frame's 6.25 ms at 9600 baud.
# The graph runs in real time: at a higher --rate-factor on a loaded machine the actuator driver's
# reads time out and its state comes with gaps; identify drops the periods they fall in.)
#
# On the real machine instead: stand it on level ground (the lab: the shaker held still), the
# slope controller OFF (its mode_on_start, OFF unless a parameter file says otherwise, or the
# controller/set_mode service), write the excitation for the machine with
#   boom-slope identify --design-excitation ms.yaml --preset lab_cable --period 100 --fmin 0.02 --fmax 2
#       --lines 100 --shape prior --max-roll 0.0524
# set the motor controller to follow it (Jrk G2: input mode analog, its input scaling calibrated to
# the potentiometer's feedback counts; a signal source or DAQ output plays ms.yaml's waveform,
# `--waveform ms.csv` writes one period of it), record with `boom-slope record -o runs/lab/bag` for
# six periods, set the Jrk back to serial input, and identify with `--excitation ms.yaml` and the
# sensors' datasheet latency as --output-delay. Watch the boom during the first period: its swing
# is the prior model's prediction, and a boom damped less than the model swings more.
description: identification - the actuator driven open-loop along a multisine, controller off, level ground
kind: slant
seed: 6
variants: [excitation]
slant:
  slope: 0.0                     # rad: level, still ground
# The paper's lab set-up: the two ultrasonic sensors alone, no IMU, so identify undoes the
# estimator's pairing of left and right samples of different ages and takes the sensors' latency as
# --output-delay. A machine with a boom IMU identifies from its gyro-fused estimate instead (identify
# sees it in BoomRoll.sources and takes each estimate at its stamp, with no pairing correction).
imu:
  boom: false
  frame: false
timing:
  record_rate: 50.0              # Hz: the ground truth (sim/state) at the graph simulator's state_rate
excitation:
  period: 100.0                  # s: lines 0.01 Hz apart
  settle_periods: 1
  periods: 5
  frequency_min: 0.02            # Hz
  frequency_max: 2.0             # Hz
  lines: 100
  amplitude_fraction: 0.25       # of the distance from rest to the nearer end stop
  shape: prior                   # held down where the preset's linear model amplifies
  max_roll: 0.0524               # rad = 3 deg: the boom's predicted peak roll
  seed: 0
