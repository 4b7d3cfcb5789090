"""Identification experiments: the actuator driven open-loop along a multisine while the slope
controller is off, as the `identification` scenario does (config/scenarios/identification.yaml).

How the excitation reaches the actuator. The motor controller takes its target from the excitation
instead of from the actuator driver, as a Jrk G2 does with its input mode set to analog and a
signal source on its input (it then ignores the serial "set target" commands; the driver still
reads the potentiometer and publishes actuator/state). So the slope controller stays OFF (its HOLD
targets go nowhere), the motor controller's own position loop moves the actuator, and nothing
downstream of the potentiometer and the sensors knows it is an experiment: the actuator/state and
roll/estimate that identification reads are the drivers' and the estimator's, as on the machine.
The in-process loop (`boom-slope simulate identification`, variant `excitation`) wraps the loop's
motor controller (`ExcitedMotorController`); the graph's simulator (`MachineSimulator`, the
`suspension_sim` node) drives its emulated Jrk the same way each plant step (`MotorControllerInput`).

The excitation is the one `boom-slope identify --design-excitation` would write for the machine
(`boom_slope.identification.excitation.multisine_for_actuator` on the preset's actuator section:
its stroke, and half the DC motor's no-load speed, where it gives its peak power under load),
centred on the actuator's rest position (where the linear model holds), with the boom's roll held
to `max_roll` by the preset's own linear model as the prior; or a file it wrote (`file`).

In the in-process loop the parts that would publish on the graph's topics are wrapped so that what
they publish is kept: the actuator driver's feedback (actuator/state: stamp, position, velocity),
the roll estimator's estimate after every range (roll/estimate, as the node publishes it) and the
ranges themselves; `ExcitationResult.measured` holds them, and `boom_slope.sim.record` writes them
to a rosbag2 bag with the graph's topic names, which `boom-slope identify` reads as it reads a bag
of the machine.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.result import SimResult
from boom_slope.sim.spec import build

FEEDBACK_MAX = 4095  # the Jrk G2's 12-bit target and feedback range
LEAD_IN = 2.0  # s more: the first estimate comes a few pings after t = 0, and the record must still hold every period


@dataclass(frozen=True)
class Excitation:
    """The scenario's `excitation:` section: the multisine and how long it plays."""

    period: float = 100.0
    settle_periods: int = 1
    periods: int = 5
    frequency_min: float = 0.02
    frequency_max: float = 2.0
    lines: int = 100
    amplitude_fraction: float = 0.25
    max_roll: float = 0.0
    shape: str = "prior"
    seed: int = 0
    trials: int = 1
    file: str = ""
    base_dir: str = field(default="", compare=False)

    SPECS = (
        ParamSpec("period", 100.0, "the multisine's period: its line spacing is 1/period", "s", 1.0, 3600.0),
        ParamSpec("settle_periods", 1, "leading periods for the transient to die out (identify skips them: "
                  "--skip-periods)", "", 0, 100),
        ParamSpec("periods", 5, "periods averaged after the settling ones", "", 1, 1000),
        ParamSpec("frequency_min", 0.02, "lowest excited line", "Hz", 1e-4, 100.0),
        ParamSpec("frequency_max", 2.0, "highest excited line", "Hz", 1e-4, 100.0),
        ParamSpec("lines", 100, "excited lines, log-spaced", "", 1, 10000),
        ParamSpec("amplitude_fraction", 0.25, "share of the distance from rest to the nearer end stop", "",
                  1e-3, 1.0),
        ParamSpec("max_roll", 0.0, "the boom's peak roll predicted by the preset's linear model (0: no limit)",
                  "rad", 0.0, 1.0),
        ParamSpec("shape", "prior", "line amplitudes: flat, flat_velocity, or prior (held down where the "
                  "preset's linear model amplifies)", choices=("flat", "flat_velocity", "prior")),
        ParamSpec("seed", 0, "seed of the random phases", "", 0, 2**31 - 1),
        ParamSpec("trials", 1, "random starts of the crest-factor optimisation (the best is kept)", "", 1, 20),
        ParamSpec("file", "", "a multisine written by boom-slope identify --design-excitation, instead of "
                  "designing one (relative to the scenario file)"),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "excitation", base_dir: str | Path = "") -> Excitation:
        exc = build(cls, cls.SPECS, values, path, base_dir=str(base_dir))
        if exc.frequency_max <= exc.frequency_min:
            raise ParameterError(f"{path}.frequency_max", f"{exc.frequency_max!r} Hz must exceed frequency_min "
                                 f"{exc.frequency_min!r} Hz")
        if exc.frequency_min * exc.period < 1.0 - 1e-9:
            raise ParameterError(f"{path}.frequency_min", f"{exc.frequency_min!r} Hz is below the period's first "
                                 f"harmonic {1.0 / exc.period:.4g} Hz")
        if exc.file and not exc.path.is_file():
            raise ParameterError(f"{path}.file", f"'{exc.path}' does not exist")
        return exc

    @property
    def path(self) -> Path:
        p = Path(self.file)
        return p if p.is_absolute() or not self.base_dir else Path(self.base_dir) / p

    @property
    def duration(self) -> float:
        """The whole experiment: the settling periods, the averaged ones, and LEAD_IN (the estimator's
        first pairs come a few pings after the start, and identify cuts whole periods back from the
        record's end)."""
        return (self.settle_periods + self.periods) * self.period + LEAD_IN

    def multisine(self, machine):
        """The excitation for `machine` (a `boom_slope.sim.compose.Machine`), in its actuator
        coordinate about its rest position: read from `file`, or designed (and kept: a design takes
        seconds, and the graph's simulator and the in-process loop must play the same one)."""
        key = (self, str(self.path.resolve()) if self.file else "", _machine_key(machine))
        if key not in _DESIGNS:
            _DESIGNS[key] = self.design(actuator_limits_of(machine), float(machine.plant.rest_u),
                                        prior_response(machine), machine.name)
        return _DESIGNS[key]

    def design(self, limits, centre: float | None = None, prior=None, name: str = "the machine"):
        """The multisine for an actuator of `limits` (identification's ActuatorLimits) about `centre`
        (None: the middle of the stroke), `prior` the boom's θ/u response (f -> complex) if known."""
        from boom_slope.identification.errors import IdentificationError
        from boom_slope.identification.excitation import Multisine, multisine_for_actuator

        lo, hi = limits.position_min, limits.position_max
        if self.file:
            try:
                ms = Multisine.read(self.path)
            except IdentificationError as exc:
                raise ParameterError("excitation.file", str(exc)) from None
            if abs(ms.period_s - self.period) > 1e-9 * self.period:
                raise ParameterError("excitation.file", f"'{self.path}' has a period of {ms.period_s:g} s, the "
                                     f"scenario's excitation.period is {self.period:g} s")
            low, high = ms.offset - ms.peak(0), ms.offset + ms.peak(0)
            if low < lo or high > hi:
                raise ParameterError("excitation.file", f"'{self.path}' moves the actuator over {low:.4g}..{high:.4g}, "
                                     f"beyond the stroke {lo:g}..{hi:g} {limits.unit}")
            return ms
        options: dict[str, Any] = {"lines": self.lines, "shape": self.shape, "seed": self.seed,
                                   "trials": self.trials, "amplitude_fraction": self.amplitude_fraction,
                                   "centre": centre}
        if self.shape == "prior" or self.max_roll > 0.0:
            if prior is None:
                raise ParameterError("excitation.shape", f"{name} has no linear model for the prior (shape "
                                     "'prior', max_roll): give the preset's machine section, or use shape 'flat' "
                                     "and no max_roll")
            options["output_response"] = prior
        if self.max_roll > 0.0:
            options["peak_output"] = self.max_roll
        try:
            return multisine_for_actuator(limits, self.frequency_min, self.frequency_max, self.period, **options)
        except IdentificationError as exc:
            raise ParameterError("excitation", str(exc)) from None


