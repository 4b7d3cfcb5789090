# An example slow-active trapezium (Deprez, Anthonis & Ramon 2003, section 2.3, Fig. 5). The paper
# gives no dimensions: this geometry is ASSUMED to match its description, and the boom is the
# paper's pendulum boom so that the two suspensions can be compared.
# Two arms converge upwards, so the boom swings about the virtual point where their extensions
# meet (1.2 m above the frame pivots). The right arm hangs from an extra bar (a crank) whose pivot
# sits on the frame; a cylinder turns the crank, which raises or lowers the right arm's upper pivot
# and so moves the virtual point: gravity then brings the boom parallel to the slope.
# Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up.
/**:
  ros__parameters:
    machine:
      suspension: trapezium
      boom_mass: 600.0              # kg, the paper's boom
      boom_inertia: 33000.0         # kg m^2, the paper's boom
      boom_cg: [0.0, -0.9]          # ASSUMED: 0.3 m below the arms' lower pivots
      boom_half_width: 12.0         # m; ASSUMED, as paper_pendulum
      frame_height: 1.6             # m; ASSUMED: boom about 0.7 m above the crop's base
      joint_damping: 2500.0         # N m s/rad; ASSUMED: a damping ratio of about 0.05 from the arms' bushes
      damper_coefficient: 0.0
      damper_frame_point: [0.5, 0.0]
      damper_boom_point: [1.0, -0.9]
      left_arm_top: [0.25, 0.0]     # ASSUMED: upper pivots 0.5 m apart
      left_arm_bottom: [0.5, -0.6]  # ASSUMED: lower pivots 1.0 m apart, 0.6 m lower: arms 0.65 m
      right_arm_top: [-0.25, 0.0]   # on the crank
      right_arm_bottom: [-0.5, -0.6]
      crank_pivot: [-0.55, 0.0]     # ASSUMED: a 0.3 m crank lying level at rest
      cylinder_frame: [-0.25, 0.65] # ASSUMED: a cylinder standing upright above the crank's end
      cylinder_crank: [-0.25, 0.0]  # the cylinder acts at the right arm's upper pivot
    actuator:
      type: hydraulic_cylinder
      # m pin to pin; ASSUMED: +-0.15 m around the rest length 0.65 m (a 300 mm stroke, 500 mm closed):
      # the boom follows cross-slopes of about +-13 deg with 2 deg of roll to spare at the end stops
      # (a slope b needs u = b (1 - G_phi)/G = 0.53 m/rad b; the crank turns up to 30 deg)
      stroke_min: 0.50
      stroke_max: 0.80              # m; ASSUMED, as stroke_min
      max_speed: 0.05               # m/s; ASSUMED, as paper_pendulum
      max_force: 20000.0            # N; ASSUMED
      position_resolution: 0.0005   # m; ASSUMED
    sensors:
      # m; ASSUMED: three sensors as on a Norac UC5 (2 to 6, normally 3): one near each tip, at 0.85 of the
      # 12 m half width (inside the tip's breakaway section), one at the centre. Against a pair on the
      # centre section the tips' lever is 11x longer, so the roll to ground is that much less noisy and
      # is measured where the boom meets the soil. A tip sensor inside its 0.3 m minimum range is a bound on
      # the ground line, which the other two still define (roll.RollEstimator): the line is measured to
      # the high tip's maximum range, far beyond the roll that puts the low tip on the soil
      left_y: 10.2
      inner: "centre:0.0"
      right_y: -10.2
      mount_z: -0.1
      field_of_view: 0.35
      min_range: 0.3
      max_range: 5.0
      update_rate: 10.0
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
    # 0.5 m at count 0 to 0.8 m at 4095, steps of 7 counts).
    # ASSUMED like the potentiometer above; on a real machine measure them: drive to each end stop
    # and read the scaled feedback (Pololu's Jrk G2 configuration utility shows it).
    calibration_counts: [0, 4095]
    calibration_positions: [0.5, 0.8]             # m
    position_unit: m
    position_min: 0.5             # m, the stroke (actuator section above)
    position_max: 0.8
    max_velocity: 0.05            # m/s, the actuator's no-load speed
