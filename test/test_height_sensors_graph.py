"""Five height sensors through the graph: `suspension_sim` pinging five simulated MaxSonars (its
`sensors.inner` override), five `ultrasonic_driver` processes on their `sim/ultrasonic/<id>/raw`
topics, and the `roll_estimator` fitting the ground line through all five; one sensor's dropouts do
not move the estimate. Then three serial sensors on pseudo-terminals, the centre one corrupting its
bytes, stalling and losing its driver to SIGKILL, and a tip's driver killed."""
from __future__ import annotations

import math

import pytest
from rosgraph_harness import wait_until

pytestmark = pytest.mark.slow  # a graph of seven processes

TIMEOUT = 90.0  # s: seven processes on a loaded two-core machine
INNER = "a:0.9 centre:0.0 b:-0.9"  # lab_cable's sensors at +-1.8 m, three between
IDS = ["left", "a", "centre", "b", "right"]
SLOPE = 0.05  # rad: the machine stands on this cross-slope from the start
# A sensor leaves the ground fit only when it has been silent for the estimator's `timeout` (it
# coasts through shorter dropouts with its last height). At 10 Hz pings, a 0.25 s timeout needs three
# dropouts in a row: 22 % of the time at a 60 % dropout rate, against 0.2 % for the five in a row the
# default 0.5 s needs at 30 % (about one a minute, which a 90 s wait could miss).
DROPOUT_ON_B = 0.6
ESTIMATOR_TIMEOUT = 0.25  # s


def _scenario(path, release_roll: float, dropout_on_b: float) -> str:
    # the boom released at its own equilibrium on the slope: it stays still, its roll to ground
    # constant; no range noise or false echoes, so that what moves the estimate is the dropouts only
    path.write_text(
        "description: standing on a slope, the boom at rest\n"
        "kind: slant\nduration: 600.0\nseed: 3\nvariants: [passive]\n"
        f"slant: {{slope: {SLOPE!r}, ramp_time: 0.0, release_roll: {release_roll!r}}}\n"
        "sensor:\n  noise_std: 0.0\n  dropout_probability: 0.0\n  false_echo_probability: 0.0\n"
        f"  b: {{dropout_probability: {dropout_on_b!r}}}\n")
    return str(path)


def _release_roll() -> float:
    from boom_slope.sim.compose import load_machine
    from boom_slope.sim.physics import equilibrium

    plant = load_machine("lab_cable").plant
    return equilibrium(plant, plant.rest_u, SLOPE, guess=plant.rest_state[0] + SLOPE) - SLOPE


