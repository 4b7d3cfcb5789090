# An example curved-profile suspension in the manner of Douven booms (Deprez, Anthonis & Ramon 2003,
# section 2.5, Fig. 8). The paper gives no dimensions: this geometry is ASSUMED to match its
# description, and the boom is the paper's pendulum boom so that the suspensions can be compared.
# Drawn standing level at rest, frame coordinates [y, z] in metres: y to the left, z up.
#
# The boom's centre section carries a roller at its top that lies in a concave circular profile (the
# roller's centre runs on a 0.8 m arc); a connecting rod from the frame keeps the boom from sliding
# along the profile. The boom turns about the point P where the roller's normal (the vertical through
# the roller at rest) crosses the rod's line: 0.5 m above its centre of gravity, 0.4 m below the
# roller. The profile turns about the rod's frame joint B (the two coincide, as in Fig. 8), and a
# cylinder sets its angle.
#
# Why this geometry (ASSUMED on purpose): since the profile turns about the rod's own frame joint,
# turning it by an angle a about B moves profile, rod and boom exactly as rolling the whole frame by
# a about B would (and where the frame rolls about does not change a rest angle). The boom's rest
# angle therefore moves by G_phi * a (G_phi = theta/phi at DC, the share of frame roll the passive
# suspension follows; G = theta/u = G_phi * da/du). On a slope b the frame rolls by b and the boom must end at b, so
# the profile has to turn by a = b (1 - G_phi) / G_phi. Here the rod crosses the roller's normal
# below the roller, which makes the boom follow about half the frame's roll statically (G_phi = 0.55,
# as the trapezium) and a = 0.83 b: 12 deg of slope turns the profile 10 deg. (With the crossing
# above the roller, as a first version of this preset had it, G_phi was -0.29 and a = -4.4 b: the
# stroke followed 2 deg of slope.) The rod rising at 22 deg to the boom's side keeps the static
# map nearly linear (over the stroke, on every slope the boom follows, the local gain stays within
# -1 % and +14 % of the rest gain) and the anti-resonance complex (a level rod puts the zeros at
# infinity). With the boom's centre of gravity 0.5 m under P the resonance is 0.07 Hz, between
# the paper's pendulum (0.056 Hz) and the example trapezium (0.11 Hz); the anti-resonance 1.5 Hz.
/**:
  ros__parameters:
    machine:
      suspension: curved_profile
      boom_mass: 600.0              # kg, the paper's boom
      boom_inertia: 33000.0         # kg m^2, the paper's boom
      boom_cg: [0.0, -0.7]          # ASSUMED: 0.9 m under the roller, 0.5 m under the boom's turning point P
      boom_half_width: 12.0         # m; ASSUMED, as paper_pendulum
      frame_height: 1.5             # m; ASSUMED: the boom's centre of gravity 0.8 m above the crop's base
      joint_damping: 1500.0         # N m s/rad; ASSUMED: a damping ratio of about 0.05 from roller and joints
      damper_coefficient: 0.0
      damper_frame_point: [0.5, 0.0]
      damper_boom_point: [1.0, -0.7]
      profile_pivot: [-0.35, -0.34] # point B, the rod's frame joint, as in Fig. 8; ASSUMED
      profile_centre: [0.0, 1.0]    # ASSUMED: centre of the profile's arc, 0.8 m above the roller's centre
      roller: [0.0, 0.2]            # ASSUMED: the roller's centre, at the top of the boom's centre section
      rod_frame: [-0.35, -0.34]     # point B
      # ASSUMED: the rod's joint on the boom's left side; the rod (0.92 m) rises at 22 deg from B and
      # crosses the vertical through the roller at P = [0.0, -0.2]
      rod_boom: [0.5, 0.0]
      cylinder_frame: [-0.75, 0.21] # ASSUMED: an upright cylinder above the profile's outboard arm
      cylinder_profile: [-0.75, -0.34]  # ASSUMED: 0.4 m outboard of B, so extending the cylinder lifts the left tip
    actuator:
      type: hydraulic_cylinder
      # m pin to pin; ASSUMED: +-0.12 m around the rest length 0.55 m (a 240 mm stroke, 430 mm closed):
      # the profile turns +-17 deg, the boom follows cross-slopes of about +-16 deg with 2 deg of roll
      # to spare at the end stops
      stroke_min: 0.43
      stroke_max: 0.67              # m; ASSUMED, as stroke_min
      max_speed: 0.05               # m/s; ASSUMED, as paper_pendulum
      # N; ASSUMED: a 40 mm bore at 160 bar. The static load is 3.5 to 5.6 kN (the boom's weight on the
      # roller, 0.35 m beside B, held on a 0.4 m arm)
      max_force: 20000.0
      position_resolution: 0.0005   # m; ASSUMED
    sensors:
      # m; ASSUMED: three sensors as on a Norac UC5 (2 to 6, normally 3): one near each tip, at 0.85 of the
      # 12 m half width (inside the tip's breakaway section), one at the centre. Against a pair on the
      # centre section the tips' lever is 8.5x longer, so the roll to ground is that much less noisy and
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
    # 0.43 m at count 0 to 0.67 m at 4095, steps of 9 counts).
    # ASSUMED like the potentiometer above; on a real machine measure them: drive to each end stop
    # and read the scaled feedback (Pololu's Jrk G2 configuration utility shows it).
    calibration_counts: [0, 4095]
    calibration_positions: [0.43, 0.67]           # m
    position_unit: m
    position_min: 0.43            # m, the stroke (actuator section above)
    position_max: 0.67
    max_velocity: 0.05            # m/s, the actuator's no-load speed
