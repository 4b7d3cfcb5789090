"""`actuator_driver`: actuator/command -> a Jrk G2-style motor controller; actuator/state back.

A lifecycle node: configure opens the device (backend `serial`: a serial port; `sim`: bytes to
the simulator on `sim/actuator/raw_in`, its answers on `sim/actuator/raw_out`), activate accepts
commands and publishes `actuator/state` (sensor_msgs/JointState, one joint) at `rate`. The
command semantics, limits, watchdog and poll cycle are `boom_slope.drivers.actuator`'s; this node
moves bytes and messages. On exit `stop_safely()` tells the device to stop (`on_exit`) while the
ROS context is still up, so the simulated device hears it too.
"""
from __future__ import annotations

import sys

from boom_slope_msgs.msg import ActuatorCommand, ByteFrame
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from boom_slope.drivers.actuator import (
    MODE_HOLD,
    PARAMS,
    ActuatorConfig,
    ActuatorDriverCore,
    byte_time,
    validate,
)
from boom_slope.drivers.jrk import JrkHost, error_names
from boom_slope.drivers.transport import DeviceLink, SerialTransport, TransportError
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
)
from boom_slope.topics import (
    ACTUATOR_COMMAND,
    ACTUATOR_STATE,
    DEFAULT_NAMESPACE,
    NODE_ACTUATOR_DRIVER,
    SIM_ACTUATOR_RAW_IN,
    SIM_ACTUATOR_RAW_OUT,
)

_DEVICE_PARAMS = ("backend", "device", "baudrate", "device_number", "crc", "rate", "poll_rate",
                  "response_timeout")


