"""The simulated machine with its devices emulated at the byte level, stepped one plant step at a
time: the core of the `suspension_sim` node (pure: no rclpy, time is the simulation's own).

The devices speak what the real ones speak, so the drivers run exactly their machine code:

* each ultrasonic sensor sends `R####\\r` frames (MaxBotix HRXL style, millimetres; encoded by
  `boom_slope.drivers.maxbotix`) at its free-running rate; a frame leaves the sensor its latency
  after the ping;
* the motor controller is a Jrk G2 (`boom_slope.drivers.jrk_device.JrkDevice`): it takes the actuator
  driver's bytes, answers its reads, runs its PID every plant step and drives the actuator physics
  with its duty cycle (-600..600); the potentiometer's counts are its feedback.

`step()` advances one plant step and returns what the devices sent during it; `receive()` takes the
driver's bytes at the present time and returns the motor controller's answer.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from boom_slope.params import ParameterError
from boom_slope.sim.compose import (
    Machine,
    imu_spec,
    load_machine,
    make_jrk,
    make_sensors,
    open_loop,
    settled_actuator,
    streams_for,
)
from boom_slope.sim.imu import ImuSampler, make_imus
from boom_slope.sim.integrate import Tolerance
from boom_slope.sim.loop import LoopTiming
from boom_slope.sim.physics import TRUTH_FIELDS, Physics
from boom_slope.sim.scenario import Scenario


@dataclass(frozen=True)
class Output:
    """Something the machine sent: kind 'ultrasonic' (side, frame bytes), 'state' (truth tuple) or
    'imu' (side: the unit, 'frame' or 'boom'; truth: (gyro x rad/s, accel y, accel z m/s^2); stamp:
    the measurement's time, sent when its latency is over)."""

    kind: str
    stamp: float
    side: str = ""
    data: bytes = b""
    truth: tuple = ()


class MachineSimulator:
    def __init__(self, scenario: Scenario, machine: Machine | None = None, preset: str = "lab_cable",
                 seed: int | None = None, timing: LoopTiming | None = None, state_rate: float = 50.0,
                 error_control: bool = True, tolerance: Tolerance | None = None):
        self.scenario = scenario
        self.machine = machine or load_machine(preset)
        self.machine.reset()
        self.seed = scenario.seed if seed is None else int(seed)
        self.timing = timing or scenario.timing
        self.sensors = make_sensors(self.machine, scenario)
        streams = streams_for(self.machine, self.seed)
        ol = open_loop(scenario, self.machine, self.sensors, self.timing.h, streams)
        m = self.machine
        initial_u = settled_actuator(m.plant, ol) if scenario.start == "settled" else None
        self.physics = Physics(m.plant, m.actuator, m.potentiometer, self.sensors, ol, streams["potentiometer"],
                               tolerance, error_control, initial_u)
        # the IMUs of the preset and scenario (boom_slope.sim.imu), sampled as the in-process loop does
        self.imu_spec = imu_spec(m, scenario)
        self.imus = make_imus(self.imu_spec, ol.n_steps, self.timing.h, streams)
        self._imu_sampler = ImuSampler(self.physics, self.imus) if self.imus else None
        self._imu_pending: list = []
        counts = self.physics.feedback_counts()
        self.jrk, self.duty_max = make_jrk(m, counts)
        self.jrk.set_feedback(counts)
        # an identification scenario: the Jrk's target from the excitation (its input mode analog),
        # the actuator driver's targets ignored (boom_slope.sim.excitation)
        self.excitation = None
        if scenario.excitation is not None:
            from boom_slope.sim.excitation import MotorControllerInput

            self.excitation = MotorControllerInput(scenario.excitation, m, self.timing.h)
        self.h = self.timing.h
        if not 0.0 < state_rate <= self.timing.plant_rate:
            raise ParameterError("state_rate", f"{state_rate!r} Hz: sim/state is published on plant steps, at most "
                                 f"the plant rate {self.timing.plant_rate!r} Hz (allowed range (0, "
                                 f"{self.timing.plant_rate!r}] Hz)")
        # on the plant step nearest each 1/state_rate: 30 Hz at 100 Hz is 30 a second, 3 or 4 steps apart
        self._state_period = 1.0 / state_rate
        self._state_j = 0
        self._next_state = 0
        self._pending: deque[tuple[int, Output]] = deque()  # frames on their way out of the sensors
        self.sensor_ids = self.physics.sensor_ids  # left, right, then the inner sensors
        self.delays = [round(self.sensors[side].latency / self.h) for side in self.sensor_ids]
        self.bytes_in = 0
        self.bytes_out = 0
        self.frames = {side: 0 for side in self.sensor_ids}

    @property
    def t(self) -> float:
        return self.physics.t

    @property
    def finished(self) -> bool:
        return self.physics.k >= self.physics.n

    @property
    def duration(self) -> float:
        return self.physics.n * self.h

    def calibration(self) -> dict:
        """The actuator driver's calibration that matches this machine's potentiometer."""
        pot = self.machine.potentiometer
        lo, hi = self.machine.plant.actuator_range
        return {"calibration_counts": [pot.counts(lo), pot.counts(hi)], "calibration_positions": [lo, hi]}

    def receive(self, data: bytes) -> bytes:
        """The actuator driver's bytes, now; returns the motor controller's answer."""
        self.bytes_in += len(data)
        answer = self.jrk.receive(bytes(data), self.t)
        self.bytes_out += len(answer)
        return answer

    def step(self) -> list[Output]:
        """Advance one plant step; what the devices sent at the step's start time comes back."""
        phys = self.physics
        if self.finished:
            return []
        k = phys.k
        t = phys.t
        out: list[Output] = []
        if self._imu_sampler is not None:
            self._imu_pending.extend(self._imu_sampler.step())
            due = [x for x in self._imu_pending if x[5] <= k]
            if due:
                self._imu_pending = [x for x in self._imu_pending if x[5] > k]
                out.extend(Output("imu", stamp, name, truth=(gyro, ay, az)) for name, gyro, ay, az, stamp, _ in due)
        for si, i in phys.due_pings():
            reported, _, _ = phys.ping(si, i)
            side = self.sensor_ids[si]
            frame = self.sensors[side].frame(reported)
            self._pending.append((k + self.delays[si], Output("ultrasonic", t + self.sensors[side].latency, side, frame)))
        while self._pending and self._pending[0][0] <= k:
            o = self._pending.popleft()[1]
            self.frames[o.side] += 1
            out.append(o)
        if k >= self._next_state:
            out.append(Output("state", t, truth=phys.truth()))
            while self._next_state <= k:
                self._state_j += 1
                self._next_state = round(self._state_j * self._state_period / self.h)
        self.jrk.set_feedback(phys.feedback_counts())
        if self.excitation is not None:
            self.excitation.drive(self.jrk, k, t)
        duty = self.jrk.update(t) / self.duty_max
        phys.advance(duty)
        return out

    def truth(self) -> dict[str, float]:
        return dict(zip(TRUTH_FIELDS, self.physics.truth()))