_DESIGNS: dict = {}


def _machine_key(machine) -> tuple:
    lin = machine.linear
    tf = None if lin is None else (tuple(np.ravel(lin.theta_u.num[0][0])), tuple(np.ravel(lin.theta_u.den[0][0])))
    return (machine.name, tuple(machine.plant.actuator_range), float(machine.plant.rest_u),
            repr(sorted((machine.shared or {}).get("actuator", {}).items())), tf)


def actuator_limits_of(machine):
    """The excitation's limits for a simulated machine: from its preset's actuator section as
    identification reads it, else from the actuator physics (stroke; speed as `actuator_limits`)."""
    from boom_slope.identification.excitation import ActuatorLimits, actuator_limits

    section = (machine.shared or {}).get("actuator")
    if section:
        return actuator_limits(section)
    act = machine.actuator
    lo, hi = machine.plant.actuator_range
    speed = 0.5 * act.max_speed if getattr(act, "kind", "") == "dc_motor_pulley" else act.max_speed
    return ActuatorLimits(lo, hi, speed, machine.plant.actuator_unit)


def prior_response(machine):
    """The machine's own linear θ/u (boom_slope.models' linearisation) as f -> complex response, the
    prior a user has before measuring; None for a plant without one."""
    lin = machine.linear
    if lin is None:
        return None
    num = np.ravel(lin.theta_u.num[0][0]).astype(float)
    den = np.ravel(lin.theta_u.den[0][0]).astype(float)

    def response(frequency_hz):
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return np.polyval(num, s) / np.polyval(den, s)
    return response


