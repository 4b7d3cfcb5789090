# The slow-active pendulum of Deprez, Anthonis & Ramon (2003), section 2.2 and Fig. 4.
# Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up, origin at the
# rod's pivot on the tractor's frame. Positive roll lifts the left tip (REP 103).
# Values from the paper: m, I, r1, r2, r3 and alpha = 7*pi/4 (the cylinder at 45 degrees).
/**:
  ros__parameters:
    machine:
      suspension: pendulum
      boom_mass: 600.0              # kg, paper
      boom_inertia: 33000.0         # kg m^2 about the centre of gravity, paper
      boom_cg: [0.0, -0.7]          # the boom hangs at its centre of gravity from the rod: r1 = 0.7 m, paper
      boom_half_width: 12.0         # m; ASSUMED: I = 33000 kg m^2 for 600 kg is a uniform beam of about 24 m
      frame_height: 1.5             # m, pivot above level ground; ASSUMED: puts the boom about 0.8 m above the crop's base
      joint_damping: 0.0            # N m s/rad; the paper's analytic model has no damping (Fig. 4)
      damper_coefficient: 0.0       # N s/m, no dampers
      damper_frame_point: [0.5, 0.0]
      damper_boom_point: [1.0, -0.7]
      pivot: [0.0, 0.0]             # the rod's pivot on the frame
      boom_joint: [0.0, -0.7]       # rod-boom joint at the boom's centre of gravity, r1 = 0.7 m below the pivot, paper
      cylinder_anchor: rod          # the cylinder links the rod and the boom (the paper's r3 rotates with the rod)
      cylinder_upper: [0.0, -0.2]   # on the rod, r3 = 0.2 m below the pivot, paper
      # on the boom, r2 = 0.5 m beside the centre of gravity, paper. The paper does not say which side;
      # ASSUMED right, so that extending the cylinder lifts the left tip (positive DC gain).
      cylinder_lower: [-0.5, -0.7]
    actuator:
      type: hydraulic_cylinder
      # m pin to pin; ASSUMED: a 200 mm stroke about the rest length 0.707 m (600 mm closed): the boom
      # follows cross-slopes of +-14 deg with 2 deg of roll to spare at the end stops (a slope b needs
      # u = b / G, G = 2.83 rad/m; this suspension does not follow frame roll at all, G_phi = 0)
      stroke_min: 0.60
      stroke_max: 0.80              # m; ASSUMED, as stroke_min
      max_speed: 0.05               # m/s; ASSUMED: a slow-active system on a tractor's auxiliary hydraulics with a flow restrictor
      max_force: 20000.0            # N; ASSUMED: a 40 mm bore at 160 bar
      position_resolution: 0.0005   # m; ASSUMED: a linear potentiometer read with a 10-bit converter over 0.5 m
    sensors:
      # m from the centre of gravity; ASSUMED: a roll-sensing pair on the centre section. Two sensors 0.7 m
      # above the ground with a 0.3 m minimum range measure a roll to ground up to atan(0.4 / y): 18.4 deg at
      # 1.2 m, the scenarios' slopes with margin (16 deg on turn_on_slope); near the tips (10 m) it was 2.3 deg
      left_y: 1.2
      right_y: -1.2                 # m; ASSUMED, mirrored
      mount_z: -0.1                 # m below the centre of gravity; ASSUMED: brackets under the boom
      field_of_view: 0.35           # rad, full cone; ASSUMED: typical of a weather-proof ultrasonic range finder
      min_range: 0.3                # m; ASSUMED, typical of such sensors
      max_range: 5.0                # m; ASSUMED, typical of such sensors
      update_rate: 10.0             # Hz; ASSUMED, typical of such sensors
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
    # 0.6 m at count 0 to 0.8 m at 4095, steps of 10 counts).
    # ASSUMED like the potentiometer above; on a real machine measure them: drive to each end stop
    # and read the scaled feedback (Pololu's Jrk G2 configuration utility shows it).
    calibration_counts: [0, 4095]
    calibration_positions: [0.6, 0.8]             # m
    position_unit: m
    position_min: 0.6             # m, the stroke (actuator section above)
    position_max: 0.8
    max_velocity: 0.05            # m/s, the actuator's no-load speed
