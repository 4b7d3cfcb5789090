"""`suspension_sim`: the simulated machine on a scenario, its devices emulated over ByteFrame topics.

It runs `boom_slope.sim.machine.MachineSimulator` (the same physics as `boom-slope simulate`) in
real time or faster (`rate_factor` simulated seconds per wall second), and publishes:

* `/clock` (rosgraph_msgs/Clock) every plant step when `publish_clock` is set, so the other nodes
  run on the simulation's time with `use_sim_time`;
* `sim/ultrasonic/<id>/raw`: each height sensor's `R####\\r` frames (ByteFrame, sensor-data QoS):
  `left`, `right` and the preset's `sensors.inner` between them (2 to 6 in all; `sensors.inner` set
  on this node overrides the preset's, e.g. to try 5 sensors: give the roll estimator the same);
* `sim/actuator/raw_out`: the motor controller's (Jrk G2) answers to the bytes the actuator driver
  sends on `sim/actuator/raw_in` (raw device bytes: sensor-data QoS, like the driver's; its host
  side times out and re-asks a lost answer, as on a serial line);
* `sim/state` (boom_slope_msgs/SuspensionState): the ground truth, at `state_rate`;
* `imu/frame` and `imu/boom` (sensor_msgs/Imu, REP 145) for the IMUs the preset's `imu:` section
  fits: gyro and accelerometer, no orientation (orientation_covariance[0] = -1), the covariances
  of the unit's white noise, frame_id `imu_frame_link` / `imu_boom_link`, stamped when measured and
  sent when the unit's latency is over. The planar model has no pitch, yaw or longitudinal motion:
  angular_velocity y, z and linear_acceleration x are 0.

The machine comes from `preset` (a preset name or a parameter file, read with boom_slope.config:
the same file the other nodes get with --params-file), what happens to it from `scenario`.

The simulation waits at t = 0 (publishing /clock and sim/state at t = 0 twice a second, so the other
nodes have a time) until the service `~/start` (std_srvs/Trigger) is called, which `boom-slope sim`
does once the graph is connected; `autostart: true` starts it at once (e.g. from a launch file).
When the scenario ends the simulation stops (the clock stops with it) and the diagnostics say so.

Pacing. With `lockstep` (the default) the simulation advances a plant step only when the loop's
messages for the last one have arrived (`boom_slope.sim.lockstep`: the estimates of the IMU samples
sent, then of the frames sent, the controller's and the actuator driver's ticks), and never faster than `rate_factor`: a seed gives
the same run on a quiet and on a loaded machine, only slower. A node of the loop that stops
answering for `lockstep_timeout` wall seconds twice is declared dead (an error naming it, in the log and the
diagnostics) and no longer waited for. The stages named in `lockstep_expect` (`boom-slope sim` and
the sim launch file name all three) are waited for from the start: the first plant step waits until
the simulator sees their publishers (and the height sensors' drivers its frames' subscribers), and
their first ticks are waited for, so that a node slow to start on a loaded machine is not left
behind; other stages are waited for once their publisher is seen. Without `lockstep` (it can be switched off live, as
`boom-slope sim` does when a node dies) it runs on the wall clock alone (`rate_factor`), as fast as
it can when it cannot keep up.
"""
from __future__ import annotations

import math
import sys
import time

from boom_slope_msgs.msg import BoomRoll, ByteFrame, ControllerStatus, SuspensionState
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from boom_slope.nodes.runtime import (
    ERROR,
    OK,
    SENSOR_QOS,
    WARN,
    Diagnostics,
    ValidatedParameters,
    run,
    seconds_to_stamp,
    stamp_to_seconds,
)
from boom_slope.params import ParamSpec
from boom_slope.topics import (
    CLOCK,
    CONTROLLER_STATUS,
    DEFAULT_NAMESPACE,
    FRAME_BASE,
    FRAME_IMU,
    IMU_TOPICS,
    NODE_ROLL_ESTIMATOR,
    NODE_SUSPENSION_SIM,
    ROLL_ESTIMATE,
    SIM_ACTUATOR_RAW_IN,
    SIM_ACTUATOR_RAW_OUT,
    SIM_STATE,
    sim_ultrasonic_raw_topic,
    sonar_frame,
)