class ActuatorDriverNode(LifecycleNode):
    def __init__(self):
        super().__init__(NODE_ACTUATOR_DRIVER, namespace=DEFAULT_NAMESPACE)
        self.params = ValidatedParameters(self, PARAMS, validate=validate, apply=self._apply)
        self.driver: ActuatorDriverCore | None = None
        self.link: DeviceLink | None = None
        self.transport: SerialTransport | None = None
        self._device_values: tuple | None = None
        self._state_pub = None
        self._raw_pub = None
        self._entities: list = []  # timers and subscriptions of the configured state
        self._active = False
        self._last_rejection_logged = 0.0
        self.diagnostics = Diagnostics(self, hardware_id="actuator_driver")
        self.diagnostics.add("device", self._diagnose_device)
        self.diagnostics.add("actuator", self._diagnose_actuator)
        if self.params["autostart"] and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    # -- lifecycle --------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state_pub = self.create_lifecycle_publisher(JointState, ACTUATOR_STATE, RELIABLE_QOS)
        self._entities.append(self.create_subscription(ActuatorCommand, ACTUATOR_COMMAND, self._on_command,
                                                       RELIABLE_QOS))
        self._open_device(self.params.values())
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        if self.driver is not None:
            self.driver.core.hold()  # inactive: keep the actuator where it is
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_device()
        self._teardown()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_device()
        self._teardown()
        return super().on_shutdown(state)

    def stop_safely(self) -> None:
        """Called by runtime.run() while the context is still up: tell the device to stop."""
        self._active = False
        self._stop_device()
        if self.transport is not None:
            self.transport.close()

    # -- device -------------------------------------------------------------------------------
    def _open_device(self, values: dict) -> None:
        t = now_seconds(self)
        self._device_values = tuple(values[k] for k in _DEVICE_PARAMS)
        sim = values["backend"] == "sim"
        host = JrkHost(None if values["device_number"] < 0 else values["device_number"], values["crc"],
                       response_timeout=values["response_timeout"])
        self.driver = ActuatorDriverCore(ActuatorConfig.from_params(values), host,
                                         byte_time=0.0 if sim else byte_time(values["baudrate"]))
        if sim:
            self.link = DeviceLink(f"simulated controller on {SIM_ACTUATOR_RAW_IN}/{SIM_ACTUATOR_RAW_OUT}")
            self.link.opened(t)
            self._raw_pub = self.create_publisher(ByteFrame, SIM_ACTUATOR_RAW_IN, SENSOR_QOS)
            self._entities.append(self.create_subscription(ByteFrame, SIM_ACTUATOR_RAW_OUT, self._on_sim_bytes,
                                                           SENSOR_QOS))
        else:
            self.link = DeviceLink(f"serial '{values['device']}'" if values["device"] else "serial",
                                   values["reconnect_min_delay"], values["reconnect_max_delay"])
            try:
                self.transport = SerialTransport(values["device"], values["baudrate"])
            except TransportError as exc:
                self.transport = None
                self.link.failed(t, str(exc))
                self.get_logger().warning(f"{exc}; the driver stays up and publishes nothing")
            else:
                self._entities.append(self.create_timer(1.0 / values["poll_rate"], self._poll_serial))
                self._connect(t)
        self._entities.append(self.create_timer(1.0 / values["rate"], self._cycle))

    def _close_device(self) -> None:
        if self.transport is not None:
            self.transport.close()
        self.transport = None
        for entity in self._entities[1:]:  # keep the command subscription
            if hasattr(entity, "timer_period_ns"):
                self.destroy_timer(entity)
            else:
                self.destroy_subscription(entity)
        del self._entities[1:]
        if self._raw_pub is not None:
            self.destroy_publisher(self._raw_pub)
            self._raw_pub = None

    def _teardown(self) -> None:
        self._active = False
        self._close_device()
        for entity in self._entities:
            self.destroy_subscription(entity)
        self._entities.clear()
        if self._state_pub is not None:
            self.destroy_lifecycle_publisher(self._state_pub)
            self._state_pub = None
        self.link = None

    def _apply(self, values: dict) -> None:
        """An accepted parameter change: limits and calibration at once, a new device reopens."""
        if self.driver is None:
            return
        if tuple(values[k] for k in _DEVICE_PARAMS) != self._device_values:
            self._stop_device()
            self._close_device()
            self._open_device(values)
        else:
            self.driver.reconfigure(ActuatorConfig.from_params(values))
            if self.link is not None:
                self.link.min_delay = values["reconnect_min_delay"]
                self.link.max_delay = values["reconnect_max_delay"]

    def _send(self, data: bytes) -> bool:
        if not data:
            return True
        if self._raw_pub is not None:
            msg = ByteFrame(data=data)
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = "actuator"
            self._raw_pub.publish(msg)
            return True
        if self.transport is None or self.link is None or not self.link.connected:
            return False
        try:
            self.transport.write(data)
        except TransportError as exc:
            self._lost(now_seconds(self), str(exc))
            return False
        return True

    def _stop_device(self) -> None:
        driver = self.driver
        if driver is None or self.link is None or not self.link.connected:
            return
        self._send(driver.stop_bytes(self.params["on_exit"]))
        if self.transport is not None:
            self.transport.flush()

    def _connect(self, t: float) -> None:
        try:
            self.transport.open()
        except TransportError as exc:
            self.link.failed(t, str(exc))
            # on the console too (launch shows it), not only on /diagnostics; at most every 30 s
            self.get_logger().error(f"{exc}; retrying, the actuator stays unpowered until it opens",
                                    throttle_duration_sec=30.0)
            return
        self.link.opened(t)
        self.driver.host.reset()
        self.get_logger().info(f"opened {self.transport.path} at {self.transport.baudrate} baud")

    def _lost(self, t: float, reason: str) -> None:
        if self.transport is not None:
            self.transport.close()
        if self.link is not None and self.link.connected:
            self.link.lost(t, reason)
            self.get_logger().warning(f"motor controller lost: {reason}")
        if self.driver is not None:
            self.driver.device_lost()

    def _poll_serial(self) -> None:
        link, transport = self.link, self.transport
        if link is None or transport is None:
            return
        t = now_seconds(self)
        if not link.connected:
            if link.due(t):
                self._connect(t)
            return
        try:
            data = transport.read()
        except TransportError as exc:
            self._lost(t, str(exc))
            return
        if data:
            self._publish(self.driver.receive(data, t))

    def _on_sim_bytes(self, msg: ByteFrame) -> None:
        if self.driver is not None:
            t = stamp_to_seconds(msg.header.stamp) or now_seconds(self)
            self._publish(self.driver.receive(bytes(msg.data), t))

    def _cycle(self) -> None:
        driver, link = self.driver, self.link
        if driver is None or link is None or not link.connected:
            return
        t = now_seconds(self)
        if not self._active:
            driver.core.hold()
        self._send(driver.cycle(t))
        if driver.host.stats.consecutive_timeouts >= self.params["lost_after_timeouts"] and self.transport:
            self._lost(t, f"no answer to {driver.host.stats.consecutive_timeouts} reads in a row")

    # -- messages -----------------------------------------------------------------------------
    def _on_command(self, msg: ActuatorCommand) -> None:
        if self.driver is None:
            return
        t = now_seconds(self)
        if not self._active:
            return  # inactive: commands are not ours to follow
        reason = self.driver.core.command(msg.mode, msg.position, msg.velocity, msg.max_velocity, t)
        if reason is not None and t - self._last_rejection_logged > 1.0:
            self._last_rejection_logged = t
            self.get_logger().warning(f"refused actuator command: {reason}")

    def _publish(self, states) -> None:
        if not states or not self._active or self._state_pub is None:
            return
        for state in states:
            msg = JointState()
            msg.header.stamp = seconds_to_stamp(state.stamp)
            msg.name = [self.params["joint_name"]]
            msg.position = [state.position]
            msg.velocity = [state.velocity]
            self._state_pub.publish(msg)

    # -- diagnostics --------------------------------------------------------------------------
    def _diagnose_device(self):
        t = now_seconds(self)
        driver, link = self.driver, self.link
        if driver is None or link is None:
            return WARN, "unconfigured (lifecycle): no device open", {}
        stats = driver.host.stats
        values = dict(stats.as_dict(), backend=self.params["backend"], device=self.params["device"],
                      connects=link.connects, losses=link.losses,
                      vin_mv=driver.vin_mv, current_ma=driver.current_ma,
                      errors_halting=",".join(driver.errors()) or "none",
                      errors_occurred=",".join(error_names(driver.error_flags_occurred)) or "none")
        if not link.connected:
            return ERROR, link.describe(t), values
        if driver.last_state is None:
            if stats.responses == 0 and stats.requests > 0:
                if self.params["backend"] == "sim":
                    hint = (f"no answer to {stats.requests} reads on {SIM_ACTUATOR_RAW_OUT}: is the simulator "
                            f"(suspension_sim) running in this namespace?")
                else:
                    hint = (f"no answer to {stats.requests} reads: check the baud rate "
                            f"({self.params['baudrate']}), the protocol (device_number "
                            f"{self.params['device_number']}, crc {self.params['crc']}) and the Jrk's serial "
                            f"mode (UART)")
                return ERROR, hint, values
            return WARN, "waiting for the first feedback", values
        if driver.feedback_disconnected:
            return ERROR, "device reports feedback disconnect: position unknown, not published", values
        errors = [e for e in driver.errors() if e != "awaiting_command"]
        if errors:
            return ERROR, f"device stops the motor: {', '.join(errors)}", values
        if stats.rejected or stats.timeouts:
            return WARN if stats.consecutive_timeouts else OK, (
                f"connected; {stats.timeouts} lost and {stats.rejected} refused answers so far"), values
        return OK, link.describe(t), values

    def _diagnose_actuator(self):
        driver = self.driver
        if driver is None:
            return WARN, "unconfigured", {}
        core = driver.core
        values = {
            "mode": "hold" if core.mode == MODE_HOLD else "position",
            "position": "unknown" if core.position is None else f"{core.position:.4f}",
            "velocity": f"{core.velocity:.4f}",
            "setpoint": "none" if core.setpoint is None else f"{core.setpoint:.4f}",
            "device_target_counts": driver.device_target,
            "commands_accepted": core.stats.accepted, "commands_rejected": core.stats.rejected,
            "last_rejection": core.stats.last_rejection or "none",
            "watchdog_trips": core.stats.watchdog_trips,
            "saturated_position": core.saturated_position, "saturated_velocity": core.saturated_velocity,
            "unit": self.params["position_unit"],
        }
        if not self._active:
            return WARN, "inactive (lifecycle): holding, commands ignored", values
        if core.holding_by_watchdog:
            age = core.command_age or 0.0
            at = "an unknown position" if core.setpoint is None else f"{core.setpoint:.4f}"
            return WARN, (f"watchdog: no valid command for {age:.2f} s > command_timeout "
                          f"{core.config.command_timeout:.2f} s: holding at {at}"), values
        if core.position is None:
            return WARN, "no feedback yet: nothing commanded", values
        if core.stats.accepted == 0:
            at = "the present position" if core.setpoint is None else f"{core.setpoint:.4f}"
            return OK, f"no command yet: holding at {at}", values
        if core.stats.rejected and core.stats.last_rejection:
            return OK, f"{values['mode']}; last refused command: {core.stats.last_rejection}", values
        return OK, values["mode"], values


def main(args: list[str] | None = None) -> int:
    return run(ActuatorDriverNode, args)


if __name__ == "__main__":
    sys.exit(main())
