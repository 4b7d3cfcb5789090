"""Byte protocols of the sensors and the actuator, over serial and simulated transports.

Pure cores (no rclpy; pyserial only inside `transport.SerialTransport.open`):

* `maxbotix`: the MaxSonar-style ultrasonic protocol (``R####\\r``, mm, 9600 8N1).
  Host: `MaxSonarParser` (incremental, resynchronising, counts every byte). Device:
  `MaxSonarDevice.frame(range_m)`, the exact bytes the sensor sends (the simulator's sensor model
  publishes them as boom_slope_msgs/ByteFrame on ``sim/ultrasonic/<side>/raw``).
* `ultrasonic`: `UltrasonicCore` (parser + stamps + speed of sound + diagnosis) and the node's
  `PARAMS`.
* `jrk`: the Jrk G2-style motor controller protocol (compact / Pololu protocol, optional CRC-7):
  command bytes, variables, error flags, settings offsets, `Framing`, `crc7`.
* `jrk_host`: `JrkHost`, the driver's side (commands, reads matched to answers, timeouts,
  resynchronisation, every answer checked).
* `jrk_device`: `JrkDevice`, the device's side (decodes the host's bytes, answers, holds the
  target, error flags, serial timeout, PID); the simulator feeds it ``sim/actuator/raw_in`` and
  publishes its answers on ``sim/actuator/raw_out``, and tells it the feedback counts from its
  motor model (`set_feedback`, `set_condition`).
* `servo_motor`: `ServoMotorModel`, a small motor + potentiometer for the emulators and tests.
* `actuator`: ActuatorCommand semantics (`ActuatorCore`: limits, hold, watchdog, velocity),
  `Calibration`, the poll cycle (`ActuatorDriverCore`) and the node's `PARAMS`.
* `transport`: `SerialTransport` (exclusive, non-blocking, errors a user can act on) and
  `DeviceLink` (connection state and reconnect back-off).

Emulators on a pseudo-terminal, for the tests and for trying the drivers without hardware:
``python -m boom_slope.drivers.maxsonar_emulator --link /tmp/sonar_left`` and
``python -m boom_slope.drivers.jrk_emulator --link /tmp/jrk`` (`pty_port.PtyPort` underneath:
stable link, unplug/replug, the host's baud rate checked).
"""
