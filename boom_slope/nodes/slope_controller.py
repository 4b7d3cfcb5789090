"""`slope_controller`: roll/estimate + actuator/state -> actuator/command and controller/status at the
loop rate; modes OFF/AUTO/MANUAL/HOLD through controller/set_mode. With `command_on_estimate` (the
default) an estimate bringing a new range sample also sends the next period's command at once
(SlopeController.preview; one published on an IMU sample waits for the tick).

In OFF the controller relays an outside run's commands (controller/external_command, e.g.
`boom-slope commission` driving the actuator open-loop) instead of its HOLD, by their stamps, fresh,
clipped to the stroke and the speed limit (boom_slope.control.external): one publisher on
actuator/command, and a run that dies or falls silent leaves the actuator held by the controller.
In AUTO, MANUAL and HOLD outside commands are ignored.

A thin adapter around boom_slope.control.runtime.SlopeController: messages in, plain values to the
core, messages out. Parameters (boom_slope.control.params.SPECS) are validated on every change; a
change that is out of range or would make the loop unstable on the plant in the design file is
refused with the reason. Load a design with `--ros-args --params-file FILE.yaml` (from
`boom-slope design MODEL -o FILE.yaml`).
"""
from __future__ import annotations

import math
import sys

from boom_slope_msgs.msg import ActuatorCommand, BoomRoll, ControllerStatus
from boom_slope_msgs.srv import SetMode
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from boom_slope.config import ConfigError
from boom_slope.control.external import ExternalCommands
from boom_slope.control.params import (
    SPEC_NAMES,
    SPECS,
    damping_from_values,
    fallback_from_values,
    feedforward_from_values,
    filter_from_values,
    settings_from_values,
    validate_values,
)
from boom_slope.control.runtime import SlopeController
from boom_slope.core.types import (
    COMMAND_HOLD,
    GUARD_NONE,
    MODE_AUTO,
    MODE_HOLD,
    MODE_MANUAL,
    MODE_NAMES,
    MODE_OFF,
    MODES_BY_NAME,
    RollEstimate,
)
from boom_slope.nodes.runtime import (
    ERROR,
    OK,
    RELIABLE_QOS,
    SENSOR_QOS,
    WARN,
    Diagnostics,
    ValidatedParameters,
    now_seconds,
    run,
    seconds_to_stamp,
    stamp_to_seconds,
    take_pending,
)
from boom_slope.params import ParameterError
from boom_slope.topics import (
    ACTUATOR_COMMAND,
    ACTUATOR_STATE,
    CONTROLLER_EXTERNAL_COMMAND,
    CONTROLLER_STATUS,
    DEFAULT_NAMESPACE,
    FRAME_BOOM,
    NODE_SLOPE_CONTROLLER,
    ROLL_ESTIMATE,
    SET_MODE_SERVICE,
)

# outside commands kept queued for the relay: EXTERNAL_COMMAND_HORIZON (2 s) of a 50 Hz sender
EXTERNAL_QUEUE_DEPTH = 100


def _complete(values) -> dict:
    """The default design for the preset, when asked for (design.from_preset) and none is given."""
    if not values["design.from_preset"] or filter_from_values(values) is not None:
        return {}
    if not values.get("preset"):
        raise ConfigError("parameter 'design.from_preset' is true but no 'preset' is given to design for")
    from boom_slope.sim.scenario import ScenarioError
    from boom_slope.tuning.default_design import default_design_values

    try:
        return {k: v for k, v in default_design_values(values["preset"], values["design.scenario"]).items()
                if k in SPEC_NAMES}
    except (ConfigError, ScenarioError, ParameterError, ValueError) as exc:
        raise ConfigError(f"parameter 'design.from_preset': preset '{values['preset']}', scenario "
                          f"'{values['design.scenario']}': {exc}") from exc


def _validate(values) -> str | None:
    reason = validate_values(values)
    if reason is None and values["mode_on_start"] in ("AUTO", "MANUAL") and filter_from_values(values) is None:
        reason = f"mode_on_start {values['mode_on_start']} needs a controller design (design.increment_sos)"
    return reason


