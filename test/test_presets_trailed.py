"""The trailed sprayers' presets: a 24 m and a 36 m boom with the roll resonance real trailed booms have
(0.15-0.4 Hz) from a centring element, a hydraulic cylinder, and a settled start that finds the boom
parallel to the slope (last round's trapezium-only presets found a boom at -72 deg near a stroke end)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from boom_slope.models import Inputs, load_suspension
from boom_slope.sim.compose import load_machine, settled_actuator
from boom_slope.sim.physics import equilibrium

TRAILED = [("trailed_24m", 24.0, (600.0, 900.0)), ("trailed_36m", 36.0, (1200.0, 1800.0))]


@pytest.mark.parametrize("preset,width,mass_range", TRAILED)
def test_trailed_boom_resonates_at_a_trailed_booms_frequency(preset, width, mass_range):
    susp = load_suspension(preset)
    lin = susp.linearize()
    f = lin.natural_frequency / (2.0 * math.pi)
    assert 0.15 <= f <= 0.4
    assert 0.05 <= lin.damping_ratio <= 0.2
    assert susp.actuator["type"] == "hydraulic_cylinder"
    assert 2.0 * susp.params["boom_half_width"] == width
    assert mass_range[0] <= susp.params["boom_mass"] <= mass_range[1]
    # the centring element is what puts it there: gravity alone would leave it below 0.15 Hz
    assert susp.params["centring_stiffness"] > 0.0
    assert lin.stiffness - susp.params["centring_stiffness"] < (2.0 * math.pi * 0.15) ** 2 * lin.mass


@pytest.mark.parametrize("preset", [p for p, _, _ in TRAILED])
def test_trailed_boom_rings_at_its_linear_frequency_on_the_nonlinear_model(preset):
    """The frequency the simulator's model (the nonlinear fast path) rings at, undamped, from the zero
    crossings of a small free swing: the linear model's, so the 0.15-0.4 Hz are the machine's."""
    susp = load_suspension(preset)
    data = {"machine": dict(susp.params, joint_damping=0.0, centring_damping=0.0), "actuator": susp.actuator,
            "sensors": susp.sensors}
    undamped = load_suspension(data)
    w = undamped.linearize().natural_frequency
    still = undamped.rest_inputs
    duration = 5.0 * 2.0 * math.pi / w
    sol = solve_ivp(lambda t, x: undamped.derivatives(t, x, still), (0.0, duration),
                    [undamped.rest_theta + 1e-4, 0.0], method="DOP853", rtol=1e-11, atol=1e-15, dense_output=True)
    t = np.linspace(0.0, duration, 4000)
    y = sol.sol(t)[0] - undamped.rest_theta
    ups = [brentq(lambda s: sol.sol(s)[0] - undamped.rest_theta, t[i], t[i + 1])
           for i in range(len(t) - 1) if y[i] < 0.0 <= y[i + 1]]
    period = (ups[-1] - ups[0]) / (len(ups) - 1)
    assert period == pytest.approx(2.0 * math.pi / w, rel=1e-4)


class _Start:
    """What `settled_actuator` reads of an open loop: the frame's roll and acceleration and the field's
    slope at t = 0 (a frame standing on the slope)."""

    def __init__(self, slope: float):
        self.half = {"frame_roll": [slope], "frame_acc_y": [0.0], "frame_acc_z": [0.0]}
        self.steps = {"field_slope": [slope]}


@pytest.mark.parametrize("preset", [p for p, _, _ in TRAILED])
@pytest.mark.parametrize("slope_deg", [-10.0, -8.0, -5.0, 0.0, 3.0, 8.0, 10.0])
def test_settled_start_rests_the_boom_parallel_to_the_slope(preset, slope_deg):
    """The simulator's settled start: the actuator position it finds rests the boom at θ = β, and that is
    the only stable rest angle within ±40° (scanned on a grid of θ'' at rest, an independent look)."""
    slope = math.radians(slope_deg)
    plant = load_machine(preset).plant
    u = settled_actuator(plant, _Start(slope))
    lo, hi = plant.actuator_range
    assert lo < u < hi
    plant.reset()
    theta = equilibrium(plant, u, slope, guess=plant.rest_state[0] + slope)
    assert theta == pytest.approx(slope, abs=1e-9)
    susp = plant.model
    grid = np.linspace(slope - math.radians(40.0), slope + math.radians(40.0), 800)  # no node on β itself
    acc = []
    for th in grid:
        susp.reset()
        try:
            acc.append(susp.evaluate((float(th), 0.0), Inputs(u, roll=slope))[0])
        except Exception:  # the chain does not close there: no rest angle
            acc.append(math.nan)
    acc = np.array(acc)
    stable = [0.5 * (grid[i] + grid[i + 1]) for i in range(len(grid) - 1)
              if acc[i] > 0.0 > acc[i + 1]]  # θ'' falls through zero: a restoring rest angle
    assert len(stable) == 1 and abs(stable[0] - slope) < 1e-3


@pytest.mark.parametrize("preset", [p for p, _, _ in TRAILED])
def test_cylinder_holds_the_boom_on_the_slopes_with_force_to_spare(preset):
    """The static load on ±10° stays well inside the relief pressure's force (the slope maps' own
    load limit is half the stall force; a hydraulic cylinder should have far more)."""
    from boom_slope.models.slopes import slope_point

    susp = load_suspension(preset)
    for deg in (-10.0, 10.0):
        point = slope_point(susp, math.radians(deg))
        assert point.u is not None and point.monotonic
        assert abs(point.load) <= 0.25 * susp.actuator["max_force"]


def test_simulator_carries_the_centring_spring():
    """The in-process simulator integrates the sprung model: on the slanted step (frame rolled 5° in 1 s)
    the passive boom settles at the nonlinear rest angle of the rolled frame, the spring's share of the
    frame roll (θ/φ = 0.80 at DC against 0.48 for the same trapezium without it)."""
    from boom_slope.tuning.controllers import simulate

    susp = load_suspension("trailed_24m")
    result = simulate("slanted_step", "trailed_24m", variants=["passive"])[0]
    t, roll, boom = (result.series[k] for k in ("t", "frame_roll", "boom_roll"))
    late = t >= t[-1] - 5.0
    slope = float(np.mean(roll[late]))
    assert slope == pytest.approx(math.radians(5.0), rel=0.02)
    expected = susp.equilibrium(susp.rest_u, susp.rest_theta + slope, roll=slope)
    assert float(np.mean(boom[late])) == pytest.approx(expected, abs=0.01 * slope)
    plain = load_suspension({"machine": dict(susp.params, centring_stiffness=0.0), "actuator": susp.actuator,
                             "sensors": susp.sensors})
    without = plain.equilibrium(plain.rest_u, plain.rest_theta + slope, roll=slope)
    assert abs(expected - without) > 0.2 * slope  # the spring is what the simulator showed