def _stages_problem(value: str) -> str | None:
    from boom_slope.sim.lockstep import parse_stages

    try:
        parse_stages(value)
    except ValueError as exc:
        return f"lockstep_expect: {exc}"
    return None


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("preset", "lab_cable", "machine preset name or parameter file", read_only=True),
    ParamSpec("scenario", "hill_drive", "scenario name or scenario file", read_only=True),
    ParamSpec("seed", -1, "seed of every random draw (-1: the scenario's own)", minimum=-1, read_only=True),
    ParamSpec("duration", 0.0, "simulated seconds (0: the scenario's own)", "s", 0.0, 86400.0, read_only=True),
    ParamSpec("sensors.inner", "", "height sensors between the left and the right one, as the roll estimator's "
              "parameter of that name ('id:y' pairs); empty: the preset's own", read_only=True),
    ParamSpec("dampers", -1.0, "each damper of the machine's pair (-1: the preset's own)", "N s/m", -1.0, 1e7,
              read_only=True),
    ParamSpec("plant_rate", 100.0, "rate of the plant's integration steps", "Hz", 10.0, 2000.0, read_only=True),
    ParamSpec("rate_factor", 1.0, "simulated seconds per wall second", "", 0.01, 100.0),
    ParamSpec("publish_clock", True, "publish /clock for the other nodes' use_sim_time"),
    ParamSpec("state_rate", 50.0, "rate of sim/state (at most plant_rate: it is published on plant steps)", "Hz",
              1.0, 1000.0, read_only=True),
    ParamSpec("tick", 0.005, "wall-clock period at which the simulation catches up with real time", "s",
              0.001, 0.1),
    ParamSpec("autostart", False, "start the scenario at once instead of waiting for ~/start", read_only=True),
    ParamSpec("lockstep", True, "advance a plant step only when the loop's messages for the last one have arrived "
              "(results independent of the machine's load); false: pace on the wall clock alone"),
    ParamSpec("lockstep_expect", "", "the loop's stages waited for from the start, comma separated: estimator, "
              "controller, driver (empty: those whose publisher is there at the start)", read_only=True,
              constraint=_stages_problem),
    ParamSpec("lockstep_controller_rate", 0.0, "the slope controller's loop rate, whose ticks the lockstep waits for "
              "(0: its loop_rate in the preset's file, else the scenario's loop; a live change is followed)", "Hz",
              0.0, 1000.0, read_only=True),
    ParamSpec("lockstep_timeout", 5.0, "wall seconds a lockstep wait may last before it is given up (a lost "
              "message); a node that keeps it waiting twice with nothing heard is dead, no longer waited for", "s",
              0.1, 600.0, read_only=True),
)
WAITING_PERIOD = 0.5  # s of wall time between the t = 0 clock and state messages while waiting

MAX_LAG = 0.5  # s of simulated time behind the wall clock before the pacing gives up catching up


