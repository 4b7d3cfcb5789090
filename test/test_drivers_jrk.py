"""Jrk G2 protocol: encodings against the user's guide, host against device, error semantics, timeouts
and resynchronisation, and fuzzing of both decoders."""
from __future__ import annotations

import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from boom_slope.drivers.jrk import (
    COUNTS_MAX,
    ERROR_MASK,
    SERIAL_ERRORS,
    Framing,
    JrkError,
    Var,
    crc7,
    decode_variables,
    error_names,
)
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.servo_motor import ServoMotorModel

PROTOCOLS = [(None, False), (11, False), (None, True), (11, True)]
PROTOCOL_IDS = ["compact", "pololu", "compact+crc", "pololu+crc"]


def test_crc7_matches_the_users_guide_example():
    # Pololu's worked example: the packet 0x83 0x01 has the CRC byte 0x17.
    assert crc7(bytes([0x83, 0x01])) == 0x17


def test_set_target_encoding_by_hand():
    host = JrkHost()
    # 3229 = 0b1100100_11101: the low 5 bits ride in the command byte, the high 7 in the data byte.
    assert host.set_target(3229) == bytes([0xC0 | 0b11101, 0b1100100])
    assert host.set_target(0) == bytes([0xC0, 0x00])
    assert host.set_target(4095) == bytes([0xDF, 0x7F])
    with pytest.raises(ValueError, match=r"0\.\.4095"):
        host.set_target(4096)


def test_pololu_protocol_wraps_the_command_with_its_msb_cleared():
    host = JrkHost(device_number=11)
    assert host.set_target(3229) == bytes([0xAA, 11, 0x5D, 0x64])
    assert host.motor_off() == bytes([0xAA, 11, 0x7F])
    with pytest.raises(ValueError, match=r"0\.\.127"):
        Framing(device_number=128)


def test_one_byte_reads_use_offset_plus_one():
    # Reference library: "get variable 16" is 0xA0 | (offset + 1); error flags halting is at 0x12.
    assert JrkHost().read_errors_halting(0.0) == bytes([0xB3])
    assert JrkHost().read_errors_occurred(0.0) == bytes([0xB5])
    assert JrkHost().read_variables(Var.FEEDBACK, 4, 0.0) == bytes([0xE5, 0x04, 0x04])


@pytest.mark.parametrize(("device_number", "crc"), PROTOCOLS, ids=PROTOCOL_IDS)
def test_host_and_device_round_trip(device_number, crc):
    host = JrkHost(device_number=device_number, crc=crc)
    device = JrkDevice(crc=crc)
    assert device.receive(host.set_target(3000), 0.0) == b""
    assert device.target == 3000
    device.set_feedback(1234)
    answer = device.receive(host.read_variables(Var.TARGET, 12, 0.0) + host.read_errors_halting(0.0), 0.001)
    assert len(answer) == 14
    responses = host.feed(answer, 0.002)
    assert responses[0].values["target"] == 3000
    assert responses[0].values["feedback"] == 1234
    assert responses[0].values["scaled_feedback"] == 1234
    assert responses[1].values == {"error_flags_halting": 0}
    assert device.stats.protocol_errors == 0 and device.stats.crc_errors == 0


def test_variables_table_layout_is_little_endian_at_documented_offsets():
    device = JrkDevice(vin_mv=12345)
    device.receive(JrkHost().set_target(0x0ABC), 0.0)
    table = device.variables()
    assert struct.unpack_from("<H", table, 0x02)[0] == 0x0ABC
    assert struct.unpack_from("<H", table, 0x17)[0] == 12345
    assert decode_variables(0x17, table[0x17:0x1B]) == {"vin_voltage": 12345, "current": 0}


def test_device_ignores_packets_for_another_device_number():
    device = JrkDevice(device_number=11)
    device.receive(JrkHost(device_number=12).set_target(100), 0.0)
    assert device.target == 2048 and device.stats.ignored_other_device == 1
    assert device.receive(JrkHost(device_number=12).read_errors_halting(0.0), 0.0) == b""


def test_awaiting_command_until_a_target_and_after_motor_off():
    device, host = JrkDevice(), JrkHost()
    assert error_names(device.error_flags_halting) == ["awaiting_command"]
    assert not device.motor_enabled
    device.receive(host.read_errors_halting(0.0), 0.0)  # reading does not clear it: not a latched error
    assert device.error_flags_halting == 1 << JrkError.AWAITING_COMMAND
    device.receive(host.set_target(2000), 0.0)
    assert device.motor_enabled
    device.receive(host.motor_off(), 0.0)
    assert not device.motor_enabled


