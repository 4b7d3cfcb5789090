"""The in-process closed loop: sensors -> roll estimator -> controller -> actuator driver -> motor
controller -> actuator -> plant, each at its own rate, with transport delays, deterministic.

Scheduling. Time advances in plant steps h (100 Hz by default). Every other part acts on the plant
step nearest to its own clock: the sensors ping at their free-running rate from a seeded phase, the
controller and the actuator driver run at their loop rates, and messages between parts (range ->
estimator, command -> driver, actuator state -> controller) arrive `range_delay`, `command_delay`
and `state_delay` after they were sent, on the plant step nearest to that (a sensor's own latency
adds to its range's delay). Within a step the order is fixed: pings, deliveries, driver cycle
(feedback in, target out), controller, motor controller's PID, actuator, plant. So a range can be
delivered on the step of its ping, while a command or a state, sent during a step (a command early,
on an estimate's arrival, or at the controller's tick), arrives one step later at the earliest: at
100 Hz the default delays come out as 20 ms from ping to estimator (2 ms plus the sensor's 20 ms)
and 10 ms for commands and states (5 ms each). The run's notes say what each delay came out as
(`effective_*_delay`). Nothing reads a clock and every
random number was drawn before the loop (`signals`), so a seed reproduces a run bit for bit.

The plant step is RK4 with the embedded error estimate of `integrate`; the actuator's cubic and the
frame's motion (tabulated at the half steps) give every stage its inputs.

The run returns its wall time and its process CPU time (a busy machine disturbs the first most).
"""
from __future__ import annotations

import math
import time
from array import array
from collections import deque
from dataclasses import dataclass

import numpy as np

from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.integrate import Tolerance
from boom_slope.sim.parts import DirectRanges
from boom_slope.sim.physics import TIP_CONTACT, TRUTH_FIELDS, Physics, TipContact, equilibrium
from boom_slope.sim.signals import OpenLoop
from boom_slope.sim.spec import build

CHANNELS = (*TRUTH_FIELDS, "command_position", "command_hold", "estimate_roll", "estimate_valid")
PING_CHANNELS = ("t", "reported", "true_range", "height", "outcome")


@dataclass(frozen=True)
class LoopTiming:
    plant_rate: float = 100.0
    controller_rate: float = 50.0
    driver_rate: float = 50.0
    range_delay: float = 0.002
    command_delay: float = 0.005
    state_delay: float = 0.005
    record_rate: float = 20.0

    SPECS = (
        ParamSpec("plant_rate", 100.0, "rate of the plant's integration steps", "Hz", 10.0, 10000.0),
        ParamSpec("controller_rate", 50.0, "slope controller's loop rate", "Hz", 1.0, 1000.0),
        ParamSpec("driver_rate", 50.0, "actuator driver's cycle: target out, feedback in", "Hz", 1.0, 1000.0),
        ParamSpec("range_delay", 0.002, "transport of a range from its driver to the estimator (the sensor's "
                  "latency adds to it)", "s", 0.0, 1.0),
        ParamSpec("command_delay", 0.005, "transport of a command from the controller to the motor "
                  "controller", "s", 0.0, 1.0),
        ParamSpec("state_delay", 0.005, "transport of the actuator's state from the device to the controller",
                  "s", 0.0, 1.0),
        ParamSpec("record_rate", 20.0, "rate of the recorded series (0: every plant step)", "Hz", 0.0, 10000.0),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "timing") -> LoopTiming:
        timing = build(cls, cls.SPECS, values, path)
        for name in ("controller_rate", "driver_rate", "record_rate"):
            if getattr(timing, name) > timing.plant_rate:
                raise ParameterError(f"{path}.{name}", f"{getattr(timing, name)!r} Hz is above the plant rate "
                                     f"{timing.plant_rate!r} Hz")
        return timing

    @property
    def h(self) -> float:
        return 1.0 / self.plant_rate


