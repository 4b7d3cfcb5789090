"""The plant description: reference plants against the paper's closed forms, the model-file and
preset constructors, and clear refusals of malformed input."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from boom_slope.control.plant import (
    ActuatorLimits,
    Plant,
    PlantError,
    Rational,
    frame_roll_paths,
)
from boom_slope.control.reference import (
    LAB_CABLE,
    PAPER_PENDULUM,
    EquivalentPendulum,
    lab_cable_plant,
    paper_pendulum_plant,
)
from boom_slope.models import load_suspension
from boom_slope.tuning.plant import plant_from_model_file, plant_from_preset

G = 9.81
ACT = ActuatorLimits(-1.0, 1.0, 0.5, max_power=70.0)


def test_paper_pendulum_poles_and_zeros_are_eq_11():
    m, inertia, r1 = 600.0, 33000.0, 0.7
    undamped = EquivalentPendulum(mass=m, inertia=inertia, lever=r1, pivot_height=r1,
                                  actuator_gain=PAPER_PENDULUM.actuator_gain, damping_ratio=0.0)
    tf = undamped.theta_u()
    poles = np.sort_complex(tf.poles())
    zeros = np.sort_complex(tf.zeros())
    wp = math.sqrt(m * G * r1 / (inertia + m * r1 ** 2))
    wz = math.sqrt(G / r1)
    np.testing.assert_allclose(poles, [-1j * wp, 1j * wp], atol=1e-12)
    np.testing.assert_allclose(zeros, [-1j * wz, 1j * wz], atol=1e-12)
    # eq. (11) with a2 = 1: static gain is the actuator's geometric gain, HF gain m r1² k / (I + m r1²)
    assert tf.dc_gain() == pytest.approx(PAPER_PENDULUM.actuator_gain, rel=1e-12)
    assert tf.num[0] / tf.den[0] == pytest.approx(PAPER_PENDULUM.actuator_gain * m * r1 ** 2 / (inertia + m * r1 ** 2))


def test_damping_ratio_of_the_reference_plants_is_what_they_say():
    for model in (PAPER_PENDULUM, LAB_CABLE):
        p = model.theta_u().poles()[0]
        assert -p.real / abs(p) == pytest.approx(model.damping_ratio, rel=1e-9)
        assert abs(p) == pytest.approx(model.natural_frequency(), rel=1e-9)
    lab = lab_cable_plant()
    wn, zeta = lab.resonance()
    assert 0.2 < wn / (2 * math.pi) < 1.0 and zeta < 0.1
    assert abs(lab.theta_u.zeros()[0]) > wn  # anti-resonance above the resonance (Fig. 4, 9)


def test_actuator_force_is_k_times_boom_inertial_torque():
    """F = k I θ'' for a plant without frame-boom dampers: check F/u against k I s² θ/u at a few points."""
    model = LAB_CABLE
    s = np.array([0.3j, 2.0j, 1.0 + 5.0j])
    expected = model.actuator_gain * model.inertia * s ** 2 * model.theta_u()(s)
    np.testing.assert_allclose(model.force_u()(s), expected, rtol=1e-12)
    # and from frame roll: F/φ = k I s² θ/φ
    np.testing.assert_allclose(model.force_phi()(s), model.actuator_gain * model.inertia * s ** 2
                               * model.theta_phi()(s), rtol=1e-12)


def test_frame_roll_through_the_dampers_matches_an_independent_lagrangian():
    """θ/φ from a direct solve of the two equations of motion (θ, q) with u = 0."""
    model = LAB_CABLE.with_dampers(0.3)
    m, inertia, e, h, kf = model.mass, model.inertia, model.lever, model.pivot_height, model.frame_stiffness
    crit = 2 * math.sqrt(model.stiffness * model.inertia_total)
    cq, cb = model.damping_ratio * crit, model.damper_damping_ratio * crit
    for s in (0.5j, 3.0j, 2.0 + 1.0j):
        # u = 0 so q = θ: (I + m e²) s² θ + (cq + cb) s θ + (m g h + kf) θ = (cq + cb) s φ + kf φ
        theta = ((cq + cb) * s + kf) / ((inertia + m * e * e) * s * s + (cq + cb) * s + m * G * h + kf)
        assert model.theta_phi()(s) == pytest.approx(theta, rel=1e-12)


def test_plant_refuses_what_cannot_be_a_slow_active_suspension():
    with pytest.raises(PlantError, match="proper"):
        Plant.from_coefficients("x", [1.0, 0.0, 0.0, 1.0], [1.0, 0.1, 1.0], ACT)
    with pytest.raises(PlantError, match="unstable"):
        Plant.from_coefficients("x", [1.0], [1.0, -0.1, 1.0], ACT)
    with pytest.raises(PlantError, match="static gain"):
        Plant.from_coefficients("x", [1.0, 0.0], [1.0, 0.1, 1.0], ACT)
    with pytest.raises(PlantError, match="finite"):
        Plant.from_coefficients("x", [1.0, math.nan], [1.0, 0.1, 1.0], ACT)
    with pytest.raises(PlantError, match="position_min"):
        ActuatorLimits(1.0, -1.0, 0.5)
    with pytest.raises(PlantError, match="max_velocity"):
        ActuatorLimits(-1.0, 1.0, 0.0)
    with pytest.raises(PlantError, match="loop_rate"):
        Plant.from_coefficients("x", [1.0], [1.0, 0.1, 1.0], ACT, loop_rate=5000.0)


def test_delay_samples_rounds_up_and_is_at_least_one():
    p = Plant.from_coefficients("x", [1.0], [1.0, 0.1, 1.0], ACT, loop_rate=50.0, delay=0.05)
    assert p.delay_samples == 3
    assert p.with_loop(delay=0.0).delay_samples == 1
    assert p.with_loop(delay=0.04).delay_samples == 2


def test_rational_from_and_to_python_control():
    import control

    tf = control.tf([2.0, 1.0], [1.0, 0.5, 4.0])
    r = Rational.from_tf(tf)
    assert r.num == (2.0, 1.0) and r.den == (1.0, 0.5, 4.0)
    back = r.tf()
    s = 0.7j
    assert complex(back(s)) == pytest.approx(complex(r(s)))
    with pytest.raises(PlantError, match="continuous"):
        Rational.from_tf(control.tf([1.0], [1.0, -0.5], 0.1))


def _model_file(tmp_path, **extra):
    plant = paper_pendulum_plant()
    data = {"model": {"kind": "transfer_function", "input": "actuator_position", "output": "boom_roll",
                      "input_unit": "m", "num": list(plant.theta_u.num), "den": list(plant.theta_u.den)},
            "fit": {"method": "test"}, "source": {"bag": "none"}}
    data.update(extra)
    path = tmp_path / "model.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, plant


def test_identified_model_file_with_explicit_limits(tmp_path):
    path, reference = _model_file(tmp_path)
    act = ActuatorLimits(-0.15, 0.15, 0.05, max_power=70.0, unit="m")
    plant = plant_from_model_file(path, actuator=act)
    assert plant.theta_u == reference.theta_u
    assert plant.actuator == act and plant.force_u is None


def test_identified_model_file_without_limits_or_preset_is_refused(tmp_path):
    path, _ = _model_file(tmp_path)
    with pytest.raises(PlantError, match="names no preset"):
        plant_from_model_file(path)


def test_identified_model_file_takes_limits_from_its_preset(tmp_path):
    path, _ = _model_file(tmp_path, preset="paper_pendulum")
    plant = plant_from_model_file(path)
    suspension = load_suspension("paper_pendulum")
    cap = suspension.actuator_capability
    # the cylinder's stroke about its rest length (the identified deviations' origin), its flow limit
    assert plant.actuator.position_min == pytest.approx(cap.position_min - suspension.rest_u)
    assert plant.actuator.position_max == pytest.approx(cap.position_max - suspension.rest_u)
    assert plant.actuator.max_velocity == 0.05 and plant.actuator.max_power is None
    assert plant.force_u is not None
    # a model in metres cannot borrow the limits of a machine whose actuator turns in radians
    path, _ = _model_file(tmp_path, preset="lab_cable")
    with pytest.raises(PlantError, match="its input is in m but preset 'lab_cable'"):
        plant_from_model_file(path)


def test_malformed_model_files_are_refused_with_the_reason(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: {kind: state_space}\n")
    with pytest.raises(PlantError, match="transfer_function"):
        plant_from_model_file(bad, actuator=ACT)
    bad.write_text("model: {kind: transfer_function, num: [1.0]}\n")
    with pytest.raises(PlantError, match="den"):
        plant_from_model_file(bad, actuator=ACT)
    bad.write_text("- not a mapping\n")
    with pytest.raises(PlantError, match="model"):
        plant_from_model_file(bad, actuator=ACT)


def test_preset_adapter_uses_the_suspension_models():
    import control

    suspension = load_suspension("paper_pendulum")
    linear = suspension.linearize()
    plant = plant_from_preset("paper_pendulum")
    assert plant.name == "paper_pendulum"
    s = 1.3j
    assert complex(plant.theta_u(s)) == pytest.approx(complex(control.evalfr(linear.theta_u, s)))
    # the frame rolls about the ground, its reference point frame_height above it: θ/φ - h s² θ/a_y
    h = suspension.params["frame_height"]
    expected = control.evalfr(linear.theta_phi, s) - h * s * s * control.evalfr(linear.theta_accel_y, s)
    assert complex(plant.theta_phi(s)) == pytest.approx(complex(expected))
    # on its own pivot the undamped pendulum feels no frame roll at all
    assert frame_roll_paths(linear, 0.0) == (None, frame_roll_paths(linear, 0.0)[1])
    # a cylinder: limits in the deviation from its rest length, flow-limited (no power line)
    cap = suspension.actuator_capability
    assert plant.actuator.position_min == pytest.approx(cap.position_min - suspension.rest_u)
    assert plant.actuator.position_max == pytest.approx(cap.position_max - suspension.rest_u)
    assert plant.actuator.max_velocity == cap.no_load_speed and plant.actuator.max_power is None
    assert plant.actuator.unit == "m" and plant.rest_position == suspension.rest_u


@pytest.mark.parametrize("preset", ["lab_cable", "paper_pendulum"])
def test_frame_roll_path_matches_the_simulated_machine(preset):
    """A small slanted step (frame and ground rolling about the ground) in the nonlinear simulator, the
    machine passive, against the linear θ/φ of the design plant: they agree to the linearisation's
    order, and θ/φ without the lateral-acceleration term does not."""
    from boom_slope.control.evaluate import SlantedStep, _lsim
    from boom_slope.sim.compose import load_machine, run_variant
    from boom_slope.sim.scenario import scenario_from_mapping

    amplitude = math.radians(0.2)
    sc = scenario_from_mapping({"kind": "slant", "duration": 12.0, "slant": {"slope": amplitude, "ramp_time": 1.0},
                                "sensor": {"dropout_probability": 0.0, "false_echo_probability": 0.0}}, "small")
    machine = load_machine(preset)
    r = run_variant(sc, machine, "passive")
    t, theta = r.series["t"], r.series["boom_roll"] - r.series["boom_roll"][0]
    plant = plant_from_preset(preset)
    phi = SlantedStep(amplitude, 1.0).angle(t)
    linear = _lsim(plant.theta_phi, t, phi)
    scale = np.max(np.abs(linear))
    assert scale > 0.01 * amplitude  # the pendulum barely feels it: 2 % of the step
    assert np.max(np.abs(theta - linear)) < 0.02 * scale
    alone = suspension_tf(preset)
    if alone is not None:
        assert np.max(np.abs(theta - _lsim(alone, t, phi))) > 0.1 * scale


def suspension_tf(preset):
    from boom_slope.control.plant import frame_roll_paths

    return frame_roll_paths(load_suspension(preset).linearize(), 0.0)[0]


def test_unknown_preset_is_a_plant_error():
    with pytest.raises(PlantError, match="unknown preset 'nope'"):
        plant_from_preset("nope")