def test_serial_errors_latch_until_read_with_the_clearing_command():
    device, host = JrkDevice(), JrkHost()
    device.receive(host.set_target(2000), 0.0)
    device.receive(b"\x05", 0.0)  # a data byte outside any command: protocol error
    assert error_names(device.error_flags_halting) == ["serial_protocol"]
    # "Get variables" reads without clearing ...
    answer = device.receive(host.read_variables(Var.ERROR_FLAGS_HALTING, 2, 0.0), 0.0)
    assert host.feed(answer, 0.0)[0].values["error_flags_halting"] == 1 << JrkError.SERIAL_PROTOCOL
    assert not device.motor_enabled
    # ... the one-byte read (0xB3) reports and clears.
    answer = device.receive(host.read_errors_halting(0.0), 0.0)
    assert host.feed(answer, 0.0)[0].values["error_flags_halting"] == 1 << JrkError.SERIAL_PROTOCOL
    assert device.motor_enabled
    assert device.error_flags_occurred & (1 << JrkError.SERIAL_PROTOCOL)


def test_wrong_crc_is_an_error_and_the_command_is_ignored():
    device = JrkDevice(crc=True)
    packet = bytearray(JrkHost(crc=True).set_target(1000))
    packet[-1] ^= 0x01
    device.receive(bytes(packet), 0.0)
    assert device.target == 2048
    assert device.error_flags_halting & (1 << JrkError.SERIAL_CRC)


def test_incomplete_command_followed_by_a_new_one_is_a_protocol_error_but_the_new_one_runs():
    device, host = JrkDevice(), JrkHost()
    device.receive(bytes([0xE5, 0x02]) + host.set_target(1500), 0.0)
    assert device.target == 1500
    assert device.error_flags_halting & (1 << JrkError.SERIAL_PROTOCOL)


def test_serial_timeout_stops_the_motor():
    device, host = JrkDevice(settings=JrkSettings(serial_timeout=0.5)), JrkHost()
    device.receive(host.set_target(2100), 0.0)
    device.update(0.4)
    assert device.motor_enabled
    device.update(0.6)
    assert error_names(device.error_flags_halting) == ["serial_timeout"]
    device.receive(host.read_errors_halting(0.7) + host.set_target(2100), 0.7)
    device.update(0.8)
    assert device.motor_enabled


def test_physics_conditions_stop_the_motor_while_active():
    device, host = JrkDevice(), JrkHost()
    device.receive(host.set_target(2000), 0.0)
    device.set_condition(JrkError.NO_POWER, True)
    assert not device.motor_enabled
    device.update(0.1)
    assert device.duty_cycle == 0
    device.set_condition(JrkError.NO_POWER, False)
    assert device.motor_enabled


def test_feedback_outside_the_error_range_is_a_feedback_disconnect():
    device = JrkDevice(settings=JrkSettings(feedback_error_minimum=40, feedback_error_maximum=4050))
    device.set_feedback(5)  # potentiometer wiper off the track / wire broken
    assert "feedback_disconnect" in error_names(device.error_flags_halting)


def test_force_duty_cycle_14_bit_signed_encoding():
    device = JrkDevice()
    # -250 in 14-bit two's complement: 0x4000 - 250 = 16134 -> low 7 bits, high 7 bits.
    raw = 0x4000 - 250
    device.receive(bytes([0xF4, raw & 0x7F, raw >> 7]), 0.0)
    device.update(0.02)
    assert device.duty_cycle == -250


def test_pid_and_motor_model_reach_the_target():
    device, host = JrkDevice(feedback=1000), JrkHost()
    motor = ServoMotorModel(counts=1000.0)
    device.receive(host.set_target(3000), 0.0)
    t = 0.0
    for _ in range(3000):  # 3 s at 1 ms
        t += 0.001
        device.set_feedback(motor.step(0.001, device.update(t)))
    assert abs(device.feedback - 3000) <= 2


def test_host_times_out_a_missing_answer_and_refuses_a_late_one():
    host = JrkHost(response_timeout=0.1)
    device = JrkDevice()
    device.set_feedback(1111)
    late = device.receive(host.read_variables(Var.TARGET, 12, 0.0), 0.0)
    assert host.expire(0.05) == 0
    assert host.expire(0.15) == 1 and host.stats.timeouts == 1
    assert not host.ready(0.16)  # quiet time after a timeout
    assert host.feed(late, 0.2) == []  # the late answer arrives: nobody asked, it is discarded
    assert host.stats.unexpected_bytes == 12
    assert not host.ready(0.25)  # and the line must be quiet again before the next read
    assert host.ready(0.31)
    device.set_feedback(2222)
    answer = device.receive(host.read_variables(Var.TARGET, 12, 0.31), 0.31)
    assert host.feed(answer, 0.32)[0].values["feedback"] == 2222


def test_host_refuses_values_a_jrk_cannot_send_and_resynchronises():
    host = JrkHost()
    host.read_variables(Var.TARGET, 12, 0.0)
    bogus = struct.pack("<HHHhhh", 2000, 5000, 1000, 0, 0, 0)  # feedback 5000 > 4095
    assert host.feed(bogus, 0.01) == []
    assert host.stats.rejected == 1 and host.pending == 0


def test_host_validates_its_arguments():
    with pytest.raises(ValueError, match="response_timeout"):
        JrkHost(response_timeout=0.0)
    with pytest.raises(ValueError, match="length"):
        JrkHost().read_variables(0, 16, 0.0)


# -- fuzzing ---------------------------------------------------------------------------------

