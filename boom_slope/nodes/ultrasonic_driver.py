"""`ultrasonic_driver`: one ultrasonic range sensor -> sensor_msgs/Range (REP 117).

One node per height sensor (2 to 6): `sensor_id` (e.g. `centre`) names it `ultrasonic_<id>` with
topics `ultrasonic/<id>/range` and `sim/ultrasonic/<id>/raw`, frame `sonar_<id>`; without one,
`side:=left/right` does the same with the side's name (the lab presets' two sensors).
`lateral_position` is the sensor's y (REP 103), reported on /diagnostics.

A lifecycle node: configure opens the device (backend `serial`: a serial port; `sim`: the
simulator's ByteFrame topic `sim/ultrasonic/<id>/raw`), activate starts publishing
`ultrasonic/<id>/range`. A lost or silent device is reported on /diagnostics and reopened with
back-off; nothing is published that the sensor did not send. The bytes go through
`boom_slope.drivers.ultrasonic.UltrasonicCore` on both backends.
"""
from __future__ import annotations

import sys
from typing import Any

from boom_slope_msgs.msg import ByteFrame
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import Range

from boom_slope.drivers.session import ERROR as CORE_ERROR
from boom_slope.drivers.session import DeviceSession, serial_session
from boom_slope.drivers.ultrasonic import (
    PARAMS,
    UltrasonicConfig,
    UltrasonicCore,
    diagnose_sensor,
    sensor_id_problem,
    validate,
)
from boom_slope.nodes.runtime import (
    SENSOR_QOS,
    WARN,
    Diagnostics,
    ValidatedParameters,
    log_notices,
    now_seconds,
    run,
    seconds_to_stamp,
    side_from_args,
    stamp_to_seconds,
)
from boom_slope.params import ParameterError
from boom_slope.topics import (
    DEFAULT_NAMESPACE,
    NODE_ULTRASONIC,
    range_topic,
    sim_ultrasonic_raw_topic,
    sonar_frame,
)

_TRANSPORT_PARAMS = ("backend", "device", "baudrate", "poll_rate")


