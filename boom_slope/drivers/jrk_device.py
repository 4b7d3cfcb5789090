"""The device side of the Jrk G2 serial protocol (boom_slope.drivers.jrk), for the emulators and the
simulator: `JrkDevice` decodes the host's bytes, holds the target (counts), answers reads, keeps the
error flags (serial errors latch, as on the Jrk), runs the serial timeout and a PID to a duty cycle;
whatever physics drives it reports the feedback counts (`set_feedback`) and conditions such as lost
power (`set_condition`).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from boom_slope.drivers.jrk import (
    COUNTS_MAX,
    DEFAULT_DEVICE_NUMBER,
    DUTY_MAX,
    ERROR_MASK,
    MAX_SEGMENT,
    OPTIONS1_SERIAL_ENABLE_CRC,
    POLOLU_START,
    SERIAL_TIMEOUT_UNIT,
    SETTINGS_SIZE,
    VARIABLES,
    VARIABLES_SIZE,
    Cmd,
    JrkError,
    Setting,
    Var,
    check_counts,
    crc7,
    scale_feedback,
)


@dataclass
class JrkSettings:
    """What the emulated device's behaviour depends on, set from Python (the simulator, the tests).
    The 128-byte settings space behind "get/set RAM settings" is plain storage, not wired to these."""

    feedback_minimum: int = 0  # raw feedback that scales to 0
    feedback_maximum: int = COUNTS_MAX  # raw feedback that scales to 4095
    feedback_error_minimum: int = 0  # raw feedback below this: feedback disconnect
    feedback_error_maximum: int = COUNTS_MAX
    proportional: tuple[int, int] = (6, 0)  # multiplier, exponent: coefficient m / 2**e
    integral: tuple[int, int] = (0, 0)
    derivative: tuple[int, int] = (0, 0)
    pid_period: float = 0.010  # s
    integral_limit: int = 1000
    max_duty_cycle: int = DUTY_MAX
    serial_timeout: float = 0.0  # s; 0 disables the serial timeout error
    # errors that stop the motor when they occur (the EEPROM's "error enable"); only the serial
    # timeout is optional here, the others always stop it
    error_enable: int = ERROR_MASK
    error_latch: int = 0

    def eeprom(self, device_number: int, crc: bool) -> bytes:
        """The EEPROM settings block as "Get EEPROM settings" reads it (only what the driver reads
        back is filled in; everything else reads 0)."""
        table = bytearray(SETTINGS_SIZE)
        table[Setting.OPTIONS_BYTE1] = int(crc) << OPTIONS1_SERIAL_ENABLE_CRC
        for offset, value in ((Setting.FEEDBACK_ERROR_MINIMUM, self.feedback_error_minimum),
                              (Setting.FEEDBACK_ERROR_MAXIMUM, self.feedback_error_maximum),
                              (Setting.FEEDBACK_MINIMUM, self.feedback_minimum),
                              (Setting.FEEDBACK_MAXIMUM, self.feedback_maximum),
                              (Setting.SERIAL_TIMEOUT, round(self.serial_timeout / SERIAL_TIMEOUT_UNIT)),
                              (Setting.SERIAL_DEVICE_NUMBER, device_number),
                              (Setting.ERROR_ENABLE, self.error_enable),
                              (Setting.ERROR_LATCH, self.error_latch)):
            struct.pack_into("<H", table, offset, value)
        return bytes(table)

    def coefficient(self, which: tuple[int, int]) -> float:
        multiplier, exponent = which
        return multiplier / float(1 << exponent)


# Command byte -> number of data bytes that follow (compact protocol), for the device's decoder.
def _data_length(command: int) -> int | None:
    if command & 0xE0 == Cmd.SET_TARGET:
        return 1
    if Cmd.GET_VARIABLE_8 < command < Cmd.GET_VARIABLE_16 or Cmd.GET_VARIABLE_16 < command < 0xC0:
        return 0
    lengths: dict[int, int] = {
        Cmd.SET_TARGET_LOW_RES_REV: 1, Cmd.SET_TARGET_LOW_RES_FWD: 1,
        Cmd.FORCE_DUTY_CYCLE_TARGET: 2, Cmd.FORCE_DUTY_CYCLE: 2, Cmd.MOTOR_OFF: 0,
        Cmd.GET_EEPROM_SETTINGS: 2, Cmd.GET_VARIABLES: 2, Cmd.GET_RAM_SETTINGS: 2,
        Cmd.GET_CURRENT_CHOPPING_COUNT: 0,
    }
    return lengths.get(command)


@dataclass
class DeviceStats:
    commands: int = 0
    ignored_other_device: int = 0
    protocol_errors: int = 0
    crc_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class JrkDevice:
    """The motor controller as seen from its serial line, for emulators and the simulator.

    `receive(data, t)` decodes the host's bytes (compact and Pololu protocol, optional CRC) and
    returns the answer bytes; `update(t)` runs the serial timeout and the PID (duty cycle). The
    physics reports `set_feedback(raw_counts)` and `set_condition(JrkError.NO_POWER, True)` etc.
    The motor may run only while `error_flags_halting == 0` (`motor_enabled`); `duty_cycle` (what
    `update` returns) is then -600..600, positive driving the feedback up, so a motor model applies
    duty_cycle / 600 of the supply voltage (0 when halted: the Jrk brakes)."""

    def __init__(self, device_number: int = DEFAULT_DEVICE_NUMBER, crc: bool = False,
                 settings: JrkSettings | None = None, feedback: int = 2048, vin_mv: int = 12000):
        if not 0 <= device_number <= 127:
            raise ValueError(f"Jrk device number must be 0..127, got {device_number!r}")
        self.device_number = device_number
        self.crc = crc
        self.settings = settings or JrkSettings()
        self.ram = bytearray(128)  # settings storage for get/set RAM settings
        self.stats = DeviceStats()
        self.target = 2048
        self.feedback = check_counts("feedback", feedback)
        self.vin_mv = vin_mv
        self.current_ma = 0
        self.integral = 0
        self.duty_cycle_target = 0
        self.duty_cycle = 0
        self.force_mode = 0  # 0 none, 1 duty cycle target forced, 2 duty cycle forced
        self._forced_duty = 0
        self.pid_period_count = 0
        self._awaiting = True  # "awaiting command": from power-up or motor off until a target is set
        self._latched = 0  # latched serial errors, cleared by reading error flags halting (0xB3)
        self._conditions = 0  # active (non-latched) conditions reported by the physics
        self.error_flags_occurred = 1 << JrkError.AWAITING_COMMAND
        self._packet = bytearray()  # bytes of the packet being received, as sent (for the CRC)
        self._phase = self._IDLE
        self._command = 0  # compact command byte of the packet being received
        self._need = 0  # data bytes the command takes
        self._data: list[int] = []
        self._for_me = True
        self._last_valid_command = 0.0
        self._last_pid: float | None = None  # time of the last PID step
        self._last_error: int | None = None  # the PID's error at it (counts)
        self.time = 0.0

    # -- physics side ---------------------------------------------------------------------
    def set_feedback(self, raw_counts: int) -> None:
        self.feedback = max(0, min(COUNTS_MAX, int(raw_counts)))

    def set_condition(self, error: JrkError, active: bool) -> None:
        """A condition the physics sees (no power, motor driver fault, overcurrent, feedback
        disconnect): it stops the motor while active."""
        if active:
            self._conditions |= 1 << error
            self.error_flags_occurred |= 1 << error
        else:
            self._conditions &= ~(1 << error)

    @property
    def scaled_feedback(self) -> int:
        s = self.settings
        return scale_feedback(self.feedback, s.feedback_minimum, s.feedback_maximum)

    @property
    def error_flags_halting(self) -> int:
        flags = self._latched | self._conditions | (self._awaiting << JrkError.AWAITING_COMMAND)
        s = self.settings
        if not s.feedback_error_minimum <= self.feedback <= s.feedback_error_maximum:
            flags |= 1 << JrkError.FEEDBACK_DISCONNECT
        return flags

    @property
    def motor_enabled(self) -> bool:
        return self.error_flags_halting == 0

    def _raise(self, error: JrkError) -> None:
        self._latched |= 1 << error
        self.error_flags_occurred |= 1 << error

    def update(self, t: float) -> int:
        """Advance to time `t`: serial timeout, then the PID at its period. Returns the duty cycle."""
        self.time = t
        s = self.settings
        if (s.serial_timeout > 0 and t - self._last_valid_command > s.serial_timeout
                and s.error_enable & (1 << JrkError.SERIAL_TIMEOUT)):
            self._raise(JrkError.SERIAL_TIMEOUT)
        period = s.pid_period
        last = self._last_pid
        if last is None or t - last > 100 * period:
            last = self._last_pid = t - period  # first call, or a jump in time: no long catch-up
        while t - last >= period:
            last = self._last_pid = last + period
            self._pid_step()
        return self.duty_cycle

    def _pid_step(self) -> None:
        # scaled_feedback, coefficient() and motor_enabled written out: this runs every PID period
        s = self.settings
        self.pid_period_count = (self.pid_period_count + 1) & 0xFFFF
        feedback = self.feedback
        span = s.feedback_maximum - s.feedback_minimum
        if span == 0:
            scaled = 0
        else:
            scaled = round((feedback - s.feedback_minimum) * COUNTS_MAX / span)
            scaled = 0 if scaled < 0 else COUNTS_MAX if scaled > COUNTS_MAX else scaled
        error = scaled - self.target
        force_mode = self.force_mode
        if force_mode == 0:
            limit = s.integral_limit
            self.integral = integral = max(-limit, min(limit, self.integral + error))
            derivative = 0 if self._last_error is None else error - self._last_error
            (pm, pe), (im, ie), (dm, de) = s.proportional, s.integral, s.derivative
            pid = (pm / float(1 << pe) * error + im / float(1 << ie) * integral + dm / float(1 << de) * derivative)
            # Positive duty drives the feedback up, so a feedback above the target needs negative duty.
            self.duty_cycle_target = int(max(-DUTY_MAX, min(DUTY_MAX, round(-pid))))
        elif force_mode == 1:
            self.integral = 0
            self.duty_cycle_target = self._forced_duty
        self._last_error = error
        halting = self._latched | self._conditions | (self._awaiting << JrkError.AWAITING_COMMAND)
        if halting or not s.feedback_error_minimum <= feedback <= s.feedback_error_maximum:
            self.duty_cycle = 0  # the motor may run only while error_flags_halting == 0
        elif force_mode == 2:
            self.duty_cycle = self._forced_duty
        else:
            limit = s.max_duty_cycle
            self.duty_cycle = max(-limit, min(limit, self.duty_cycle_target))

    def variables(self) -> bytes:
        table = bytearray(VARIABLES_SIZE)
        values = {
            "input": self.target, "target": self.target, "feedback": self.feedback,
            "scaled_feedback": self.scaled_feedback, "integral": self.integral,
            "duty_cycle_target": self.duty_cycle_target, "duty_cycle": self.duty_cycle,
            "current_low_res": min(255, self.current_ma >> 8), "pid_period_exceeded": 0,
            "pid_period_count": self.pid_period_count, "error_flags_halting": self.error_flags_halting,
            "error_flags_occurred": self.error_flags_occurred, "flag_byte_1": self.force_mode & 0x03,
            "vin_voltage": self.vin_mv, "current": self.current_ma, "device_reset": 0,
            "up_time": int(self.time * 1000) & 0xFFFFFFFF,
        }
        for name, offset, fmt in VARIABLES:
            struct.pack_into(fmt, table, offset, values[name])
        return bytes(table)

    # -- line side --------------------------------------------------------------------------
    # Decoder phases: between packets; Pololu protocol device number, then command; data bytes;
    # the CRC byte; swallowing the data of a packet for another device with an unknown command.
    _IDLE, _DEVICE_NUMBER, _POLOLU_COMMAND, _DATA, _CRC, _IGNORE = range(6)

    def receive(self, data: bytes | bytearray, t: float) -> bytes:
        """Decode the host's bytes; returns what the device answers (possibly nothing)."""
        self.time = t
        out = bytearray()
        for byte in bytes(data):
            if byte & 0x80:  # a command byte always starts a new packet
                if self._phase not in (self._IDLE, self._IGNORE):
                    self._protocol_error()  # the previous packet was incomplete
                self._packet = bytearray((byte,))
                if byte == POLOLU_START:
                    self._phase = self._DEVICE_NUMBER
                else:
                    self._begin(byte, for_me=True, out=out)
                continue
            phase = self._phase
            if phase == self._IGNORE:
                continue
            self._packet.append(byte)
            if phase == self._DEVICE_NUMBER:
                self._for_me = byte == self.device_number
                self._phase = self._POLOLU_COMMAND
            elif phase == self._POLOLU_COMMAND:
                self._begin(byte | 0x80, for_me=self._for_me, out=out)
            elif phase == self._DATA:
                self._data.append(byte)
                if self._command == Cmd.SET_RAM_SETTINGS and len(self._data) == 2:
                    length = self._data[1]
                    if not 1 <= length <= 7:
                        if self._for_me:
                            self._protocol_error()
                        self._phase = self._IGNORE
                        continue
                    self._need = 2 + length + 1  # offset, length, data bytes, their MSBs
                if len(self._data) == self._need:
                    self._complete(out)
            elif phase == self._CRC:
                self._phase = self._IDLE
                if crc7(self._packet[:-1]) != byte:
                    if self._for_me:
                        self._raise(JrkError.SERIAL_CRC)
                        self.stats.crc_errors += 1
                    continue
                self._dispatch(out)
            else:  # a data byte outside any packet
                self._protocol_error()
        return bytes(out)

    def _begin(self, command: int, for_me: bool, out: bytearray) -> None:
        need = 2 if command == Cmd.SET_RAM_SETTINGS else _data_length(command)
        self._for_me = for_me
        if need is None:
            if for_me:
                self._protocol_error()
            self._phase = self._IGNORE
            return
        self._command, self._need, self._data = command, need, []
        self._phase = self._DATA
        if need == 0:
            self._complete(out)

    def _complete(self, out: bytearray) -> None:
        if self.crc:
            self._phase = self._CRC
        else:
            self._phase = self._IDLE
            self._dispatch(out)

    def _dispatch(self, out: bytearray) -> None:
        if not self._for_me:
            self.stats.ignored_other_device += 1
            return
        self._execute(self._command, self._data, out)

    def _protocol_error(self) -> None:
        self._raise(JrkError.SERIAL_PROTOCOL)
        self.stats.protocol_errors += 1
        self._phase = self._IDLE

    def _execute(self, command: int, data: list[int], out: bytearray) -> None:
        self.stats.commands += 1
        self._last_valid_command = self.time
        if command & 0xE0 == Cmd.SET_TARGET:
            self._set_target((command & 0x1F) | (data[0] << 5))
        elif command in (Cmd.SET_TARGET_LOW_RES_REV, Cmd.SET_TARGET_LOW_RES_FWD):
            value = data[0]
            if command == Cmd.SET_TARGET_LOW_RES_REV and value == 0:
                self._motor_off()
            else:
                sign = -1 if command == Cmd.SET_TARGET_LOW_RES_REV else 1
                self._set_target(max(0, min(COUNTS_MAX, 2048 + sign * 16 * value)))
        elif command in (Cmd.FORCE_DUTY_CYCLE_TARGET, Cmd.FORCE_DUTY_CYCLE):
            raw = data[0] | (data[1] << 7)
            value = raw - 0x4000 if raw & 0x2000 else raw
            self._forced_duty = max(-DUTY_MAX, min(DUTY_MAX, value))
            self.force_mode = 1 if command == Cmd.FORCE_DUTY_CYCLE_TARGET else 2
            self._awaiting = False
        elif command == Cmd.MOTOR_OFF:
            self._motor_off()
        elif Cmd.GET_VARIABLE_8 < command < 0xC0:
            size = 1 if command < Cmd.GET_VARIABLE_16 else 2
            offset = (command & 0x1F) - 1
            table = self.variables()
            out += table[offset:offset + size]
            if size == 2 and offset == Var.ERROR_FLAGS_HALTING:
                self._latched = 0  # reading halting errors clears the latched ones
            elif size == 2 and offset == Var.ERROR_FLAGS_OCCURRED:
                self.error_flags_occurred = 0
        elif command == Cmd.GET_VARIABLES:
            offset, length = data
            if not 1 <= length <= MAX_SEGMENT:
                self._protocol_error()
                return
            table = self.variables() + bytes(0x40)
            out += table[offset:offset + length]
        elif command in (Cmd.GET_RAM_SETTINGS, Cmd.GET_EEPROM_SETTINGS):
            offset, length = data
            if not 1 <= length <= MAX_SEGMENT:
                self._protocol_error()
                return
            settings = self.ram if command == Cmd.GET_RAM_SETTINGS else self.settings.eeprom(self.device_number,
                                                                                              self.crc)
            out += (bytes(settings) + bytes(0x80))[offset:offset + length]
        elif command == Cmd.SET_RAM_SETTINGS:
            offset, length, *body = data
            msbs = body[-1]
            values = [b | (((msbs >> i) & 1) << 7) for i, b in enumerate(body[:-1])]
            self.ram[offset:offset + length] = bytes(values)[: max(0, 128 - offset)]
        elif command == Cmd.GET_CURRENT_CHOPPING_COUNT:
            out.append(0)

    def _set_target(self, counts: int) -> None:
        self.target = counts
        self.force_mode = 0
        self._awaiting = False

    def _motor_off(self) -> None:
        self.force_mode = 0
        self._awaiting = True
        self.error_flags_occurred |= 1 << JrkError.AWAITING_COMMAND
        self.integral = 0
