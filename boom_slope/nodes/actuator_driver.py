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
    PARAMS,
    ActuatorConfig,
    ActuatorDriverCore,
    DriverLimits,
    byte_time,
    diagnose_actuator,
    diagnose_device,
    validate,
)
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.session import ERROR as CORE_ERROR
from boom_slope.drivers.session import INFO, DeviceSession, serial_session
from boom_slope.drivers.session import WARN as CORE_WARN
from boom_slope.nodes.runtime import (
    RELIABLE_QOS,
    SENSOR_QOS,
    WARN,
    Diagnostics,
    ValidatedParameters,
    log_notices,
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
        self.session: DeviceSession | None = None
        self._device_values: tuple | None = None
        self._state_pub = None
        self._raw_pub = None
        self._entities: list = []  # timers and subscriptions of the configured state
        self._active = False
        self._last_rejection_logged = 0.0
        self._said = (None, None, False, None)  # fault, refusal, stall, warning last said on the console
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
        if self.driver is not None:
            self.driver.core.clear_stall()  # activating again is the operator's acknowledgement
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
        if self.session is not None:
            self.session.close()

    # -- device -------------------------------------------------------------------------------
    def _open_device(self, values: dict) -> None:
        t = now_seconds(self)
        self._device_values = tuple(values[k] for k in _DEVICE_PARAMS)
        sim = values["backend"] == "sim"
        host = JrkHost(None if values["device_number"] < 0 else values["device_number"], values["crc"],
                       response_timeout=values["response_timeout"])
        self.driver = ActuatorDriverCore(ActuatorConfig.from_params(values), host,
                                         byte_time=0.0 if sim else byte_time(values["baudrate"]),
                                         limits=DriverLimits.from_params(values, check_serial_timeout=not sim))
        if sim:
            self.session = DeviceSession(f"simulated controller on {SIM_ACTUATOR_RAW_IN}/{SIM_ACTUATOR_RAW_OUT}",
                                         on_open=self.driver.start)
            self._raw_pub = self.create_publisher(ByteFrame, SIM_ACTUATOR_RAW_IN, SENSOR_QOS)
            self._entities.append(self.create_subscription(ByteFrame, SIM_ACTUATOR_RAW_OUT, self._on_sim_bytes,
                                                           SENSOR_QOS))
            self.session.start(t)
        else:
            description = f"motor controller on '{values['device']}'" if values["device"] else "motor controller"
            self.session = serial_session(description, values, t, on_open=self.driver.start)
            if self.session.transport is None:
                self._log_notices()
                return
            self._entities.append(self.create_timer(1.0 / values["poll_rate"], self._poll_serial))
            self.session.start(t)
            self._log_notices()
        self._entities.append(self.create_timer(1.0 / values["rate"], self._cycle))

    def _close_device(self) -> None:
        if self.session is not None:
            self.session.close()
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
        self.session = None

    def _apply(self, values: dict) -> None:
        """An accepted parameter change: limits and calibration at once, a new device reopens."""
        if self.driver is None:
            return
        if tuple(values[k] for k in _DEVICE_PARAMS) != self._device_values:
            self._stop_device()
            self._close_device()
            self._open_device(values)
        else:
            sim = values["backend"] == "sim"
            self.driver.reconfigure(ActuatorConfig.from_params(values),
                                    DriverLimits.from_params(values, check_serial_timeout=not sim))
            if self.session is not None:
                self.session.set_delays(values["reconnect_min_delay"], values["reconnect_max_delay"])

    def _send(self, data: bytes) -> bool:
        if not data:
            return True
        if self._raw_pub is not None:
            msg = ByteFrame(data=data)
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = "actuator"
            self._raw_pub.publish(msg)
            return True
        if self.session is None:
            return False
        sent = self.session.write(data, now_seconds(self))
        if not sent and self.driver is not None and not self.session.connected:
            self.driver.device_lost()
        return sent

    def _stop_device(self) -> None:
        driver, session = self.driver, self.session
        if driver is None or session is None or not session.connected:
            return
        self._send(driver.stop_bytes(self.params["on_exit"]))
        session.flush()

    def _log_notices(self) -> None:
        if self.session is not None:
            log_notices(self, self.session.take_notices())

    def _poll_serial(self) -> None:
        session = self.session
        if session is None or self.driver is None:
            return
        t = now_seconds(self)
        data = session.poll(t)
        if data:
            self._publish(self.driver.receive(data, t))
        self._log_notices()

    def _on_sim_bytes(self, msg: ByteFrame) -> None:
        if self.driver is not None:
            t = stamp_to_seconds(msg.header.stamp) or now_seconds(self)
            self._publish(self.driver.receive(bytes(msg.data), t))

    def _cycle(self) -> None:
        driver, session = self.driver, self.session
        if driver is None or session is None or not session.connected:
            return
        t = now_seconds(self)
        if not self._active:
            driver.core.hold()
        fault, refusal, stalled, warning = self._said
        self._send(driver.cycle(t))
        self._said = (driver.fault, driver.refusal, driver.core.stop_reason == "stall", driver.warning)
        if driver.fault is not None and fault is None:
            session.say("fault", CORE_ERROR, f"motor controller: {driver.fault}; Stop motor sent", t)
        elif driver.fault is None and fault is not None:
            session.say("recovered", INFO, "motor controller answers correctly again (motor stays stopped "
                        "until the next command)", t)
        if driver.refusal is not None and refusal is None:
            session.say("refusal", CORE_ERROR, f"refusing to drive the motor: {driver.refusal} (or set "
                        "require_serial_timeout:=false)", t)
        if driver.warning is not None and warning is None:
            session.say("warning", CORE_WARN, f"DRIVING WITHOUT A SAFE SERIAL TIMEOUT: {driver.warning}; a killed "
                        "driver leaves the motor running", t)
        if driver.core.stop_reason == "stall" and not stalled:
            session.say("stall", CORE_ERROR, "actuator stall: the motor did not follow for stall_timeout "
                        f"{driver.config.stall_timeout:.2f} s; Stop motor sent, stopped until activated again", t)
        if driver.answered and driver.host.stats.consecutive_failures == 0:
            session.alive()
        if driver.host.stats.consecutive_timeouts >= self.params["lost_after_timeouts"] and self._raw_pub is None:
            reason = f"no answer to {driver.host.stats.consecutive_timeouts} reads in a row"
            if not driver.answered:
                reason += f" ({self._diagnose_device()[1]})"
            session.lost(t, reason)
            driver.device_lost()
        self._log_notices()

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
        driver, session = self.driver, self.session
        if driver is None or session is None:
            return WARN, "unconfigured (lifecycle): no device open", {}
        if self.params["backend"] == "sim":
            hint = (f"is the simulator (suspension_sim) running in this namespace? (answers on "
                    f"{SIM_ACTUATOR_RAW_OUT})")
        else:
            hint = (f"check the baud rate ({self.params['baudrate']}), the protocol (device_number "
                    f"{self.params['device_number']}, crc {self.params['crc']}) and the Jrk's serial mode (UART)")
        level, message, values = diagnose_device(driver, session.health(t), hint)
        values.update(session.values(), backend=self.params["backend"], device=self.params["device"])
        return level, message, values

    def _diagnose_actuator(self):
        if self.driver is None:
            return WARN, "unconfigured", {}
        return diagnose_actuator(self.driver, self._active, self.params["position_unit"])


def main(args: list[str] | None = None) -> int:
    return run(ActuatorDriverNode, args)


if __name__ == "__main__":
    sys.exit(main())