def estimate_from_msg(msg: BoomRoll) -> RollEstimate:
    """What the controller reads of a BoomRoll: roll to ground and its validity, the frame's roll and
    rate (NaN without a frame IMU) and the tips' heights over the ground line (NaN when unknown).
    Only what the message's `sources` vouch for: an estimator from before the sensing contract leaves
    those fields at the message's default 0.0, which is not a measurement."""
    known = msg.sources != 0
    frame = bool(msg.sources & BoomRoll.SOURCE_FRAME_IMU)
    nan = math.nan
    return RollEstimate(stamp=stamp_to_seconds(msg.header.stamp), roll_to_ground=float(msg.roll_to_ground),
                        valid=bool(msg.valid),
                        frame_roll=float(msg.frame_roll) if frame else nan,
                        frame_roll_rate=float(msg.frame_roll_rate) if frame else nan,
                        boom_roll_rate=float(msg.boom_roll_rate) if msg.sources & BoomRoll.SOURCE_BOOM_IMU else nan,
                        tip_height_left=float(msg.tip_height_left) if known else nan,
                        tip_height_right=float(msg.tip_height_right) if known else nan)


def _newest_range(msg: BoomRoll) -> float:
    """Stamp of the newest range sample behind an estimate (its header.stamp is the newest sample of
    any source, the ages are the ranges' at that stamp); -inf without one."""
    ages = [a for a in (msg.age_left, msg.age_right) if math.isfinite(a)]
    return stamp_to_seconds(msg.header.stamp) - min(ages) if ages else -math.inf


