"""MaxSonar protocol: parser and device side against the datasheet's format, and fuzzing of the
parser with random and mutated byte streams (hypothesis)."""
from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from boom_slope.drivers.maxbotix import (
    FRAME_LENGTH,
    MaxSonarDevice,
    MaxSonarParser,
    MaxSonarSpec,
    ReadingKind,
    encode_frame,
    frame_duration,
    speed_of_sound,
    speed_of_sound_factor,
)

SPEC = MaxSonarSpec()


def test_datasheet_example_frame_parses_to_its_millimetres():
    # The datasheet's example: a target at 480 mm is sent as "R0480" + carriage return.
    readings = MaxSonarParser(MaxSonarSpec(min_mm=300)).feed(b"R0480\r")
    assert [(r.kind, r.millimetres) for r in readings] == [(ReadingKind.RANGE, 480)]
    assert readings[0].range_m() == pytest.approx(0.480)


def test_codes_map_to_rep117_values():
    parser = MaxSonarParser(SPEC)
    values = [r.range_m() for r in parser.feed(b"R0300\rR5000\rR0301\rR4999\rR0299\rR6000\r")]
    assert values[0] == -math.inf  # at or closer than the minimum: too close
    assert values[1] == math.inf  # no target: no echo
    assert values[2:4] == [pytest.approx(0.301), pytest.approx(4.999)]
    assert math.isnan(values[4]) and math.isnan(values[5])  # values the device never sends
    assert parser.stats.frames_good == 4 and parser.stats.frames_out_of_range == 2


def test_resynchronises_after_garbage_and_truncated_frames():
    parser = MaxSonarParser(SPEC)
    stream = b"\x00\xffxyzR12R0812\rR08\r9\rR1234\rRR0999\r"
    readings = parser.feed(stream)
    assert [r.millimetres for r in readings] == [812, 1234, 999]
    stats = parser.stats
    # 'R12' and 'R08\r' and the first 'R' of 'RR' are garbled frames; the rest is loose garbage.
    assert stats.frames_garbled == 3
    assert stats.bytes_discarded == len(stream) - 3 * FRAME_LENGTH


def test_frames_split_across_chunks_are_reassembled():
    parser = MaxSonarParser(SPEC)
    out = []
    for chunk in (b"R0", b"8", b"12\rR1", b"000", b"\r"):
        out += parser.feed(chunk)
    assert [r.millimetres for r in out] == [812, 1000]
    assert parser.pending == 0


def test_device_quantises_to_whole_millimetres_and_clips_to_its_codes():
    device = MaxSonarDevice(SPEC)
    assert device.frame(0.8124) == b"R0812\r"
    assert device.frame(0.8126) == b"R0813\r"
    assert device.frame(0.10) == b"R0300\r"  # closer than 300 mm reads as the minimum
    assert device.frame(7.0) == b"R5000\r"  # beyond range: no target
    assert device.frame(None) == b"R5000\r"
    assert device.frame(math.nan) == b"R5000\r"
    assert MaxSonarDevice(MaxSonarSpec(no_target_mm=9999)).frame(12.0) == b"R9999\r"


@given(st.floats(min_value=0.0, max_value=20.0, allow_nan=False))
def test_device_and_parser_agree_on_every_range(range_m):
    """Round trip: what the parser reads from the device's bytes is the range quantised to 1 mm, or the
    code the datasheet gives for it."""
    reading = MaxSonarParser(SPEC).feed(MaxSonarDevice(SPEC).frame(range_m))[0]
    mm = range_m * 1000.0
    if mm >= SPEC.no_target_mm - 0.5:
        assert reading.kind is ReadingKind.NO_ECHO
    elif round(mm) <= SPEC.min_mm:
        assert reading.kind is ReadingKind.TOO_CLOSE
    else:
        assert reading.kind is ReadingKind.RANGE
        assert abs(reading.range_m() - range_m) <= 0.0005 + 1e-12


def test_speed_of_sound_matches_textbook_values():
    # Dry air: 331.3 m/s at 0 degC, 343.2 m/s at 20 degC (CRC handbook values, within 0.1 %).
    assert speed_of_sound(0.0) == pytest.approx(331.3, rel=1e-3)
    assert speed_of_sound(20.0) == pytest.approx(343.2, rel=1e-3)
    with pytest.raises(ValueError, match="absolute zero"):
        speed_of_sound(-300.0)


