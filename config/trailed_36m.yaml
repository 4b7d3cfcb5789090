# trailed_36m: a 36 m boom of a trailed sprayer (ASSUMED dimensions, see below).
# A trailed sprayer's boom on a trapezium suspension (as trapezium_example, Deprez, Anthonis & Ramon
# 2003, section 2.3), sized for a realistic roll resonance: real trailed booms ride at 0.15-0.4 Hz.
# A trapezium's arms converge upwards and the boom swings about the virtual point where their
# extensions meet; the nearer parallel the arms, the higher that point and the stiffer gravity's
# restoring moment, so the resonance comes from the geometry without a centring spring (the model
# has none): upper pivots 0.80 m apart over lower ones 1.0 m apart and 0.6 m lower put the
# virtual point 3.0 m above the lower pivots, and the resonance at 0.21 Hz.
# The right arm hangs from a crank turned by a hydraulic cylinder, as in trapezium_example.
# Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up.
/**:
  ros__parameters:
    machine:
      suspension: trapezium
      boom_mass: 1500.0             # kg; ASSUMED: a 36 m aluminium/steel boom of a large trailed sprayer, 1200-1800 kg
      boom_inertia: 120000.0        # kg m^2; ASSUMED: about 0.74 of a uniform 36 m beam (162000): the issue's 1.2e5 kg m^2
      boom_cg: [0.0, -0.9]          # ASSUMED: 0.3 m below the arms' lower pivots
      boom_half_width: 18.0         # m, a 36 m boom
      frame_height: 1.6             # m; ASSUMED: boom about 0.7 m above the crop's base
      joint_damping: 18000.0        # N m s/rad; ASSUMED: with the arms' bushes and the dampers such booms carry, a damping ratio of about 0.05
      damper_coefficient: 0.0
      damper_frame_point: [0.5, 0.0]
      damper_boom_point: [1.0, -0.9]
      left_arm_top: [0.4, 0.0]     # ASSUMED: upper pivots 0.80 m apart (nearly parallel arms)
      left_arm_bottom: [0.5, -0.6]  # ASSUMED: lower pivots 1.0 m apart, 0.6 m lower
      right_arm_top: [-0.4, 0.0]   # on the crank
      right_arm_bottom: [-0.5, -0.6]
      crank_pivot: [-0.70, 0.0]     # ASSUMED: a 0.3 m crank lying level at rest
      cylinder_frame: [-0.4, 0.65] # ASSUMED: a cylinder standing upright above the crank's end
      cylinder_crank: [-0.4, 0.0]  # the cylinder acts at the right arm's upper pivot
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
      # m; ASSUMED: a roll-sensing pair on the centre section, as paper_pendulum: 0.6 m above the ground with a
      # 0.3 m minimum range it measures atan(0.3 / 0.9) = 18.4 deg of roll to ground (1.7 deg at 10 m)
      left_y: 0.9
      right_y: -0.9
      mount_z: -0.1
      field_of_view: 0.35
      min_range: 0.3
      max_range: 5.0
      update_rate: 10.0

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
