"""The preset's passive suspension, as a run is judged against it: the machine the simulator runs
(boom_slope.sim.compose.Machine, through its linear model), its boom-roll-per-frame-roll response
alone (θ/φ) and with the tractor rolling about the ground (the transmissibility a field puts in),
its natural frequency and damping, the tips' and sensors' height at rest, and whether Welch lines
can resolve its resonance."""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from boom_slope.analysis.options import AnalysisError

if TYPE_CHECKING:  # the machine is the simulator's; sim is imported only when a preset is loaded
    from boom_slope.identification.frf import FrequencyResponse
    from boom_slope.sim.compose import Machine


def load_preset(preset: str | Path) -> Machine:
    """The machine of a preset (name or parameter file): `sim.compose.load_machine`'s, the one the
    simulator runs; a bad preset is an AnalysisError naming it."""
    from boom_slope.config import ConfigError
    from boom_slope.params import ParameterError
    from boom_slope.sim.compose import load_machine

    try:
        return load_machine(preset)
    except (ConfigError, ParameterError) as exc:
        raise AnalysisError(f"preset '{preset}': {exc}") from exc


def theta_phi(machine: Machine, frequency_hz) -> np.ndarray:
    """θ/φ of the passive suspension: the frame rolling about its own reference point (the pivot)."""
    lm = machine.linear
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    return np.polyval(lm.num_phi, s) / np.polyval(lm.den, s)


def transmissibility(machine: Machine, frequency_hz) -> np.ndarray:
    """Boom roll per frame roll of the passive suspension for a tractor rolling about the ground: its
    reference point, `frame_height` up, then moves sideways, a_y = −h φ'' (REP 103: positive roll =
    left up), so θ/φ − h s² θ/a_y. This is what a field (or a simulated one) puts into the suspension."""
    lm, h = machine.linear, machine.plant.frame_height
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    return (np.polyval(lm.num_phi, s) - h * s * s * lm.num_ay) / np.polyval(lm.den, s)


def natural_frequency_hz(machine: Machine) -> float | None:
    wn = machine.linear.natural_frequency if machine.linear is not None else None
    return None if wn is None or not math.isfinite(wn) else wn / (2 * math.pi)


def damping_ratio(machine: Machine) -> float | None:
    return machine.linear.damping_ratio if machine.linear is not None else None


def rest_heights(machine: Machine) -> tuple[float, float]:
    """(tips, sensors): their mean height over level ground with the machine at rest."""
    p = machine.plant
    pose = p.boom_pose(p.rest_state[0], p.rest_u, 0.0, (0.0, p.frame_height))
    return 0.5 * (pose.tip_left[1] + pose.tip_right[1]), p.sensor_rest_height



def resolution_warning(frf: FrequencyResponse, machine: Machine) -> list[str]:
    """A warning when the Welch lines are too coarse for the passive resonance's half-power band:
    the measured peak is then flattened (Hann window; Bendat & Piersol's bias −(B_e/B_r)²/3 under 2 %
    needs B_e ≤ 0.245 B_r), so it is a lower bound."""
    fn, zeta = natural_frequency_hz(machine), damping_ratio(machine)
    if not fn or zeta is None or not 0 < zeta < 1:
        return []
    band = 2 * zeta * fn
    enbw = 1.5 * frf.resolution_hz  # Hann window's noise bandwidth
    if enbw <= 0.245 * band:
        return []
    segment = 1.5 / (0.245 * band)
    return [f"lines {frf.resolution_hz:.3g} Hz apart cannot resolve the resonance at {fn:.3g} Hz (half-power "
            f"band {band:.3g} Hz, ζ ≈ {zeta:.2g}): the measured peak there is flattened, a lower bound; segments of "
            f"{segment:.0f} s (a record of at least {2 * segment:.0f} s, --segment) would resolve it"]