class SlopeControllerNode(Node):
    def __init__(self):
        super().__init__(NODE_SLOPE_CONTROLLER, namespace=DEFAULT_NAMESPACE)
        self.params = ValidatedParameters(self, SPECS, validate=_validate, apply=self._apply, complete=_complete)
        values = self.params.values()
        if values["design.from_preset"] and values["design.name"]:
            self.get_logger().info(f"design '{values['design.name']}' ({values['design.kind']}) for preset "
                                   f"{self.get_parameter('preset').value} (design.from_preset)")
        self._design_key = (list(values["design.increment_sos"]), values["design.name"])
        self._feedforward_key = list(values["design.feedforward_sos"])
        self._damping = damping_from_values(values)
        self._fallback_key = list(values["design.fallback_sos"])
        self.core = SlopeController(filter_from_values(values), settings_from_values(values),
                                    mode=MODES_BY_NAME[values["mode_on_start"]],
                                    feedforward=feedforward_from_values(values), damping=self._damping,
                                    fallback=fallback_from_values(values))
        self._estimate: RollEstimate | None = None
        self._estimate_stamp = None           # the message's own stamp, echoed on the command
        self._newest_range = -math.inf        # stamp of the newest range sample an estimate brought
        self._actuator: float | None = None
        self._last_status = None
        self._saturations = 0
        self._steps = 0
        self._tip_guard_steps = 0
        self._fallback_steps = 0
        self._on_fallback = False
        self._cmd_pub = self.create_publisher(ActuatorCommand, ACTUATOR_COMMAND, RELIABLE_QOS)
        self._status_pub = self.create_publisher(ControllerStatus, CONTROLLER_STATUS, RELIABLE_QOS)
        self._estimate_sub = self.create_subscription(BoomRoll, ROLL_ESTIMATE, self._on_estimate, SENSOR_QOS)
        self.create_subscription(JointState, ACTUATOR_STATE, self._on_state, SENSOR_QOS)  # the node keeps it
        self.create_service(SetMode, SET_MODE_SERVICE, self._on_set_mode)
        self._external = ExternalCommands()
        self._external_relayed = 0
        # an outside run sends its commands ahead (commissioning: 1 s at 50 Hz), so a stall of this
        # node's executor finds them queued: keep the 2 s the relay takes (KEEP_LAST 10 kept only the
        # newest 0.2 s, all in the future, and the ticks of the stall held)
        external_qos = QoSProfile(depth=EXTERNAL_QUEUE_DEPTH, history=RELIABLE_QOS.history,
                                  reliability=RELIABLE_QOS.reliability, durability=RELIABLE_QOS.durability)
        self.create_subscription(ActuatorCommand, CONTROLLER_EXTERNAL_COMMAND, self._on_external, external_qos)
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._timer = self.create_timer(1.0 / float(values["loop_rate"]), self._step)
        self.diagnostics = Diagnostics(self, hardware_id="slope_controller")
        self.diagnostics.add("controller", self._diagnose)

    # -- inputs -------------------------------------------------------------------------------
    def _on_estimate(self, msg: BoomRoll) -> None:
        self._estimate = estimate_from_msg(msg)
        self._estimate_stamp = msg.header.stamp
        # the early command is for what a new range brings (as in the in-process loop): an estimate
        # published on an IMU sample (100-200 Hz) waits for the tick, or the actuator driver would get
        # a command per IMU sample racing its own tick
        newest_range = _newest_range(msg)
        fresh_range = newest_range > self._newest_range + 1e-6
        if fresh_range:
            self._newest_range = newest_range
        if self.params["command_on_estimate"] and fresh_range:
            command = self.core.preview(now_seconds(self), self._estimate, self._actuator)
            if command is not None:
                self._publish_command(command)

    def _on_state(self, msg: JointState) -> None:
        if len(msg.position) and math.isfinite(msg.position[0]):
            self._actuator = float(msg.position[0])

    def _on_external(self, msg: ActuatorCommand) -> None:
        self._external.add(now_seconds(self), stamp_to_seconds(msg.header.stamp), int(msg.mode), float(msg.position),
                           float(msg.velocity), float(msg.max_velocity))

    def _apply(self, values) -> None:
        self.core.update_settings(settings_from_values(values))
        design = (list(values["design.increment_sos"]), values["design.name"])
        design_changed = design != self._design_key
        if design_changed:
            self._design_key = design
            self.core.update_design(filter_from_values(values))
        if design_changed or list(values["design.fallback_sos"]) != self._fallback_key:
            self._fallback_key = list(values["design.fallback_sos"])
            self.core.update_fallback(fallback_from_values(values))
        if list(values["design.feedforward_sos"]) != self._feedforward_key:
            self._feedforward_key = list(values["design.feedforward_sos"])
            self.core.update_feedforward(feedforward_from_values(values))
        if damping_from_values(values) != self._damping:
            self._damping = damping_from_values(values)
            self.core.update_damping(self._damping)

    def _on_set_mode(self, request, response):
        ok, message = self.core.request_mode(int(request.mode))
        response.success = ok
        mode = self.core.requested_mode
        if ok and mode in (MODE_AUTO, MODE_MANUAL):
            reason = self.core.hold_reason(now_seconds(self), self._estimate, self._actuator)
            if reason:
                mode = MODE_HOLD
                message += f"; holding until it can run: {reason}"
        response.mode = mode if ok else self.core.mode
        response.message = message
        self.get_logger().info(f"set_mode {MODE_NAMES.get(int(request.mode), request.mode)}: {message}")
        return response

    # -- the loop -----------------------------------------------------------------------------
    def _step(self) -> None:
        # On the simulated clock, an estimate that arrived before the clock that fired this tick counts
        # for it (rclpy serves a ready timer before a ready subscription, so it would otherwise wait for
        # the next tick or not, as the machine's load decides: the lockstepped graph's result would
        # depend on it). On the wall clock a few microseconds either side of a tick are as good.
        if self._sim_time:
            take_pending(self._estimate_sub, self._on_estimate)
        t = now_seconds(self)
        command = self.core.step(t, self._estimate, self._actuator)
        status = self.core.status
        self._steps += 1
        if status.saturated_position or status.saturated_velocity:
            self._saturations += 1
        on_fallback = self.core.on_fallback and status.mode in (MODE_AUTO, MODE_MANUAL)
        if on_fallback:
            self._fallback_steps += 1
        if on_fallback != self._on_fallback:
            self._on_fallback = on_fallback
            self.get_logger().warn(f"boom rate lost: running the feedback-only fallback '{status.design}'" if on_fallback
                                   else f"boom rate back: running '{status.design}' with the rate damping")
        relayed = self._external.at(t, self.core.settings)
        if relayed is not None and self.core.requested_mode == MODE_OFF:
            command = relayed
            self._external_relayed += 1
        self._publish_command(command)
        msg = ControllerStatus()
        msg.header.stamp = seconds_to_stamp(t)
        msg.header.frame_id = FRAME_BOOM
        msg.mode = status.mode
        msg.requested_mode = status.requested_mode
        msg.reason = status.reason
        msg.design = status.design
        for name in ("setpoint", "roll_to_ground", "error", "command_position", "command_velocity",
                     "actuator_position", "sensitivity", "loop_period", "estimate_age", "min_tip_height",
                     "tip_height_left", "tip_height_right", "tip_predicted_left", "tip_predicted_right"):
            setattr(msg, name, float(getattr(status, name)))
        msg.saturated_position = status.saturated_position
        msg.saturated_velocity = status.saturated_velocity
        msg.tip_guard = status.tip_guard
        msg.tip_guard_reason = status.tip_guard_reason
        if status.tip_guard != GUARD_NONE:
            self._tip_guard_steps += 1
        self._status_pub.publish(msg)
        self._last_status = status

    def _publish_command(self, command) -> None:
        cmd = ActuatorCommand()
        if self._estimate is not None and self._estimate_stamp is not None and command.stamp == self._estimate.stamp:
            cmd.header.stamp = self._estimate_stamp  # the estimate's own stamp: latency is measured from it
        else:
            cmd.header.stamp = seconds_to_stamp(command.stamp)
        cmd.header.frame_id = FRAME_BOOM
        cmd.mode = ActuatorCommand.MODE_HOLD if command.mode == COMMAND_HOLD else ActuatorCommand.MODE_POSITION
        cmd.position = float(command.position) if math.isfinite(command.position) else 0.0
        cmd.velocity = float(command.velocity)
        cmd.max_velocity = float(command.max_velocity)
        self._cmd_pub.publish(cmd)

    def _diagnose(self):
        s = self._last_status
        if s is None:
            return WARN, "not stepped yet", {}
        values = {"mode": MODE_NAMES[s.mode], "requested": MODE_NAMES[s.requested_mode], "design": s.design or "none",
                  "sensitivity": s.sensitivity, "estimate_age": f"{s.estimate_age:.3f}",
                  "loop_period": f"{s.loop_period:.4f}", "saturated_steps": self._saturations, "steps": self._steps,
                  "min_tip_height": f"{s.min_tip_height:.3f}", "tip_height_left": f"{s.tip_height_left:.3f}",
                  "tip_height_right": f"{s.tip_height_right:.3f}", "tip_guard_steps": self._tip_guard_steps,
                  "loop": self._loop_text(s), "fallback_steps": self._fallback_steps,
                  "external_commands_relayed": self._external_relayed}
        if s.tip_guard != GUARD_NONE:
            return WARN, f"tip protection: {s.tip_guard_reason}", values
        if s.reason:
            return WARN, f"{MODE_NAMES[s.requested_mode]} requested, holding: {s.reason}", values
        if s.mode == MODE_OFF:
            return OK, "off (passive suspension)", values
        if s.mode in (MODE_AUTO, MODE_MANUAL) and not s.design:
            return ERROR, "running without a design", values
        if self._on_fallback:
            return WARN, f"{MODE_NAMES[s.mode]} on the feedback-only fallback: no boom roll rate (boom IMU)", values
        return OK, MODE_NAMES[s.mode], values

    def _loop_text(self, s) -> str:
        """Which loop runs: the design with the rate damping, its fallback without a boom rate, or the design."""
        if self.core.fallback is None:
            return "design" + (" with rate damping" if self.core.damping is not None else "")
        return "fallback (no boom rate)" if self.core.on_fallback else "design with rate damping"

    def stop_safely(self) -> None:
        """Leave the actuator held: one HOLD command at the last known position."""
        cmd = ActuatorCommand()
        cmd.header.stamp = self.get_clock().now().to_msg()
        cmd.header.frame_id = FRAME_BOOM
        cmd.mode = ActuatorCommand.MODE_HOLD
        cmd.position = self._actuator if self._actuator is not None else 0.0
        cmd.max_velocity = float(self.core.settings.max_velocity)
        self._cmd_pub.publish(cmd)


def main(args: list[str] | None = None) -> int:
    return run(SlopeControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