def test_uncompensated_sensor_and_driver_correction_cancel():
    """A sensor converting with 20 degC in 35 degC air reads short; the driver's factor undoes it."""
    device = MaxSonarDevice(SPEC, internal_compensation=False, assumed_temperature=20.0)
    true_range = 1.5
    reading = MaxSonarParser(SPEC).feed(device.frame(true_range, air_temperature=35.0))[0]
    assert reading.range_m() < true_range - 0.02  # uncorrected: about 2.5 % short
    corrected = reading.range_m(speed_of_sound_factor(35.0, 20.0))
    assert corrected == pytest.approx(true_range, abs=0.0015)


def test_frame_takes_6_25_ms_at_9600_baud():
    assert frame_duration() == pytest.approx(6 * 10 / 9600)


def test_bad_specs_and_values_are_refused():
    with pytest.raises(ValueError, match="min_mm"):
        MaxSonarSpec(min_mm=5000, no_target_mm=300)
    with pytest.raises(ValueError, match=r"0\.\.9999"):
        encode_frame(10000)


# -- fuzzing ---------------------------------------------------------------------------------

def check_parser_invariants(stream: bytes, chunks: list[int]) -> list:
    parser = MaxSonarParser(SPEC)
    readings, i = [], 0
    for size in chunks:
        readings += parser.feed(stream[i:i + size])
        i += size
    readings += parser.feed(stream[i:])
    stats = parser.stats
    for r in readings:
        value = r.range_m()
        if r.kind is ReadingKind.RANGE:
            assert SPEC.min_range < value <= SPEC.max_range
        elif r.kind is ReadingKind.TOO_CLOSE:
            assert value == -math.inf
        elif r.kind is ReadingKind.NO_ECHO:
            assert value == math.inf
        else:
            assert math.isnan(value)
    # Every byte is accounted for: in a well-formed frame, discarded, or pending.
    frames = stats.frames_good + stats.frames_out_of_range
    assert len(readings) == frames
    assert stats.bytes_in == len(stream)
    assert frames * FRAME_LENGTH + stats.bytes_discarded + parser.pending == len(stream)
    # Chunking never changes what is read.
    whole = MaxSonarParser(SPEC).feed(stream)
    assert [(r.kind, r.millimetres) for r in whole] == [(r.kind, r.millimetres) for r in readings]
    return readings


FUZZ = settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# Random bytes biased towards the protocol's own alphabet, so that near-frames are common.
protocol_bytes = st.lists(st.one_of(st.sampled_from(list(b"R0123456789\r")), st.integers(0, 255)),
                          max_size=80).map(bytes)
chunking = st.lists(st.integers(0, 12), max_size=8)


@pytest.mark.slow
@FUZZ
@given(protocol_bytes, chunking)
def test_fuzz_random_streams(stream, chunks):
    check_parser_invariants(stream, chunks)


@st.composite
def mutated_streams(draw):
    """Valid frames from the device, then bytes flipped, dropped, inserted and duplicated."""
    ranges = draw(st.lists(st.floats(0.0, 6.0, allow_nan=False), min_size=1, max_size=8))
    data = bytearray(b"".join(MaxSonarDevice(SPEC).frame(r) for r in ranges))
    mutations = draw(st.integers(0, 6))
    for _ in range(mutations):
        op = draw(st.sampled_from(["flip", "drop", "insert", "duplicate"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "drop":
            del data[i]
        elif op == "insert":
            data[i:i] = bytes([draw(st.integers(0, 255))])
        else:
            data[i:i] = data[i:i + draw(st.integers(1, 6))]
    return bytes(data), len(ranges), mutations


@pytest.mark.slow
@FUZZ
@given(mutated_streams(), chunking)
def test_fuzz_mutated_device_streams(case, chunks):
    stream, sent, mutations = case
    readings = check_parser_invariants(stream, chunks)
    # Damage never invents frames out of nothing: at most one frame per 6 bytes received.
    assert len(readings) <= len(stream) // FRAME_LENGTH
    if mutations == 0:
        assert len(readings) == sent and all(r.kind is not ReadingKind.INVALID for r in readings)