class UltrasonicDriverNode(LifecycleNode):
    def __init__(self, sensor: str):
        reason = sensor_id_problem(sensor)
        if reason:  # before it names the node (which rcl would refuse less clearly)
            raise ParameterError("sensor_id", reason)
        super().__init__(NODE_ULTRASONIC.get(sensor, f"ultrasonic_{sensor}" if sensor else "ultrasonic_driver"),
                         namespace=DEFAULT_NAMESPACE)
        self.params = ValidatedParameters(self, PARAMS, validate=validate, apply=self._apply)
        # the sensor's name in topics and frames: its id, else its side
        self.side = self.params["sensor_id"] or self.params["side"]
        self.core = UltrasonicCore(UltrasonicConfig.from_params(self.params.values()))
        self.session: DeviceSession | None = None
        self._configured_at = 0.0
        self._frame_id = sonar_frame(self.side)
        self._transport_values: tuple | None = None
        self._publisher = None
        self._subscription: Any = None   # the simulated sensor's frames (backend sim)
        self._timer: Any = None          # the serial poll or the sim watchdog
        self._active = False
        self.diagnostics = Diagnostics(self, hardware_id=f"ultrasonic_{self.side}")
        self.diagnostics.add("sensor", self._diagnose)
        if self.params["autostart"] and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    # -- lifecycle --------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        values = self.params.values()
        self.core = UltrasonicCore(UltrasonicConfig.from_params(values))
        self._frame_id = values["frame_id"] or sonar_frame(self.side)
        self._publisher = self.create_lifecycle_publisher(Range, range_topic(self.side), SENSOR_QOS)
        self._open_transport(values)
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return super().on_shutdown(state)

    def stop_safely(self) -> None:
        self._active = False
        self._close_transport()

    @property
    def link(self):
        return None if self.session is None else self.session.link

    # -- transports -------------------------------------------------------------------------
    def _open_transport(self, values: dict) -> None:
        t = now_seconds(self)
        self._configured_at = t
        self._transport_values = tuple(values[k] for k in _TRANSPORT_PARAMS)
        if values["backend"] == "sim":
            self.session = DeviceSession(f"simulated sensor on {sim_ultrasonic_raw_topic(self.side)}")
            self.session.start(t)
            self._subscription = self.create_subscription(
                ByteFrame, sim_ultrasonic_raw_topic(self.side), self._on_sim_bytes, SENSOR_QOS)
            self._timer = self.create_timer(0.1, self._watch_sim)
            return
        description = f"sensor on '{values['device']}'" if values["device"] else "sensor"
        self.session = serial_session(description, values, t, on_open=lambda _t: self.core.reopened())
        if self.session.transport is None:
            self._log_notices()
            return
        self._timer = self.create_timer(1.0 / values["poll_rate"], self._poll_serial)
        self._poll_serial()

    def _close_transport(self) -> None:
        if self.session is not None:
            self.session.close()

    def _log_notices(self) -> None:
        if self.session is not None:
            log_notices(self, self.session.take_notices())

    def _teardown(self) -> None:
        self._active = False
        self._close_transport()
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self._subscription is not None:
            self.destroy_subscription(self._subscription)
            self._subscription = None
        if self._publisher is not None:
            self.destroy_lifecycle_publisher(self._publisher)
            self._publisher = None
        self.session = None

    def _apply(self, values: dict) -> None:
        """An accepted parameter change: sensor settings apply at once, a new device reopens."""
        self.core.reconfigure(UltrasonicConfig.from_params(values))
        self._frame_id = values["frame_id"] or sonar_frame(self.side)
        if self.session is not None:
            self.session.set_delays(values["reconnect_min_delay"], values["reconnect_max_delay"])
        if self._publisher is not None and tuple(values[k] for k in _TRANSPORT_PARAMS) != self._transport_values:
            self._close_transport()
            for attr in ("_timer", "_subscription"):
                entity = getattr(self, attr)
                if entity is not None:
                    (self.destroy_timer if attr == "_timer" else self.destroy_subscription)(entity)
                    setattr(self, attr, None)
            self._open_transport(values)

    def _poll_serial(self) -> None:
        session = self.session
        if session is None or session.transport is None:
            return
        t = now_seconds(self)
        data = session.poll(t)
        if data:
            samples = self.core.feed(data, t - len(data) * self.core.config.byte_time)
            if samples:
                session.alive()
            self._publish(samples)
        if session.connected and self.core.check_silence(t, session.link.since):
            session.lost(t, f"no valid frame for {self.core.config.frame_timeout:.2f} s "
                         f"({self.core.status_hint()})")
        self._log_notices()

    def _on_sim_bytes(self, msg) -> None:
        t0 = stamp_to_seconds(msg.header.stamp) or now_seconds(self)
        self._publish(self.core.feed(bytes(msg.data), t0))

    def _watch_sim(self) -> None:
        if self.session is not None:
            t = now_seconds(self)
            if self.core.check_silence(t, self._configured_at):
                self.session.say("silent", CORE_ERROR, f"no valid frame on {sim_ultrasonic_raw_topic(self.side)} for "
                                 f"{self.core.config.frame_timeout:.2f} s: is the simulator (suspension_sim) "
                                 f"running in this namespace?", t)
            self._log_notices()

    def _publish(self, samples) -> None:
        if not samples or not self._active or self._publisher is None:
            return
        cfg = self.core.config
        for sample in samples:
            msg = Range()
            msg.header.stamp = seconds_to_stamp(sample.stamp)
            msg.header.frame_id = self._frame_id
            msg.radiation_type = Range.ULTRASOUND
            msg.field_of_view = cfg.field_of_view
            msg.min_range = cfg.min_range
            msg.max_range = cfg.max_range
            msg.range = sample.range
            self._publisher.publish(msg)

    # -- diagnostics ------------------------------------------------------------------------
    def _diagnose(self):
        if self.session is None:
            return WARN, "unconfigured (lifecycle): no device open", self.core.counters()
        level, message, values = diagnose_sensor(self.core, self.session, now_seconds(self), self._active,
                                                 sim_ultrasonic_raw_topic(self.side)
                                                 if self.params["backend"] == "sim" else None)
        values.update(backend=self.params["backend"], device=self.params["device"], sensor=self.side,
                      lateral_position=self.params["lateral_position"])
        return level, message, values


def main(args: list[str] | None = None) -> int:
    args = sys.argv if args is None else args
    return run(lambda: UltrasonicDriverNode(side_from_args(args, key="sensor_id", default="")
                                            or side_from_args(args)), args)


if __name__ == "__main__":
    sys.exit(main())
