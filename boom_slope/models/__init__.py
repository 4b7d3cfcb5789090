"""Suspension mechanics: geometry -> nonlinear dynamics and linear models (TF/SS).

Public API (stable; the simulator and the controller design build on it)
-----------------------------------------------------------------------
``load_suspension(preset_or_path) -> Suspension``
    From a preset name (``lab_cable``), the path of a ROS parameter file in the presets' format
    (``/**: ros__parameters: {machine, actuator, sensors}``) or a dict of those sections.
    ``Suspension(machine, actuator=None, sensors=None)`` builds one from plain dicts. Bad input
    raises ``ModelError`` (a ``boom_slope.params.ParameterError``) naming the parameter
    (``machine.boom_mass``, ``actuator.stroke_max`` ...).

``Suspension``: one machine (``kind`` pendulum | trapezium | cable | curved_profile)
    ``params``, ``actuator``, ``sensors``  validated sections (defaults filled in)
    ``actuator_name`` / ``actuator_unit``   'pulley_angle' rad or 'cylinder_length' m; ``force_unit``
    ``actuator_range``                      (min, max) of u from the actuator section
    ``actuator_capability``                 ``ActuatorCapability``: stroke, no-load speed, stall
                                            force, peak power (``actuator.py``), read by the
                                            simulator, the controller design and identification
    ``rest_u``, ``rest_theta``, ``rest_state`` = (θ0, 0.0), ``rest_inputs``
    ``derivatives(t, state, inputs) -> (θ', θ'')``   the nonlinear model, fast path
    ``evaluate(state, inputs) -> (θ'', F)``         F: generalized force the actuator delivers
                                                     (N for a cylinder, N·m for the pulley)
    ``actuator_force(state, inputs) -> F``
    ``energy(state, inputs, origin, frame_velocity) -> J``   kinetic + potential (world)
    ``equilibrium(u, guess, roll=0) -> θ``           static roll, frame level or rolled by `roll`
    ``boom_pose(theta, u, roll, origin) -> BoomPose``  θ, centre of gravity (frame and world),
                                                     world (y, z) of tips and sensors
    ``boom_points``                                  tips and sensors in boom coordinates
    ``linearize() -> LinearModel``                   cached
    ``reset()``                                      forget the warm starts (the cable's Newton): the
                                                     same calls then give the same bits
    ``reference``                                    the generic mechanism's model (slow, exact)
    ``to_dict()``                                    for JSON

    state = (θ, θ'): θ the boom's ABSOLUTE roll [rad]. inputs = ``Inputs(u, u_dot, u_ddot, roll,
    roll_rate, roll_accel, accel_y, accel_z)`` (a plain tuple in that order is fine and faster):
    the actuator coordinate is imposed (position/velocity controlled actuator, as the paper says),
    the frame's roll φ and the WORLD acceleration (y lateral, z vertical, gravity excluded) of the
    frame's reference point are imposed. The mechanism then has one degree of freedom.

``LinearModel`` (about the rest configuration, deviations from rest)
    ``theta_u``, ``theta_phi``, ``theta_accel_y``    python-control TransferFunctions -> θ [rad]
    ``state_space()`` (inputs u, φ, a_y), ``ss_u``, ``ss_phi``
    ``natural_frequency`` [rad/s], ``damping_ratio``, ``anti_resonance`` [rad/s] (None when the
    zeros are not a complex pair), ``dc_gain``, ``dc_gain_phi``, ``poles``, ``zeros``,
    ``force_u``, ``force_phi`` (improper TFs of the actuator's generalized force, the analogue of
    the paper's eq. (9)), ``static_force``, ``actuator``, ``actuator_unit``, ``to_dict()``.

Slope following (``boom_slope.models.slopes``, nonlinear model)
----------------------------------------------------------------
On a cross-slope β the frame rolls with the ground (φ = β) and the boom must rest at θ = β.
``slope_point(susp, β) -> SlopePoint``: the actuator position u_β that makes θ = β a rest angle of
the rolled frame, the stroke and the boom roll the end stops still leave each way, the local gain
and the actuator's static load. ``static_map(susp, β) -> StaticMap``: u -> θ_eq over the stroke
(monotonic? gains). ``slope_capability(susp, roll_margin=2°, load_limit=0.5) -> SlopeCapability``:
the steepest slopes each way such that every slope up to there has a monotonic map, a u_β in the
stroke leaving ``roll_margin`` of roll to each end stop and a static load at most ``load_limit`` of
the stall force, and why it stops there; ``boom-slope model PRESET --slopes`` prints it.

A curved profile that turns about the connecting rod's frame joint (as the paper's Fig. 8 draws
it) moves profile, rod and boom exactly as rolling the frame about that joint would, so its
actuator acts only through the passive suspension's share of frame roll: θ_eq(u, φ) =
θ_eq(u_rest, φ + a(u)) with a the profile's angle, G = G_φ da/du, and a slope β needs the profile
turned by a = β (1 - G_φ)/G_φ. A suspension that does not follow frame roll (G_φ ≈ 0, the boom's
turning point at the roller's contact) cannot be made slow-active this way; the example preset
follows about half of it (G_φ = 0.55). ``test/test_presets_slopes.py`` checks the identity.

How it is built
---------------
Each suspension is described once as a planar mechanism (``mechanism.py``: bodies, revolute joints,
links, the cylinder, cable halves wrapped on a pulley; closure solved numerically; Lagrange's
equations with multipliers, exact derivatives from Taylor jets). That reference gives the linear
model. The fast path (``kernels.py``: closed-form circle intersections for pendulum, trapezium and
curved profile; for the cable, Newton with an analytic Jacobian from a first-order predictor, solved
to 1e-14 of the suspension's size with a bound from its quadratic convergence; scalar math) is what
the simulator integrates; the tests prove the two equal to 1e-9 and that the fast closure succeeds
wherever the generic one does. The predictor's warm start is the only state: ``reset()`` forgets
it. No small-angle approximation is made anywhere in the nonlinear model.

How frame roll reaches the boom: on the pendulum the rod hangs from a pivot on the frame, so frame
roll acts through the pivot's motion and the joint damping only (θ/φ has no stiffness term when
the pivot is the frame's reference point); on the cable suspension the pulley is fixed to the
frame, so frame roll adds to the pulley's angle (θ/φ = θ/γ at DC when the pulley's centre is the
reference point). Joint damping acts on the boom's roll relative to the frame.

A centring element (``machine.centring_stiffness`` N m/rad and ``machine.centring_damping`` N m s/rad,
both 0 by default: the existing presets are unchanged to the bit) is a torsion spring and damper
between the frame and the boom's centre section, on the boom's roll relative to the frame, relaxed
at the rest angle θ0 the suspension takes without it (set up to hold no load at rest, so the rest
angle is the suspension's own): Q_θ = -k_c (θ - φ - θ0) - c_c (θ' - φ'). Trailed sprayers' booms carry one
(springs and shock absorbers between the centre frame and the pendulum): it sets the roll resonance
(the pendulum's ω² = (m g r1 + k_c) / (I + m r1²)) and makes the boom follow slow frame roll, so the
stroke a slope needs is unchanged (k_c adds to the stiffness and to θ/φ's alike) while the rest angle's
curve over the stroke stays steep. It enters the statics (``equilibrium``), the linear model (k_c adds
to the denominator's and θ/φ's constant terms), the fast path the simulator integrates, the generic
mechanism and the energy (½ k_c (θ - φ - θ0)²).

The paper check (Deprez, Anthonis & Ramon 2003, section 2.2)
------------------------------------------------------------
Derived here and checked in ``test/test_models_paper.py`` (closed forms in ``paper.py``):

* Kinematics: with ψ the rod's angle from the vertical, ψ = a2 θ + a1 d to first order, with
  a2 = -k_θ/k_ψ and a1 = d0/k_ψ (``paper.py``). For the paper's pendulum (m = 600 kg,
  I = 33 000 kg m², r1 = 0.7, r2 = 0.5, r3 = 0.2 m, α = 7π/4): d0 = r2·√2 = 0.7071 m,
  a2 = 1 and |a1| = d0/((r1 - r3) r2) = 2√2 = 2.828 rad/m. The resonance is
  √(m g r1/(I + m r1²)) = 0.352 rad/s (0.056 Hz), the anti-resonance √(g/r1) = 3.743 rad/s
  (0.596 Hz), the DC gain a1/a2 = 2.83 rad/m: the paper's statements hold.
* a2 = 1 is not a property of α = 7π/4: whenever the cylinder links the rod and the boom, blocking
  it makes rod, cylinder and boom a rigid triangle, so a2 = 1 for every geometry (k_ψ + k_θ =
  w·Jw = 0). The paper's first conclusion (the slow-active pendulum keeps the plain pendulum's
  natural frequency) therefore holds for every such geometry.
* The general case a2 ≠ 1 needs another topology, e.g. the cylinder anchored on the frame (a
  four-bar). Then eqs. (7), (10) and (11) do not hold as printed. With T = ½Iθ'² + ½m r1² ψ'² and
  V = -m g r1 cos ψ (the paper's eq. (6) writes r2 where the centre of gravity's radius r1 belongs),
  Q_θ = -m g r1 a2 (a1 d + a2 θ): eq. (7) misses the factor a2. Eq. (10) becomes
  (I + m r1² a2²) θ'' + m r1² a1 a2 d'' + m g r1 a2² θ + m g r1 a1 a2 d = 0, and eq. (11)
  θ/d = -a1 a2 (m r1² s² + m g r1) / ((I + m r1² a2²) s² + m g r1 a2²): the anti-resonance is
  √(g/r1) whatever a1 and a2, the resonance √(m g r1 a2²/(I + m r1² a2²)), which is not the plain
  pendulum's (the paper's eq. (11) would give √(m g r1 a2/(I + m r1² a2²)) and an anti-resonance
  √(g/(r1 a2))). Only the DC gain a1/a2 survives the paper's version.
* Sign of θ/d depends on which side the cylinder sits; the paper's coordinates do not fix it.
  The presets put it where extending the cylinder lifts the left tip.
"""
from .actuator import ActuatorCapability, actuator_capability
from .kernels import Inputs
from .linear import LinearModel
from .mechanism import ClosureError
from .suspension import SUSPENSIONS, BoomPose, ModelError, Suspension, load_suspension, suspension_from_dict

__all__ = ["SUSPENSIONS", "ActuatorCapability", "BoomPose", "ClosureError", "Inputs", "LinearModel", "ModelError", "Suspension",
           "actuator_capability", "load_suspension", "suspension_from_dict"]