class SuspensionSimNode(Node):
    def __init__(self):
        super().__init__(NODE_SUSPENSION_SIM, namespace=DEFAULT_NAMESPACE)
        from boom_slope.sim.compose import load_machine
        from boom_slope.sim.loop import LoopTiming
        from boom_slope.sim.machine import MachineSimulator
        from boom_slope.sim.scenario import load_scenario

        self.params = ValidatedParameters(self, PARAMS, apply=self._apply)
        values = self.params.values()
        scenario = load_scenario(values["scenario"])
        if values["duration"] > 0.0:
            scenario = scenario.with_(duration=values["duration"])
        timing = LoopTiming.from_mapping({**_timing_values(scenario.timing), "plant_rate": values["plant_rate"]})
        machine = load_machine(values["preset"], dampers=None if values["dampers"] < 0 else values["dampers"])
        if values["sensors.inner"]:
            from boom_slope.sim.compose import with_inner_sensors

            machine = with_inner_sensors(machine, values["sensors.inner"])
        self.sim = MachineSimulator(scenario, machine, seed=None if values["seed"] < 0 else values["seed"],
                                    timing=timing, state_rate=values["state_rate"])
        self.scenario_name = scenario.name
        self._clock_pub = self.create_publisher(Clock, CLOCK, 10)
        self._raw_pubs = {side: self.create_publisher(ByteFrame, sim_ultrasonic_raw_topic(side), SENSOR_QOS)
                          for side in self.sim.sensor_ids}
        self._out_pub = self.create_publisher(ByteFrame, SIM_ACTUATOR_RAW_OUT, SENSOR_QOS)
        self._state_pub = self.create_publisher(SuspensionState, SIM_STATE, SENSOR_QOS)
        self._imu_pubs = {name: self.create_publisher(Imu, IMU_TOPICS[name], SENSOR_QOS) for name in self.sim.imus}
        spec = self.sim.imu_spec
        self._gyro_var = (spec.gyro_noise_density ** 2 * spec.rate + spec.gyro_bias_instability ** 2
                          + spec.gyro_initial_bias ** 2)
        self._accel_var = spec.accel_noise_density ** 2 * spec.rate + spec.accel_bias ** 2
        self.create_subscription(ByteFrame, SIM_ACTUATOR_RAW_IN, self._on_raw_in, SENSOR_QOS)
        from std_srvs.srv import Trigger

        self.create_service(Trigger, "~/start", self._on_start)
        from boom_slope.sim.lockstep import Lockstep

        self.lockstep = Lockstep(self.sim.h, *_loop_periods(values["preset"], timing, values["lockstep_controller_rate"]),
                                 timeout=values["lockstep_timeout"])
        self._lockstep_on = values["lockstep"]
        self._deaths_logged = 0
        self._clock_pending = False  # lockstep: the last step's frames are out, its clock not yet
        self._frames_pending: list | None = None  # lockstep: the last step's frames, sent after its IMU samples
        self._answered_imus: set[str] = set()  # IMU topics the roll estimator takes (it answers each sample)
        self._named_stages: tuple[str, ...] = ()  # lockstep_expect, read at the start
        self._loop_wait_since: float | None = None  # lockstep: waiting for the named stages since (wall time)
        self._estimator_gave_up = 0
        self.create_subscription(BoomRoll, ROLL_ESTIMATE, self._on_estimate, SENSOR_QOS)
        self.create_subscription(ControllerStatus, CONTROLLER_STATUS, self._on_status, SENSOR_QOS)
        self.started = values["autostart"]
        self._last_waiting = -math.inf
        self._rate_factor = values["rate_factor"]
        self._publish_clock = values["publish_clock"]
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self._lag_resets = 0
        self._achieved = (time.monotonic(), 0.0, 0.0)  # for the achieved rate in diagnostics
        from rclpy.clock import Clock as RclClock
        from rclpy.clock import ClockType

        self._timer = self.create_timer(values["tick"], self._on_tick, clock=RclClock(clock_type=ClockType.STEADY_TIME))
        self.diagnostics = Diagnostics(self, hardware_id="suspension_sim")
        self.diagnostics.add("simulation", self._diagnose)
        self.diagnostics.add("devices", self._diagnose_devices)
        cal = self.sim.calibration()
        self.get_logger().info(
            f"{scenario.name} on {machine.name}: {self.sim.duration:g} s at {1.0 / self.sim.h:g} Hz, rate factor "
            f"{self._rate_factor:g}; the actuator driver's matching calibration: counts {cal['calibration_counts']} "
            f"<-> positions {cal['calibration_positions']}")
        if self.started and self._lockstep_on:  # autostart: the loop is expected as by ~/start
            self._expect_loop()

    def _apply(self, values: dict) -> None:
        # keep the simulated time continuous across a change of pace
        self._sim0, self._wall0 = self.sim.t, time.monotonic()
        self._rate_factor = values["rate_factor"]
        self._publish_clock = values["publish_clock"]

    def _on_estimate(self, msg: BoomRoll) -> None:
        if self.started and self._lockstep_on:
            from boom_slope.sim.lockstep import ESTIMATOR

            stage = self.lockstep.stages[ESTIMATOR]
            if not stage.active:  # an estimator that came up after the start: which IMUs does it take?
                self._find_answered_imus()
            self.lockstep.estimate_received(time.monotonic())
            self._advance()

    def _on_status(self, msg: ControllerStatus) -> None:
        if self.started and self._lockstep_on:
            self.lockstep.status_received(stamp_to_seconds(msg.header.stamp), time.monotonic())
            self._advance()

    def _on_raw_in(self, msg: ByteFrame) -> None:
        answer = self.sim.receive(bytes(msg.data))
        if answer:
            out = ByteFrame()
            out.header.stamp = seconds_to_stamp(self.sim.t)
            out.header.frame_id = "actuator"
            out.data = list(answer)
            self._out_pub.publish(out)
        if self.started and self._lockstep_on:
            self.lockstep.driver_bytes_received(stamp_to_seconds(msg.header.stamp), time.monotonic())
            self._advance()

    def _on_start(self, request, response):
        sim = self.sim
        if sim.finished:
            response.success, response.message = False, f"the scenario finished at {sim.t:.1f} s"
        elif self.started:
            response.success, response.message = True, f"already running, at {sim.t:.3f} s"
        else:
            self.started = True
            self._sim0, self._wall0 = sim.t, time.monotonic()
            if self._lockstep_on:
                self._expect_loop()
            response.success = True
            response.message = f"started {self.scenario_name} on {sim.machine.name} ({sim.duration:g} s)"
            self.get_logger().info(response.message)
        return response

    def _on_tick(self) -> None:
        sim = self.sim
        if sim.finished:
            return
        if not self.started:
            self._wait_at_start()
            return
        if self._lockstep_on:
            self._advance()
            return
        target = self._sim0 + self._rate_factor * (time.monotonic() - self._wall0)
        if target - sim.t > MAX_LAG:  # cannot keep up: run as fast as we can from here
            self._lag_resets += 1
            self._sim0, self._wall0 = sim.t, time.monotonic()
            target = sim.t + sim.h
        while sim.t + 0.5 * sim.h < target and not sim.finished:
            self._send_frames(self._step()[1])
            if self._publish_clock:
                self._clock_pub.publish(Clock(clock=seconds_to_stamp(sim.t)))
        self._finish_if_done()

    def _wait_at_start(self) -> None:
        """Not stepping yet: the t = 0 clock and state now and then, so that the other nodes have a time."""
        sim, now = self.sim, time.monotonic()
        if now - self._last_waiting >= WAITING_PERIOD:
            self._last_waiting = now
            if self._publish_clock:
                self._clock_pub.publish(Clock(clock=seconds_to_stamp(sim.t)))
            self._state_pub.publish(self._state_msg(sim.physics.truth()))
        self._sim0, self._wall0 = sim.t, now  # the pace starts with the first step

    def _step(self) -> tuple[int, list]:
        """One plant step: its IMU samples and state are published, its sensor frames returned (to be
        sent by `_send_frames`: lockstep sends them once the estimator has taken the IMU samples, the
        in-process loop's order). Returns (IMU samples sent that the estimator answers, frames)."""
        frames = []
        answered = 0
        for o in self.sim.step():
            if o.kind == "ultrasonic":
                frames.append(o)
            elif o.kind == "imu":
                self._imu_pubs[o.side].publish(self._imu_msg(o))
                answered += o.side in self._answered_imus
            else:
                self._state_pub.publish(self._state_msg(o.truth))
        return answered, frames

    def _send_frames(self, frames: list) -> int:
        for o in frames:
            msg = ByteFrame()
            msg.header.stamp = seconds_to_stamp(o.stamp)
            msg.header.frame_id = sonar_frame(o.side)
            msg.data = list(o.data)
            self._raw_pubs[o.side].publish(msg)
        return len(frames)

    def _find_answered_imus(self) -> None:
        """The IMU topics the roll estimator subscribes to: it answers each of their samples."""
        wanted = (NODE_ROLL_ESTIMATOR, DEFAULT_NAMESPACE)
        self._answered_imus = {
            name for name in self._imu_pubs
            if any((info.node_name, info.node_namespace) == wanted
                   for info in self.get_subscriptions_info_by_topic(self.resolve_topic_name(IMU_TOPICS[name])))}

    def _finish_if_done(self) -> None:
        sim = self.sim
        if sim.finished:  # the final state, at the scenario's end: who waits for the end sees it
            self._state_pub.publish(self._state_msg(sim.physics.truth()))
            self.get_logger().info(f"scenario finished at {sim.t:.3f} s")

    def _expect_loop(self) -> None:
        """At the start: wait for the stages named in lockstep_expect from their first tick, and for
        every other stage of the loop whose publisher is there already."""
        from boom_slope.sim import lockstep as ls

        self._named_stages = ls.parse_stages(self.params["lockstep_expect"])
        for stage in self._named_stages:
            self.lockstep.expect(stage, since=self.sim.t)
        for stage, topic in _stage_topics().items():
            if self.count_publishers(self.resolve_topic_name(topic)):
                self.lockstep.expect(stage)
        self._loop_wait_since = time.monotonic() if self._named_stages else None
        self._find_answered_imus()

    def _loop_missing(self) -> list[str]:
        """What of the named stages this node does not see yet: their publishers, and the subscribers
        of the bytes it sends them (the ultrasonic drivers feeding the estimator, the actuator driver)."""
        from boom_slope.sim import lockstep as ls

        topics = _stage_topics()
        missing = [f"a publisher of {topics[stage]}" for stage in self._named_stages
                   if not self.count_publishers(self.resolve_topic_name(topics[stage]))]
        if ls.ESTIMATOR in self._named_stages:
            missing += [f"a subscriber of {sim_ultrasonic_raw_topic(side)}" for side, pub in self._raw_pubs.items()
                        if not pub.get_subscription_count()]
        if ls.DRIVER in self._named_stages and not self._out_pub.get_subscription_count():
            missing.append(f"a subscriber of {SIM_ACTUATOR_RAW_OUT}")
        return missing

    def _loop_ready(self) -> bool:
        """Lockstep, before the first step: the named stages are there (or, after two lockstep
        timeouts, the run goes on without them, as the lockstep's own dead-node rule would)."""
        if self._loop_wait_since is None:
            return True
        missing = self._loop_missing()
        waited = time.monotonic() - self._loop_wait_since
        if missing and waited < 2.0 * self.lockstep.timeout:
            return False
        if missing:
            self.get_logger().warn(f"lockstep: starting without {', '.join(missing)} after {waited:.1f} s of waiting "
                                   "(lockstep_expect names them: are those nodes running?)")
        else:
            self.get_logger().info(f"lockstep: {', '.join(self._named_stages)} there after {waited:.1f} s: stepping")
        self._loop_wait_since = None
        self._find_answered_imus()  # the estimator's subscriptions, now that it is there
        return True

    def _advance(self) -> None:
        """Lockstep: as many plant steps as the loop's messages and `rate_factor` allow."""
        sim = self.sim
        if sim.finished or not self.started:
            return
        if not self._loop_ready():
            self._wait_at_start()
            return
        now = time.monotonic()
        target = self._sim0 + self._rate_factor * (now - self._wall0)
        if target - sim.t > MAX_LAG:  # held back by the loop: pace from here (lockstep: no warning)
            self._sim0, self._wall0 = sim.t, now
            target = sim.t + sim.h
        lockstep = self.lockstep
        while not sim.finished:
            wall = time.monotonic()
            if self._frames_pending is not None:  # the step's IMU samples first, then its frames
                if lockstep.blocking_a(wall):
                    break
                lockstep.frames_sent(self._send_frames(self._frames_pending))
                self._frames_pending = None
            if self._clock_pending:
                if lockstep.blocking_a(wall):
                    break
                if self._publish_clock:
                    self._clock_pub.publish(Clock(clock=seconds_to_stamp(sim.t)))
                self._clock_pending = False
            if lockstep.blocking_b(sim.t, wall) or sim.t + 0.5 * sim.h >= target:
                break
            imu_samples, self._frames_pending = self._step()
            lockstep.imu_samples_sent(imu_samples)
            self._clock_pending = True
        self._check_estimator()
        for why in lockstep.deaths[self._deaths_logged:]:
            self.get_logger().error(why)
        self._deaths_logged = len(lockstep.deaths)
        if not sim.finished:
            return
        if self._frames_pending is not None:
            self._send_frames(self._frames_pending)
            self._frames_pending = None
        if self._clock_pending and self._publish_clock:
            self._clock_pub.publish(Clock(clock=seconds_to_stamp(sim.t)))
            self._clock_pending = False
        self._finish_if_done()

    def _check_estimator(self) -> None:
        """After a given-up wait for the estimator, ask again which IMUs it takes (a live change of its
        use_imu / use_frame_imu ends or starts its answers to their samples)."""
        from boom_slope.sim.lockstep import ESTIMATOR

        gave_up = self.lockstep.stages[ESTIMATOR].gave_up
        if gave_up != self._estimator_gave_up:
            self._estimator_gave_up = gave_up
            self._find_answered_imus()

    def _imu_msg(self, o) -> Imu:
        msg = Imu()
        msg.header.stamp = seconds_to_stamp(o.stamp)
        msg.header.frame_id = FRAME_IMU[o.side]
        gyro, ay, az = o.truth
        msg.orientation_covariance[0] = -1.0  # REP 145: no orientation estimate
        msg.angular_velocity.x = float(gyro)
        msg.linear_acceleration.y, msg.linear_acceleration.z = float(ay), float(az)
        for i in (0, 4, 8):
            msg.angular_velocity_covariance[i] = self._gyro_var
            msg.linear_acceleration_covariance[i] = self._accel_var
        return msg

    def _state_msg(self, truth: tuple) -> SuspensionState:
        from boom_slope.sim.physics import TRUTH_FIELDS

        v = dict(zip(TRUTH_FIELDS, truth))
        msg = SuspensionState()
        msg.header.stamp = seconds_to_stamp(v["t"])
        msg.header.frame_id = FRAME_BASE
        msg.scenario = self.scenario_name
        for name in ("distance", "speed", "field_slope", "frame_roll", "frame_roll_rate", "boom_roll",
                     "boom_roll_rate", "roll_to_field", "roll_to_ground", "actuator_position", "actuator_velocity",
                     "actuator_power", "height_left", "height_right", "tip_height_left", "tip_height_right"):
            setattr(msg, name, float(v[name]))
        for side in ("left", "right"):
            setattr(msg, f"tip_contact_{side}", bool(v[f"tip_contact_{side}"]))
            setattr(msg, f"tip_contact_force_{side}", float(v[f"tip_contact_force_{side}"]))
            setattr(msg, f"cable_tension_{side}", float(v[f"cable_tension_{side}"]))
        return msg

    def _diagnose(self):
        sim = self.sim
        now = time.monotonic()
        wall, t_sim, _ = self._achieved
        achieved = (sim.t - t_sim) / (now - wall) if now > wall else math.nan
        self._achieved = (now, sim.t, 0.0)
        values = {"scenario": self.scenario_name, "preset": sim.machine.name, "seed": sim.seed,
                  "sim_time": f"{sim.t:.3f}", "duration": sim.duration, "rate_factor": self._rate_factor,
                  "achieved_rate_factor": f"{achieved:.2f}", "lag_resets": self._lag_resets,
                  "integrator_rejected_steps": sim.physics.stats.rejected}
        values["lockstep"] = self._lockstep_on
        if self._lockstep_on:
            values.update(self.lockstep.summary())
        if sim.finished:
            return OK, f"finished at {sim.t:.1f} s", values
        if not self.started:
            return OK, "waiting for ~/start", values
        if self._lockstep_on and self.lockstep.dead():
            return ERROR, "; ".join(self.lockstep.dead()), values
        if not self._lockstep_on and self._lag_resets:
            return WARN, f"cannot keep up with rate factor {self._rate_factor:g}", values
        return OK, "running", values

    def _diagnose_devices(self):
        sim = self.sim
        jrk = sim.jrk
        values = {**{f"frames_{side}": count for side, count in sim.frames.items()},
                  "actuator_bytes_in": sim.bytes_in, "actuator_bytes_out": sim.bytes_out,
                  "jrk_target": getattr(jrk, "target", ""), "jrk_duty_cycle": getattr(jrk, "duty_cycle", ""),
                  "jrk_error_flags_halting": getattr(jrk, "error_flags_halting", "")}
        values.update({k: str(v) for k, v in sim.calibration().items()})
        return OK, "emulating the sensors and the motor controller", values