class MotorControllerInput:
    """The motor controller's target from the excitation, plant step by plant step: the potentiometer's
    counts at the excitation's position (the input scaled to the feedback, as one calibrates a Jrk's
    analog input), from t = 0 to the end."""

    def __init__(self, excitation: Excitation, machine, h: float):
        self.excitation = excitation
        self.multisine = excitation.multisine(machine)
        pot = machine.potentiometer
        self._p0, self._scale = pot.position_at_0, FEEDBACK_MAX / (pot.position_at_4095 - pot.position_at_0)
        self.h = float(h)
        per = round(self.multisine.period_s / self.h)
        # one period tabulated on the plant steps when the period holds a whole number of them
        self._table = None
        if per > 0 and abs(per * self.h - self.multisine.period_s) <= 1e-9 * self.multisine.period_s:
            self._table = [self.counts(u) for u in self.multisine.position(np.arange(per) * self.h)]
        from boom_slope.drivers.jrk_host import JrkHost

        self._host = JrkHost()
        self.ignored_targets = 0  # the driver's "set target" commands, which the input mode ignores

    def counts(self, position: float) -> int:
        c = round((float(position) - self._p0) * self._scale)
        return min(max(c, 0), FEEDBACK_MAX)

    def target(self, k: int) -> int:
        """The target at plant step k (time k h)."""
        if self._table is not None:
            return self._table[k % len(self._table)]
        return self.counts(self.multisine.position(k * self.h))

    def position(self, t) -> np.ndarray:
        """The excitation's position at times `t` (the commanded position)."""
        return self.multisine.position(np.asarray(t, dtype=float))

    def drive(self, jrk, k: int, t: float) -> None:
        """Set the Jrk device's target for plant step k (before its PID runs at time t)."""
        if self._host.framing.crc != jrk.crc:  # speak the device's framing (its "Enable CRC")
            self._host = type(self._host)(crc=jrk.crc)
        jrk.receive(self._host.set_target(self.target(k)), t)


class ExcitedMotorController:
    """The in-process loop's motor controller (the JrkDeviceCore protocol) with its target from the
    excitation; the actuator driver's targets are counted and ignored."""

    def __init__(self, device, source: MotorControllerInput):
        self.device = device
        self.source = source
        self.name = f"{getattr(device, 'name', type(device).__name__)}, target from the excitation"
        self.feedback_time: float | None = None  # when the feedback it holds was read

    def set_target(self, counts: int) -> None:
        self.source.ignored_targets += 1

    def set_feedback(self, counts: int) -> None:
        self.device.set_feedback(counts)

    @property
    def scaled_feedback(self) -> int:
        return self.device.scaled_feedback

    def update(self, t: float) -> float:
        # the loop hands the potentiometer's reading over just before this call: it was read at t
        self.feedback_time = t
        k = round(t / self.source.h)
        self.source.drive(self.device.device, k, t)
        return self.device.update(t)


class RecordingDriver:
    """The actuator driver, its feedback kept as the node publishes it on actuator/state: stamped
    when the motor controller read the potentiometer (`device.feedback_time`; the in-process loop
    hands the driver the reading of the step before, which a real motor controller, sampling its
    feedback continuously, would not), the driver's position and velocity."""

    def __init__(self, driver, device=None):
        self.driver = driver
        self.device = device
        self.name = getattr(driver, "name", type(driver).__name__)
        self.rows: list[tuple[float, float, float]] = []

    def command(self, mode, position, velocity, max_velocity, t):
        return self.driver.command(mode, position, velocity, max_velocity, t)

    def feedback(self, counts: int, stamp: float) -> None:
        self.driver.feedback(counts, stamp)
        core = self.driver.core
        read = getattr(self.device, "feedback_time", None)
        if core.position is not None:
            when = float(core.position_stamp) if read is None else min(float(read), float(stamp))
            if not self.rows or when > self.rows[-1][0]:
                self.rows.append((when, float(core.position), float(core.velocity)))

    def step(self, t: float):
        return self.driver.step(t)

    @property
    def position(self):
        return self.driver.position

    def target_counts(self, position: float) -> int:
        return self.driver.target_counts(position)


