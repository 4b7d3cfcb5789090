# A real cable-suspension sprayer in the manner of the Inuma machine of Deprez, Anthonis & Ramon
# (2003), section 5: the same suspension as in the laboratory, a 70 W motor on the pulley, a full
# boom. Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up,
# origin at the pulley's centre. The paper gives no figures for this machine: every value but the
# motor's power is ASSUMED below.
/**:
  ros__parameters:
    machine:
      suspension: cable
      boom_mass: 180.0              # kg; ASSUMED: a 15 m steel boom of a mounted sprayer
      boom_inertia: 2500.0          # kg m^2; ASSUMED: less than a uniform 15 m beam (3375), the centre section is heavy
      boom_cg: [0.0, -0.75]         # ASSUMED: 0.05 m below the cable clamps
      boom_half_width: 7.5          # m; ASSUMED, 15 m boom
      frame_height: 1.6             # m, pulley above level ground; ASSUMED: boom about 0.8 m above the crop's base
      joint_damping: 150.0          # N m s/rad; ASSUMED: a damping ratio of about 0.05 (Fig. 11, no controller, decays slowly)
      # N s/m; 0: no dampers. The paper's Fig. 11 also shows the machine with a pair of dampers:
      # ASSUMED 800 N s/m would model them (damping ratio about 0.3).
      damper_coefficient: 0.0
      damper_frame_point: [0.4, 0.0]   # ASSUMED: the dampers' upper ends on the frame beside the pulley
      damper_boom_point: [1.0, -0.75]  # ASSUMED: their lower ends on the boom's centre section
      pulley_centre: [0.0, 0.0]
      pulley_radius: 0.1            # m; ASSUMED
      left_attachment: [0.35, -0.7] # m; ASSUMED: clamps 0.7 m apart, 0.7 m under the pulley
      right_attachment: [-0.35, -0.7]
      cable_crossed: true           # the cable crosses once (paper, section 2.4)
      cable_wrap: 2.5               # rad each half is wrapped at rest; ASSUMED
    actuator:
      type: dc_motor_pulley
      # rad; ASSUMED: end stops that let the boom follow cross-slopes of about +-12 deg with 2 deg of
      # roll to spare (a slope b needs gamma = b (1 - G)/G = -3.9 b, G = theta/gamma = theta/phi = -0.34);
      # each cable half keeps at least 1.5 rad wrapped
      angle_min: -0.95
      angle_max: 0.95               # rad; ASSUMED, as angle_min
      supply_voltage: 12.0          # V, the tractor's supply; ASSUMED as on the lab set-up
      rated_power: 70.0             # W, paper ("the low power of the actuator (70 W)")
      motor_no_load_speed: 314.0    # rad/s; ASSUMED, as on the lab set-up
      motor_stall_torque: 0.9       # N m; ASSUMED, 70 W peak with the no-load speed
      gear_ratio: 300.0             # ASSUMED: a heavier boom needs a slower pulley, about 190 N m at stall
      gear_efficiency: 0.7          # ASSUMED, typical of a worm gear
      potentiometer_range: 5.236    # rad (300 deg); ASSUMED
      potentiometer_bits: 10        # ASSUMED
    sensors:
      # m from the centre of gravity; ASSUMED: a roll-sensing pair on the centre section, 0.75 m above the
      # ground with a 0.3 m minimum range: it measures atan(0.45 / 1.35) = 18.4 deg of roll to ground, the
      # scenarios' slopes with margin (1 m in from the tips, at 6.5 m, it measured 4.0 deg)
      left_y: 1.35
      right_y: -1.35
      mount_z: -0.1                 # m; ASSUMED: brackets under the boom
      field_of_view: 0.35           # rad, full cone; ASSUMED, typical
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
    calibration_counts: [1304, 2792]
    calibration_positions: [-0.950663, 0.951942]  # rad
    position_unit: rad
    position_min: -0.95           # rad, the stroke (actuator section above)
    position_max: 0.95
    max_velocity: 1.046667        # rad/s, the actuator's no-load speed