def test_five_simulated_sensors_through_their_drivers_give_a_five_sensor_estimate_dropouts_on_one_do_not_move_it(
        probe, start_node, tmp_path):
    from boom_slope_msgs.msg import BoomRoll
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Range

    release = _release_roll()
    scenario = _scenario(tmp_path / "standing.yaml", release, DROPOUT_ON_B)
    estimates = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    ranges = {sid: probe.subscribe(Range, f"/boom/ultrasonic/{sid}/range", qos_profile_sensor_data) for sid in IDS}
    sim = start_node("suspension_sim", "--ros-args", "-p", "preset:=lab_cable", "-p", f"scenario:={scenario}",
                     "-p", f"sensors.inner:={INNER}", "-p", "autostart:=true", "-p", "lockstep:=false",
                     "-p", "rate_factor:=1.0")
    for sid in IDS:
        start_node("ultrasonic_driver", "--ros-args", "-p", f"sensor_id:={sid}", "-p", "backend:=sim",
                   "-p", "use_sim_time:=true")
    estimator = start_node("roll_estimator", "--ros-args", "-p", f"sensors.inner:={INNER}", "-p", "use_imu:=false",
                           "-p", "use_frame_imu:=false", "-p", "use_sim_time:=true",
                           "-p", f"timeout:={ESTIMATOR_TIMEOUT}")
    wait_until(lambda: all(len(ranges[sid]) >= 5 for sid in IDS), TIMEOUT, "ranges from all five drivers")
    wait_until(lambda: sum(1 for m in estimates if m.valid and len(m.sensor_used) == 5 and all(m.sensor_used)) >= 5,
               TIMEOUT, "estimates that use all five sensors")
    # enough of them for sensor b to have dropped out (60 % of its pings at 10 Hz)
    wait_until(lambda: sum(1 for r in ranges["b"] if math.isinf(r.range) and r.range > 0) >= 5, TIMEOUT,
               "dropouts of sensor b")
    wait_until(lambda: sum(1 for m in estimates if m.valid and len(m.sensor_used) == 5 and not m.sensor_used[3]) >= 3,
               TIMEOUT, "estimates with sensor b left out")
    assert sim.alive(), sim.stderr()
    assert estimator.alive(), estimator.stderr()
    valid = [m for m in estimates if m.valid and len(m.sensor_used) == 5]
    assert list(valid[-1].sensor_ids) == IDS
    assert list(valid[-1].sensor_y) == pytest.approx([1.8, 0.9, 0.0, -0.9, -1.8])
    assert valid[-1].sources == BoomRoll.SOURCE_RANGES  # it says what it used: the ranges only
    # the left and the right sensor never drop out here: every range of theirs is finite
    assert all(math.isfinite(r.range) for sid in ("left", "right") for r in ranges[sid])
    with_b = [m.roll_to_ground for m in valid if all(m.sensor_used)]
    without_b = [m.roll_to_ground for m in valid if not m.sensor_used[3]]
    # the ground line under the still boom: its roll to ground, to the sensors' millimetre resolution
    # over the 3.6 m between the outer sensors (a few tenths of a milliradian)
    assert all(abs(r - release) < 1e-3 for r in with_b), (min(with_b), max(with_b), release)
    # a dropout on b leaves the fit of the four others: no step beyond the millimetres' resolution
    assert max(without_b) - min(with_b) < 6e-4 and max(with_b) - min(without_b) < 6e-4, (with_b, without_b)


# Three serial sensors on pseudo-terminals (MaxSonar emulators), each with its own driver on the serial
# backend: the tips at +-1.8 m and a centre one, over a ground line of slope 0.05.
SERIAL_IDS = ("left", "centre", "right")
SERIAL_Y = {"left": 1.8, "centre": 0.0, "right": -1.8}
GROUND_SLOPE = 0.05


def _serial_driver(start_node, sid: str, path: str):
    return start_node("ultrasonic_driver", "--ros-args", "-p", f"sensor_id:={sid}", "-p", f"device:={path}",
                      "-p", f"lateral_position:={SERIAL_Y[sid]}")