ESTIMATE_FIELDS = ("stamp", "valid", "status", "roll_to_ground", "roll_to_ground_rate", "height_left",
                   "height_right", "height_difference", "height_mean", "height_rate", "age_left", "age_right",
                   "rejected_left", "rejected_right", "imu_fused", "boom_roll", "field_slope", "sources",
                   "boom_roll_rate", "frame_roll", "frame_roll_rate", "tip_height_left", "tip_height_right",
                   "ground_fit_residual")


class RecordingEstimator:
    """The roll estimator, its estimate after every range kept as the node publishes it on
    roll/estimate, and the ranges (side, value, stamp) as the drivers publish them."""

    def __init__(self, estimator):
        self.estimator = estimator
        self.name = getattr(estimator, "name", type(estimator).__name__)
        self.estimates: list[tuple] = []
        # the outer pair always (the bag's range topics), an inner sensor from its first range
        self.ranges: dict[str, list[tuple[float, float]]] = {"left": [], "right": []}

    def update(self, side: str, range_m: float, stamp: float, min_range: float | None = None):
        accepted = self.estimator.update(side, range_m, stamp, min_range)
        self.ranges.setdefault(side, []).append((float(stamp), float(range_m)))
        e = self.estimator.estimate(stamp)
        self.estimates.append(tuple(float(getattr(e, name)) for name in ESTIMATE_FIELDS))
        return accepted

    def update_inertial(self, which: str, gyro_x: float, accel_y: float, accel_z: float, stamp: float):
        update = getattr(self.estimator, "update_inertial", None)  # an estimator without IMU inputs ignores them
        return False if update is None else update(which, gyro_x, accel_y, accel_z, stamp)

    def estimate(self, t: float):
        return self.estimator.estimate(t)


@dataclass
class ExcitationResult(SimResult):
    """A SimResult with what the machine's nodes would have published (module docstring): `measured`
    maps 'actuator_state' (t, position, velocity), 'roll_estimate' (ESTIMATE_FIELDS, t the stamp),
    'range_left' / 'range_right' (t, range) and 'excitation' (t, the commanded position) to arrays."""

    measured: dict = field(default_factory=dict)
    multisine: Any = None
    excitation: Excitation | None = None


class ExcitationParts:
    """What the `excitation` variant changes in a run (the hook in `compose.run_variant`)."""

    def __init__(self, excitation: Excitation, machine, h: float):
        self.excitation = excitation
        self.source = MotorControllerInput(excitation, machine, h)

    def wrap(self, device, driver, estimator):
        self.device = ExcitedMotorController(device, self.source)
        self.driver = RecordingDriver(driver, self.device)
        self.estimator = RecordingEstimator(estimator)
        return self.device, self.driver, self.estimator

    def result(self, result: SimResult) -> ExcitationResult:
        est = np.array(self.estimator.estimates, dtype=float).reshape(-1, len(ESTIMATE_FIELDS))
        state = np.array(self.driver.rows, dtype=float).reshape(-1, 3)
        measured = {
            "actuator_state": {"t": state[:, 0], "position": state[:, 1], "velocity": state[:, 2]},
            "roll_estimate": {("t" if name == "stamp" else name): est[:, i] for i, name in enumerate(ESTIMATE_FIELDS)},
        }
        for side, rows in self.estimator.ranges.items():
            r = np.array(rows, dtype=float).reshape(-1, 2)
            measured[f"range_{side}"] = {"t": r[:, 0], "range": r[:, 1]}
        t = result.series["t"]
        measured["excitation"] = {"t": t, "position": self.source.position(t)}
        values = {name: getattr(result, name) for name in SimResult.__dataclass_fields__}
        values["notes"] = dict(values["notes"], ignored_driver_targets=float(self.source.ignored_targets))
        return ExcitationResult(**values, measured=measured, multisine=self.source.multisine,
                                excitation=self.excitation)


def describe(excitation: Excitation, machine) -> str:
    """One line: what the experiment plays on this machine."""
    ms = excitation.multisine(machine)
    f = ms.frequencies_hz
    unit = machine.plant.actuator_unit
    return (f"multisine of {f.size} lines {f[0]:.3g}..{f[-1]:.3g} Hz, period {ms.period_s:g} s, "
            f"{ms.offset:.4g} ± {ms.peak(0):.3g} {unit}, peak speed {ms.peak(1):.3g} {unit}/s, "
            f"{excitation.settle_periods} settling + {excitation.periods} periods ({excitation.duration:g} s)")


__all__ = ["Excitation", "ExcitationParts", "ExcitationResult", "ExcitedMotorController", "MotorControllerInput",
           "RecordingDriver", "RecordingEstimator", "actuator_limits_of", "describe", "prior_response"]
