# The laboratory set-up of Deprez, Anthonis & Ramon (2003), section 3: the cable suspension of an
# Inuma sprayer boom carrying a solid 25 kg, 4 m beam, turned by a 12 V, ~70 W DC motor on the
# pulley with a potentiometer, two ultrasonic sensors left and right of the centre of gravity.
# Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up, origin at
# the pulley's centre. The paper gives no dimensions of the suspension: those are ASSUMED below.
/**:
  ros__parameters:
    machine:
      suspension: cable
      boom_mass: 25.0               # kg, paper
      boom_inertia: 33.3            # kg m^2, paper (a uniform 4 m beam: 25 * 4^2 / 12)
      boom_cg: [0.0, -0.55]         # ASSUMED: beam hanging 0.05 m below the cable clamps
      boom_half_width: 2.0          # m, the 4 m beam, paper
      frame_height: 1.5             # m, pulley above the floor; ASSUMED: the frame on a shaker table
      # N m s/rad; ASSUMED: gives a damping ratio of about 0.05, a lightly damped resonance as the
      # paper's Fig. 9 shows (the paper says damping has to be measured, not derived)
      joint_damping: 5.0
      damper_coefficient: 0.0       # N s/m, no dampers on the lab set-up
      damper_frame_point: [0.3, 0.0]
      damper_boom_point: [1.0, -0.55]
      pulley_centre: [0.0, 0.0]
      pulley_radius: 0.08           # m at the cable's centre line; ASSUMED: a hand-sized pulley as on the Inuma frame
      left_attachment: [0.25, -0.5] # m; ASSUMED: clamps 0.5 m apart, 0.5 m under the pulley
      right_attachment: [-0.25, -0.5]
      cable_crossed: true           # the cable crosses once (paper, section 2.4)
      cable_wrap: 2.5               # rad each half is wrapped at rest; ASSUMED: "wrapped once over" the pulley
    actuator:
      type: dc_motor_pulley
      angle_min: -0.9               # rad of pulley; ASSUMED: end stops that let the boom follow cross-slopes of
                                    # about +-12.5 deg with 2 deg of roll to spare: on a slope the frame rolls
                                    # with the ground and the crossed cable turns the boom back (DC gain
                                    # theta/phi = theta/gamma = -0.37), so a slope b needs gamma = b (1 - G)/G,
                                    # about -3.7 b
      angle_max: 0.9                # rad; ASSUMED, as angle_min
      supply_voltage: 12.0          # V, paper
      rated_power: 70.0             # W, paper ("approximately 70 W")
      motor_no_load_speed: 314.0    # rad/s (3000 rpm); ASSUMED: a typical 12 V permanent-magnet motor
      motor_stall_torque: 0.9       # N m; ASSUMED: with the no-load speed, a peak power of 0.9*314/4 = 70 W
      gear_ratio: 100.0             # ASSUMED: a worm gear, pulley at most 3 rad/s and about 60 N m
      gear_efficiency: 0.7          # ASSUMED, typical of a worm gear
      potentiometer_range: 5.236    # rad (300 deg); ASSUMED: a single-turn potentiometer on the pulley shaft
      potentiometer_bits: 10        # ASSUMED: a 10-bit converter, as on a Pololu Jrk G2 feedback input
    sensors:
      left_y: 1.8                   # m from the centre of gravity; ASSUMED: near the beam's ends
      right_y: -1.8
      mount_z: -0.05                # m; ASSUMED: under the beam
      field_of_view: 0.35           # rad, full cone; ASSUMED, typical of an ultrasonic range finder
      min_range: 0.3                # m; ASSUMED, typical
      max_range: 5.0                # m; ASSUMED, typical
      update_rate: 10.0             # Hz; ASSUMED, typical
    # A 6-axis MEMS IMU on the frame's centre section and one on the boom's centre section (each
    # optional: false = not fitted). ASSUMED: an industrial part in the class of ST's ISM330DHCX,
    # its datasheet's typical figures where it has them:
    imu:
      frame: true                      # fitted: the sprayer's roll sensor (commercial systems have two)
      boom: true                       # fitted: the boom's roll sensor
      rate: 100.0                      # Hz; ASSUMED: output data rate the driver is set to (104 Hz class)
      latency: 0.005                   # s; ASSUMED: the part's filter group delay plus the bus and the driver
      gyro_noise_density: 8.7e-5       # rad/s/sqrt(Hz); ASSUMED: 5 mdps/sqrt(Hz), the datasheet's typical
      gyro_bias_instability: 5.0e-5    # rad/s; ASSUMED: about 10 deg/h, typical of industrial MEMS gyros
      gyro_bias_time: 100.0            # s; ASSUMED: correlation time of the bias' wander
      gyro_initial_bias: 2.0e-3        # rad/s; ASSUMED: 0.1 deg/s left after the start-up zero-rate calibration
      accel_noise_density: 6.0e-4      # m/s^2/sqrt(Hz); ASSUMED: 60 ug/sqrt(Hz), the datasheet's typical
      accel_bias: 0.02                 # m/s^2; ASSUMED: 2 mg left after a level calibration (0.1 deg of roll)
      frame_mount: [0.0, 0.0]          # m; ASSUMED: at the boom's pivot point on the frame
      boom_mount_y: 0.0                # m; ASSUMED: on the boom's centre section

/**/actuator_driver:
  ros__parameters:
    # The motor controller's feedback calibration: two points, the ends of the stroke, as the
    # potentiometer reads them through the Jrk's default feedback scaling (12-bit scaled feedback:
    # -2.618 rad at count 0 to 2.618 rad at 4095, steps of 4 counts).
    # ASSUMED like the potentiometer above; on a real machine measure them: drive to each end stop
    # and read the scaled feedback (Pololu's Jrk G2 configuration utility shows it).
    calibration_counts: [1344, 2752]
    calibration_positions: [-0.899518, 0.900797]  # rad
    position_unit: rad
    position_min: -0.9            # rad, the stroke (actuator section above)
    position_max: 0.9
    max_velocity: 3.14            # rad/s, the actuator's no-load speed