def test_a_faulty_centre_sensor_is_counted_named_and_left_out_a_dead_tip_sensor_invalidates(
        probe, start_node, tmp_path):
    """The centre sensor of three on a real serial line: corrupted bytes (30 % of its frames) are
    counted by its driver and do not move the estimate; stalled, then with its driver killed by
    SIGKILL, it is named silent on /diagnostics and left out of the ground fit while the estimate
    goes on, valid, from the tips; a new driver brings it back. A tip's driver killed makes the
    estimate invalid (the controller's HOLD), the diagnostics naming that sensor."""
    import os
    import signal

    from boom_slope_msgs.msg import BoomRoll
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data

    from boom_slope.drivers.maxsonar_emulator import MaxSonarEmulator

    heights = {sid: round(0.8 + GROUND_SLOPE * y, 3) for sid, y in SERIAL_Y.items()}  # 0.89, 0.80, 0.71 m
    truth = math.atan(GROUND_SLOPE)
    emulators = {sid: MaxSonarEmulator(lambda t, h=heights[sid]: h, link=tmp_path / f"sonar_{sid}", rate=10.0,
                                       garbage=0.3 if sid == "centre" else 0.0, seed=7)
                 for sid in SERIAL_IDS}
    for emulator in emulators.values():
        emulator.start()
    try:
        estimates = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
        diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
        drivers = {sid: _serial_driver(start_node, sid, str(emulators[sid].path)) for sid in SERIAL_IDS}
        estimator = start_node("roll_estimator", "--ros-args", "-p", "sensors.inner:=centre:0.0",
                               "-p", "sensors.left_y:=1.8", "-p", "sensors.right_y:=-1.8",
                               "-p", "use_imu:=false", "-p", "use_frame_imu:=false")

        def statuses(node: str) -> list:
            return [s for array in list(diagnostics) for s in array.status if s.name.startswith(node + ":")]

        def since(mark: int, predicate) -> list:
            return [m for m in list(estimates)[mark:] if predicate(m)]

        used_all = (True, True, True)
        without_centre = (True, False, True)
        wait_until(lambda: len(since(0, lambda m: m.valid and tuple(m.sensor_used) == used_all)) >= 20, TIMEOUT,
                   "estimates from all three sensors")
        # 1. corrupted bytes on the centre line: counted and dropped by its driver
        wait_until(lambda: any(int(kv.value) > 0 for s in statuses("/boom/ultrasonic_centre") for kv in s.values
                               if kv.key == "frames_garbled"), TIMEOUT, "the centre driver counting garbled frames")
        assert emulators["centre"].frames_corrupted > 0
        first = list(estimates)
        assert all(m.valid for m in first[-20:])
        assert list(first[-1].sensor_ids) == list(SERIAL_IDS)
        # the line through the tips and the centre, to the sensors' millimetre over 3.6 m; a corrupted
        # frame that still parses (a flipped digit) is gated out of the centre's height or outweighed
        assert all(abs(m.roll_to_ground - truth) < 1e-3 for m in first if m.valid), \
            [m.roll_to_ground for m in first if m.valid and abs(m.roll_to_ground - truth) >= 1e-3]
        # the centre's own height: a wrong first frame it cannot tell (nothing to gate it against) is
        # replaced when the next ones agree on the true height (relock_count)
        settled = [m.sensor_heights[1] for m in first[-10:] if m.valid]
        assert settled and all(abs(h - heights["centre"]) < 0.03 for h in settled), settled

        # 2. the centre sensor stalls (powered, sends nothing), then 3. its driver is killed
        for fault in ("stall", "kill"):
            mark = len(estimates)
            if fault == "stall":
                emulators["centre"].silent = True
            else:
                os.kill(drivers["centre"].pid, signal.SIGKILL)
            wait_until(lambda m=mark: len(since(m, lambda e: tuple(e.sensor_used) == without_centre)) >= 10,
                       TIMEOUT, f"estimates without the centre sensor ({fault})")
            marked = len(diagnostics)
            wait_until(lambda n=marked: any(
                "sensor centre silent" in s.message and "left out of the ground fit" in s.message
                for array in list(diagnostics)[n:] for s in array.status if s.name.startswith("/boom/roll_estimator:")),
                TIMEOUT, f"the estimator naming the silent centre sensor ({fault})")
            after = list(estimates)[mark:]
            assert all(m.valid for m in after), f"{fault}: an invalid estimate with both tips measuring"
            assert all(abs(m.roll_to_ground - truth) < 1e-3 for m in after if m.valid), fault
            # 4. back: the sensor answers again / a new driver is started
            mark = len(estimates)
            if fault == "stall":
                emulators["centre"].silent = False
            else:
                assert not drivers["centre"].alive()
                drivers["centre"] = _serial_driver(start_node, "centre", str(emulators["centre"].path))
            wait_until(lambda m=mark: len(since(m, lambda e: e.valid and tuple(e.sensor_used) == used_all)) >= 10,
                       TIMEOUT, f"the centre sensor back in the fit ({fault})")
        assert estimator.alive(), estimator.stderr()

        # 5. a tip's driver killed: no line to the left tip, the estimate is invalid and says why
        mark = len(estimates)
        os.kill(drivers["left"].pid, signal.SIGKILL)
        wait_until(lambda: len(since(mark, lambda e: not e.valid)) >= 3, TIMEOUT, "invalid estimates")
        assert since(mark, lambda e: not e.valid)[-1].status == BoomRoll.STATUS_STALE
        wait_until(lambda: any("no accepted sample from left" in s.message for s in statuses("/boom/roll_estimator")),
                   TIMEOUT, "the estimator naming the silent left sensor")
        assert estimator.alive(), estimator.stderr()
    finally:
        for emulator in emulators.values():
            emulator.stop()
