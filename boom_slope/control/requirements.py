"""What a slope-loop design must meet (`DesignOptions`), the refusal a design that meets none of it
raises (`DesignError`), and the passive suspension's figures the requirements are measured against.

Requirements (`DesignOptions`, checked by `boom_slope.control.analyzer.Analyzer.refusal`; a refused
candidate is tallied by the requirement that bound it, and a design that none meets says so):
- stable loop and a stable increment filter (anti-windup), every closed-loop pole at least as damped
  as the passive suspension, gain and phase margins of the sampled loop with its delay;
- the design step (frame and field roll together, `DesignOptions.scenario`, at most `stroke_use` of
  what the stroke can reach) inside the actuator's stroke, speed and force-speed line;
- sensor noise (the plant's noise_std, held between the sensors' pings) moves the actuator by at most
  `noise_travel_per_minute` times the design step's actuator change per minute: no chatter;
- from `above_resonance` times the resonance up the passive suspension filters: a ground tilt there
  moves the actuator at most `tilt_follow` times what following it at standstill would, and the
  loop's sensitivity |S| stays within `sensitivity_allowance`: the tractor-roll transmissibility on a
  flat field (S θ/φ) and the roll to ground on the shaker (S (θ/φ - 1)) no worse than the passive
  suspension's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from boom_slope.control.evaluate import SlantedStep
from boom_slope.control.plant import Plant


class DesignError(ValueError):
    """No design meets the requirements; the message says which requirement bound."""


@dataclass(frozen=True)
class DesignOptions:
    scenario: SlantedStep = field(default_factory=SlantedStep)  # the design step (and the benchmark's)
    small_signal_amplitude: float = math.radians(1.0)  # the LQG stays inside the envelope up to this step
    paper_envelope_amplitude: float | None = None      # the paper-style design does up to this; None: the step
    stroke_use: float = 0.9                   # the design step needs at most this share of the stroke
    noise_bandwidth: float | None = None      # rad/s; None: 4x the suspension's resonance
    noise_travel_per_minute: float = 1.0      # sensor noise moves the actuator <= this x the step's change a minute
    above_resonance: float = 2.0              # from this x the resonance up, the passive suspension filters:
    tilt_follow: float = 1.0                  # actuator motion per ground tilt <= this x following it at rest
    sensitivity_allowance: float = 1.1        # |S|: transmissibility <= this x the passive suspension's
    min_gain_margin_db: float = 6.0
    min_phase_margin_deg: float = 30.0
    min_damping_all: float | None = None      # no closed-loop pole worse damped; None: the suspension's own
    target_damping: float = 0.42              # dominant damping the LQG design must reach
    finalists: int = 4                        # LQG candidates measured on the design step with limits
    horizon: float | None = None              # s; None: default_horizon(plant)
    feedforward: bool = True                  # design the frame-roll feedforward (needs theta_phi)
    rate_damping: bool = False                # damp the resonance from the boom gyro (needs a boom IMU)
    # design the slope loop again on the plant with the rate damping closed inside (a fallback kept for a
    # lost gyro). Off by default: measured with the frame-roll feedforward it gave lab_cable's hill_drive
    # 0.53x passive peak against 0.49x, for twice the design time; without a frame IMU it helps (RMS
    # 0.35x -> 0.24x, turn_on_slope 0.23x -> 0.15x): `boom-slope design --damped-redesign`
    damped_redesign: bool = False
    # floors every gated variant of the plant set (resonance +-15 %, damping x0.5/x2, delay +50 %) must
    # hold: by default the node's own refusal floors (min_gain_margin_db, min_phase_margin_deg), so a
    # running node never refuses its design on a plant 15 % off; the nominal plant holds the ones above.
    # 6 dB over +-15 % costs the LQG its target damping (the lab plant's candidates keep 4.9-5.8 dB at -15 %)
    robust: bool = True                       # refuse (or back off) what fails a gated variant's floors
    robust_gain_margin_db: float = 3.0
    robust_phase_margin_deg: float = 20.0

    def bandwidth(self, plant: Plant) -> float:
        if self.noise_bandwidth is not None:
            return float(self.noise_bandwidth)
        return 4.0 * plant.resonance()[0]

    def damping_floor(self, plant: Plant) -> float:
        if self.min_damping_all is not None:
            return float(self.min_damping_all)
        # the suspension's own damping (with a rate damping closed inside: the physical plant's)
        return min(plant.physical.resonance()[1], 0.3)

    def design_step(self, plant: Plant) -> tuple[SlantedStep, str]:
        """The design step: `scenario`, made smaller where the stroke cannot reach it or the sensors
        cannot see it (`stroke_use` of the slope the stroke reaches, of the roll to ground the sensors
        measure: right after the ramp the boom is that far from the ground), and why (empty when it is
        as asked)."""
        step = self.scenario
        asked = abs(step.amplitude)
        limits = []
        change = step_actuator_change(plant, step.amplitude)
        act = plant.actuator
        end = act.position_max if change > 0 else act.position_min
        if change != 0.0 and end != 0.0:
            limits.append((abs(end / change) * asked, "the stroke reaches a {:.2f}° slope"))
        if plant.roll_range is not None:
            # before the loop can act the boom is as far from the ground as the passive one
            swing = passive_swing(plant.physical, step)  # the same step with a rate damping inside
            limits.append((plant.roll_range / swing, "the sensors measure {:.2f}° of slope (the "
                           f"passive boom swings {swing:.2f}x the step from the ground before the loop acts; "
                           "beyond, fewer than two sensors answer a range)"))
        if not limits:
            return step, ""
        reach, why = min(limits)
        if self.stroke_use * reach >= asked:
            return step, ""
        smaller = replace(step, amplitude=math.copysign(self.stroke_use * reach, step.amplitude))
        return smaller, (why.format(math.degrees(reach)) + f": the design step is "
                         f"{math.degrees(abs(smaller.amplitude)):.2f}° instead of {math.degrees(asked):.2f}°")


def passive_swing(plant: Plant, step: SlantedStep) -> float:
    """Largest roll to ground of the passive suspension over the step's amplitude, within the ramp and
    a quarter of the resonance's period after it (the time the loop needs to act)."""
    from boom_slope.control.evaluate import _lsim

    wp, _ = plant.resonance()
    t = np.linspace(0.0, step.ramp_time + 0.5 * math.pi / wp, 400)
    phi = step.angle(t) / step.amplitude
    theta = _lsim(plant.theta_phi, t, phi) if plant.theta_phi is not None else np.zeros_like(t)
    return max(1.0, float(np.max(np.abs(theta - phi))))


def passive_settling_time(plant: Plant, step: SlantedStep) -> float:
    """The time the passive suspension's resonance takes to decay from the design step to its
    tolerance, ln(|amplitude| / tolerance) / (ζ ω) of θ/u's slowest oscillatory pole pair (inf when it is
    undamped): a controller that brings the boom to the ground slower than that does nothing useful."""
    wp, zp = plant.resonance()
    ratio = abs(step.amplitude) / step.tolerance
    if ratio <= 1.0:
        return 0.0
    return math.log(ratio) / (zp * wp) if zp * wp > 0 else math.inf


def step_actuator_change(plant: Plant, amplitude: float) -> float:
    """The actuator change (deviation from rest) that puts the boom parallel to a slope of `amplitude`
    on which the frame stands: θ/u(0) u = (1 - θ/φ(0)) amplitude."""
    phi0 = plant.theta_phi.dc_gain() if plant.theta_phi is not None else 0.0
    return (1.0 - phi0) * amplitude / plant.theta_u.dc_gain()