class ClosedLoop:
    def __init__(self, plant, actuator, potentiometer, sensors, estimator, controller, driver, device,
                 timing: LoopTiming | None = None, tolerance: Tolerance | None = None,
                 error_control: bool = True, range_drivers: dict | None = None, imus: dict | None = None,
                 contact: TipContact | None = TIP_CONTACT):
        self.imus = dict(imus or {})  # boom_slope.sim.imu SimulatedImu by name ('frame', 'boom')
        self.contact = contact  # tip-ground contact (None: tips pass through the soil, as before it existed)
        self.range_drivers = range_drivers or {}  # by sensor id; DirectRanges where none is given
        self.plant = plant
        self.actuator = actuator
        self.pot = potentiometer
        self.sensors = sensors
        self.estimator = estimator
        self.controller = controller
        self.driver = driver
        self.device = device
        self.timing = timing or LoopTiming()
        self.tolerance = tolerance or Tolerance()
        self.error_control = error_control

    def run(self, ol: OpenLoop, pot_rng: np.random.Generator, initial_u: float | None = None) -> dict:
        """Run the loop over the open-loop signals; returns the recorded series, pings and statistics."""
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        timing = self.timing
        h = ol.h
        if abs(h - timing.h) > 1e-12:
            raise ValueError(f"open-loop signals were made for h={h!r} s, the loop runs at {timing.h!r} s")
        n = ol.n_steps
        phys = Physics(self.plant, self.actuator, self.pot, self.sensors, ol, pot_rng, self.tolerance,
                       self.error_control, initial_u, self.contact)
        estimator, controller, driver, device = self.estimator, self.controller, self.driver, self.device
        counts = phys.feedback_counts()
        device.set_feedback(counts)
        device.set_target(counts)
        driver.feedback(counts, 0.0)

        ctrl_period = 1.0 / timing.controller_rate
        drv_period = 1.0 / timing.driver_rate
        ctrl_j = drv_j = 0
        next_ctrl = next_drv = next_rec = 0
        rec_every = 1 if timing.record_rate <= 0 else max(1, round(timing.plant_rate / timing.record_rate))
        # a command or a state leaves during its step, after that step's deliveries: it arrives on
        # the next step at the earliest (an early command, sent on an estimate's arrival, too)
        d_cmd = max(1, round(timing.command_delay / h))
        d_state = max(1, round(timing.state_delay / h))
        ids = phys.sensor_ids  # left, right, then the inner sensors
        delays = [round((timing.range_delay + self.sensors[side].latency) / h) for side in ids]
        latencies = [self.sensors[side].latency for side in ids]
        # messages in flight, (due step, ...) in the order sent; `never` past the last step
        never = n + 1
        ranges: deque = deque()
        commands: deque = deque()
        states: deque = deque()
        next_range = next_command = next_state = never
        feedback_position = driver.position
        estimate = None
        command = None
        rec = {name: array("d") for name in CHANNELS}
        record = tuple(rec[name].append for name in TRUTH_FIELDS)
        record_command = tuple(rec[name].append for name in CHANNELS if name not in TRUTH_FIELDS)
        pings_rec = {side: {name: array("d") for name in PING_CHANNELS} for side in ids}
        ping_record = [tuple(pings_rec[side][name].append for name in PING_CHANNELS) for side in ids]
        nan = math.nan
        range_drivers = [self.range_drivers.get(side) or DirectRanges() for side in ids]
        frames = [self.sensors[side].frame for side in ids]
        # what a too-close code stands for: the driver's min_range, as on sensor_msgs/Range
        min_range_of = {side: getattr(driver, "min_range", None) or self.sensors[side].min_range
                        for side, driver in zip(ids, range_drivers)}
        # bound once: what runs every step
        update_estimator, estimate_at, controller_step = estimator.update, estimator.estimate, controller.step
        preview = getattr(controller, "preview", None)
        driver_command, driver_feedback, driver_step = driver.command, driver.feedback, driver.step
        target_counts = driver.target_counts
        set_feedback, set_target, device_update = device.set_feedback, device.set_target, device.update
        feedback_counts, advance, truth = phys.feedback_counts, phys.advance, phys.truth
        # the IMUs' samples (sim.imu): to an estimator that takes raw IMU samples, `latency` later
        update_inertial = getattr(estimator, "update_inertial", None)
        sampler = None
        if self.imus and update_inertial is not None:
            from boom_slope.sim.imu import ImuSampler

            sampler = ImuSampler(phys, self.imus)
        inertial: deque = deque()

        for k in range(n + 1):
            t = k * h
            # -- IMUs: sampled every step they are due, delivered on the step their latency ends -----
            if sampler is not None:
                for sample in sampler.step():
                    inertial.append(sample)
                if inertial:
                    due = [x for x in inertial if x[5] <= k]
                    if due:
                        for name, gyro, ay, az, stamp, _ in due:
                            update_inertial(name, gyro, ay, az, stamp)
                        inertial = deque(x for x in inertial if x[5] > k)
            # -- sensors: ping on the plant step nearest to their own clock --------------------------
            if phys.next_ping_step == k:
                for si, i in phys.due_pings():
                    reported, true_range, height = phys.ping(si, i)
                    # the sensor's frame reaches its driver `latency` after the ping
                    for value, stamp in range_drivers[si].receive(reported, frames[si](reported),
                                                                  t + latencies[si]):
                        ranges.append((k + delays[si], ids[si], value, stamp))
                    for append, value in zip(ping_record[si], (t, reported, true_range, height,
                                                               float(phys.ping_outcome(si, i)))):
                        append(value)
                next_range = ranges[0][0] if ranges else never
            if next_range <= k:
                while ranges and ranges[0][0] <= k:
                    _, side, value, stamp = ranges.popleft()
                    update_estimator(side, value, stamp, min_range_of[side])
                    if preview is not None:  # the node's command_on_estimate: the next tick's command, now
                        early = preview(t, estimate_at(t), feedback_position)
                        if early is not None:
                            command = early
                            commands.append((k + d_cmd, early))
                            next_command = commands[0][0]
                next_range = ranges[0][0] if ranges else never
            if next_state <= k:
                while states and states[0][0] <= k:
                    feedback_position = states.popleft()[1]
                next_state = states[0][0] if states else never
            if next_command <= k:
                while commands and commands[0][0] <= k:
                    c = commands.popleft()[1]
                    driver_command(c.mode, c.position, c.velocity, c.max_velocity, t)
                next_command = commands[0][0] if commands else never
            # -- actuator driver: read the device's feedback, send the next target --------------------
            if k == next_drv:
                driver_feedback(device.scaled_feedback, t)
                states.append((k + d_state, driver.position))
                next_state = states[0][0]
                target = driver_step(t)
                if target is not None:
                    set_target(target_counts(target))
                drv_j += 1
                next_drv = round(drv_j * drv_period / h)
            # -- controller ----------------------------------------------------------------------
            if k == next_ctrl:
                estimate = estimate_at(t)
                out = controller_step(t, estimate, feedback_position)
                command = out[0] if isinstance(out, tuple) else out
                commands.append((k + d_cmd, command))
                next_command = commands[0][0]
                ctrl_j += 1
                next_ctrl = round(ctrl_j * ctrl_period / h)
            # -- record (the state at t) ------------------------------------------------------------
            if k == next_rec:
                next_rec = k + rec_every
                for append, value in zip(record, truth()):
                    append(value)
                for append, value in zip(record_command, (
                        command.position if command is not None else nan,
                        1.0 if command is not None and command.mode == 1 else 0.0,
                        estimate.roll_to_ground if estimate is not None else nan,
                        1.0 if estimate is not None and estimate.valid else 0.0)):
                    append(value)
            if k == n:
                break
            # -- motor controller, actuator and plant ------------------------------------------------
            set_feedback(feedback_counts())
            advance(device_update(t))

        effective = {f"effective_range_delay_{side}": delays[i] * h for i, side in enumerate(ids)}
        effective["effective_command_delay"] = d_cmd * h
        effective["effective_state_delay"] = d_state * h
        return {
            "delays": effective,
            "series": {name: np.frombuffer(values, dtype=float).copy() for name, values in rec.items()},
            "pings": {side: {name: np.frombuffer(v, dtype=float).copy() for name, v in r.items()}
                      for side, r in pings_rec.items()},
            "integrator": phys.integrator_stats(),
            "wall_time": time.perf_counter() - wall0,
            "cpu_time": time.process_time() - cpu0,
        }


__all__ = ["CHANNELS", "ClosedLoop", "LoopTiming", "equilibrium"]