def _stage_topics() -> dict[str, str]:
    """Each lockstep stage's topic, the one whose publisher says the stage is in the graph (the sim
    package is imported at first use: the node starts without it)."""
    from boom_slope.sim import lockstep as ls

    return {ls.ESTIMATOR: ROLL_ESTIMATE, ls.CONTROLLER: CONTROLLER_STATUS, ls.DRIVER: SIM_ACTUATOR_RAW_IN}


def _loop_periods(preset: str, timing, given_rate: float = 0.0) -> tuple[float, float]:
    """(controller, actuator driver) tick periods [s]: the controller at `given_rate` when given
    (> 0), the nodes' rates from the preset file, else the controller at the scenario's loop rate
    (which its design is made for) and the driver at its own default; the lockstep follows a live
    change of either."""
    from boom_slope.config import node_parameters, preset_path
    from boom_slope.drivers.actuator import PARAMS as DRIVER_PARAMS
    from boom_slope.topics import NODE_ACTUATOR_DRIVER, NODE_SLOPE_CONTROLLER

    controller_rate = timing.controller_rate
    driver_rate = next(p.default for p in DRIVER_PARAMS if p.name == "rate")
    path = preset_path(preset)  # the machine was loaded from it already: it exists
    controller_rate = float(node_parameters(path, f"{DEFAULT_NAMESPACE}/{NODE_SLOPE_CONTROLLER}").get(
        "loop_rate", controller_rate))
    driver_rate = float(node_parameters(path, f"{DEFAULT_NAMESPACE}/{NODE_ACTUATOR_DRIVER}").get("rate", driver_rate))
    return 1.0 / (given_rate if given_rate > 0.0 else controller_rate), 1.0 / driver_rate


def _timing_values(timing) -> dict:
    return {name: getattr(timing, name) for name in ("controller_rate", "driver_rate", "range_delay",
                                                     "command_delay", "state_delay", "record_rate")}


def main(args: list[str] | None = None) -> int:
    return run(SuspensionSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