FUZZ = settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
line_bytes = st.lists(st.one_of(st.sampled_from([0xAA, 11, 0xC0, 0xE5, 0xB3, 0xFF, 0x02, 0x0C]),
                                st.integers(0, 255)), max_size=60).map(bytes)


@pytest.mark.slow
@FUZZ
@given(line_bytes, st.sampled_from(PROTOCOLS))
def test_fuzz_device_decoder(stream, protocol):
    """Any bytes: the device never raises, answers only reads, keeps its target a 12-bit count and
    reports only defined error bits."""
    _, crc = protocol
    device = JrkDevice(crc=crc)
    answer = device.receive(stream, 0.0)
    assert 0 <= device.target <= COUNTS_MAX
    assert device.error_flags_halting & ~ERROR_MASK == 0
    assert len(answer) <= 15 * (len(stream) // 2 + 1)


@pytest.mark.slow
@FUZZ
@given(line_bytes, st.lists(st.sampled_from(["vars", "errors"]), min_size=1, max_size=3))
def test_fuzz_host_decoder(stream, reads):
    """Any answer bytes: the host never raises and never hands out a value a Jrk cannot send."""
    host = JrkHost()
    for r in reads:
        if r == "vars":
            host.read_variables(Var.TARGET, 12, 0.0)
        else:
            host.read_errors_halting(0.0)
    for response in host.feed(stream, 0.01):
        v = response.values
        for name in ("target", "feedback", "scaled_feedback"):
            assert v.get(name, 0) <= COUNTS_MAX
        assert abs(v.get("duty_cycle", 0)) <= 600
        assert v.get("error_flags_halting", 0) & ~ERROR_MASK == 0
    s = host.stats
    assert s.responses + s.rejected + host.pending <= len(reads)


def mutate(draw, data: bytearray, mutations: int) -> bytearray:
    for _ in range(mutations):
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "drop", "insert"]))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "drop":
            del data[i]
        else:
            data[i:i] = bytes([draw(st.integers(0, 255))])
    return data


@st.composite
def mutated_answers(draw):
    """A device's real answers to a poll (target, feedback... and error flags), then damaged."""
    device = JrkDevice(feedback=draw(st.integers(0, COUNTS_MAX)))
    device.receive(JrkHost().set_target(draw(st.integers(0, COUNTS_MAX))), 0.0)
    host = JrkHost()
    reads = draw(st.integers(1, 3))
    request = b"".join(host.read_variables(Var.TARGET, 12, 0.0) + host.read_errors_halting(0.0)
                       for _ in range(reads))
    answer = bytearray(device.receive(request, 0.0))
    mutations = draw(st.integers(0, 4))
    return host, bytes(mutate(draw, answer, mutations)), mutations, device, 2 * reads


@pytest.mark.slow
@FUZZ
@given(mutated_answers())
def test_fuzz_host_with_mutated_device_answers(case):
    host, answer, mutations, device, reads = case
    responses = host.feed(answer, 0.01)
    host.expire(1.0)  # whatever is still missing times out
    for r in responses:
        assert implausible_free(r.values)
    s = host.stats
    assert s.responses + s.rejected <= reads and host.pending == 0
    if mutations == 0:
        assert s.responses == reads and s.rejected == 0 and s.timeouts == 0
        assert responses[0].values["target"] == device.target
        assert responses[0].values["feedback"] == device.feedback


def implausible_free(values) -> bool:
    return (all(values.get(n, 0) <= COUNTS_MAX for n in ("target", "feedback", "scaled_feedback"))
            and abs(values.get("duty_cycle", 0)) <= 600 and values.get("error_flags_halting", 0) & ~ERROR_MASK == 0)


@st.composite
def mutated_commands(draw):
    protocol = draw(st.sampled_from(PROTOCOLS))
    host = JrkHost(*protocol)
    packets = []
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["target", "off", "vars", "errors"]))
        if kind == "target":
            packets.append(host.set_target(draw(st.integers(0, COUNTS_MAX))))
        elif kind == "off":
            packets.append(host.motor_off())
        elif kind == "vars":
            packets.append(host.read_variables(draw(st.integers(0, 0x20)), draw(st.integers(1, 15)), 0.0))
        else:
            packets.append(host.read_errors_halting(0.0))
    mutations = draw(st.integers(0, 4))
    return protocol, bytes(mutate(draw, bytearray(b"".join(packets)), mutations)), mutations


@pytest.mark.slow
@FUZZ
@given(mutated_commands())
def test_fuzz_device_with_mutated_host_commands(case):
    (_, crc), stream, mutations = case  # Pololu-protocol packets go to device number 11, the default
    device = JrkDevice(crc=crc)
    device.receive(stream, 0.0)
    assert 0 <= device.target <= COUNTS_MAX
    assert device.error_flags_halting & ~ERROR_MASK == 0
    if mutations == 0:  # an intact stream of valid commands raises no serial error
        assert device.stats.protocol_errors == 0 and device.stats.crc_errors == 0
        assert device.error_flags_halting & SERIAL_ERRORS == 0
