# trailed_36m: the 36 m boom of a trailed sprayer on a slow-active trapezium with a centring element
# (every dimension ASSUMED, as said below). Real trailed booms ride at a roll resonance of 0.15-0.4 Hz
# because springs and shock absorbers between the centre frame and the boom's centre section centre
# the boom on the frame: gravity alone (a trapezium like trapezium_example's) would give 0.09 Hz for
# this boom. The springs make the boom follow slow frame roll (a slope), the pendulum still filters
# fast roll above the resonance, and a slope needs as much stroke as without them (the spring adds
# to the stiffness and to theta/phi alike; boom_slope.models).
# The trapezium: two arms converge upwards, the boom swings about the virtual point where their
# extensions meet (1.2 m above the frame pivots). The right arm hangs from a crank on the frame; a
# hydraulic cylinder (a proportional valve, the simulator's valve lag 0.05 s) turns the crank, which
# raises or lowers the right arm's upper pivot and so moves the virtual point.
# Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up.
/**:
  ros__parameters:
    machine:
      suspension: trapezium
      boom_mass: 1500.0             # kg; ASSUMED: a 36 m steel boom of a large trailed sprayer with its centre section
      boom_inertia: 120000.0        # kg m^2; ASSUMED: 0.74 of a uniform 36 m beam of 1500 kg (162000): heavy centre section and folds
      boom_cg: [0.0, -0.9]          # ASSUMED: 0.3 m below the arms' lower pivots
      boom_half_width: 18.0         # m, a 36 m boom
      frame_height: 1.6             # m; ASSUMED: boom about 0.7 m above the crop's base
      joint_damping: 6000.0         # N m s/rad; ASSUMED: the arms' bushes, as trapezium_example's scaled by the mass (x 2.5)
      # N m/rad; ASSUMED: a pair of coil springs of about 87 kN/m each, 0.7 m either side of the centre
      # (2 k r^2 = 85 kN m/rad; truck-size springs for a 1500 kg boom): roll resonance 0.16 Hz, in the
      # 0.15-0.4 Hz of real trailed booms (the wider boom at the low end); the stiffness is 3 times gravity's own
      centring_stiffness: 85000.0
      # N m s/rad; ASSUMED: a pair of shock absorbers of about 15 kN s/m each beside the springs
      # (2 c r^2): with the bushes a damping ratio of about 0.08, a boom that rings four or five times
      centring_damping: 15000.0
      damper_coefficient: 0.0
      damper_frame_point: [0.5, 0.0]
      damper_boom_point: [1.0, -0.9]
      left_arm_top: [0.25, 0.0]     # ASSUMED: upper pivots 0.5 m apart, as trapezium_example
      left_arm_bottom: [0.5, -0.6]  # ASSUMED: lower pivots 1.0 m apart, 0.6 m lower: arms 0.65 m
      right_arm_top: [-0.25, 0.0]   # on the crank
      right_arm_bottom: [-0.5, -0.6]
      crank_pivot: [-0.85, 0.0]     # ASSUMED: a 0.6 m crank lying level at rest (turns at most 25 deg over the stroke)
      cylinder_frame: [-0.25, 0.95] # ASSUMED: a cylinder standing upright above the crank's end
      cylinder_crank: [-0.25, 0.0]  # the cylinder acts at the right arm's upper pivot
    actuator:
      type: hydraulic_cylinder
      # m pin to pin; ASSUMED: +-0.25 m around the rest length 0.95 m (a 500 mm stroke, 700 mm closed):
      # the centring springs take 3 times more stroke per degree of boom roll than gravity alone,
      # and with it the boom follows cross-slopes of about +-15 deg with 2 deg of roll to spare
      stroke_min: 0.70
      stroke_max: 1.20              # m; ASSUMED, as stroke_min
      # m/s; ASSUMED: 15 L/min of the tractor's load-sensing hydraulics metered by a proportional valve
      # into a 50 mm bore (19.6 cm^2): 0.13 m/s; 0.08 m/s leaves the valve's and the hoses' losses
      max_speed: 0.08
      max_force: 45000.0            # N; ASSUMED: 50 mm bore at 230 bar relief (45 kN), 6 times the static load
      position_resolution: 0.0005   # m; ASSUMED: a cylinder's position sensor (magnetostrictive or potentiometric)
    sensors:
      # m; ASSUMED: three sensors as on a Norac UC5 (2 to 6, normally 3): one near each tip, at 0.85 of the
      # 18 m half width (inside the tip's breakaway section), one at the centre. Against a pair on the
      # centre section the tips' lever is 17x longer, so the roll to ground is that much less noisy and
      # is measured where the boom meets the soil. A tip sensor inside its 0.3 m minimum range is a bound on
      # the ground line, which the other two still define (roll.RollEstimator): the line is measured to
      # the high tip's maximum range, far beyond the roll that puts the low tip on the soil
      left_y: 15.3
      inner: "centre:0.0"
      right_y: -15.3
      mount_z: -0.1
      field_of_view: 0.35
      min_range: 0.3
      max_range: 5.0
      update_rate: 10.0
    # A 6-axis MEMS IMU on the frame's centre section and one on the boom's centre section (each
    # optional: false = not fitted). ASSUMED: an industrial part in the class of ST's ISM330DHCX,
    # its datasheet's typical figures where it has them, as the other presets:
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
      frame_mount: [0.0, 0.0]          # m; ASSUMED: at the boom's suspension on the centre frame
      boom_mount_y: 0.0                # m; ASSUMED: on the boom's centre section

/**/actuator_driver:
  ros__parameters:
    # The motor controller's feedback calibration: two points, the ends of the stroke, as the
    # cylinder's position sensor reads them through the Jrk's default feedback scaling (12-bit scaled
    # feedback: 0.70 m at count 0 to 1.20 m at 4095).
    # ASSUMED like the sensor above; on a real machine measure them: drive to each end stop and read
    # the scaled feedback (Pololu's Jrk G2 configuration utility shows it).
    calibration_counts: [0, 4095]
    calibration_positions: [0.7, 1.2]             # m
    position_unit: m
    position_min: 0.7             # m, the stroke (actuator section above)
    position_max: 1.2
    max_velocity: 0.08            # m/s, the actuator's no-load speed
