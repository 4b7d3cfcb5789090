"""The simulator's hot path as it was before it was made fast (boom_slope at commit 505e682),
kept verbatim as the oracle of test_sim_fastpaths.py: the fast code must compute the same bits.
Only the class names and the reference loop's choice of ReferencePhysics are changed."""
from __future__ import annotations

import math
import time
from array import array
from collections import deque

import numpy as np

from boom_slope.drivers.jrk import DUTY_MAX, JrkError
from boom_slope.drivers.jrk_device import JrkDevice
from boom_slope.estimation.roll import (
    STATUS_COASTING,
    STATUS_NO_DATA,
    STATUS_OK,
    STATUS_STALE,
    RollEstimate,
    RollEstimator,
)
from boom_slope.sim.integrate import controlled_step, rk4_step
from boom_slope.sim.loop import CHANNELS, PING_CHANNELS, ClosedLoop
from boom_slope.sim.physics import TRUTH_FIELDS, Physics
from boom_slope.sim.signals import SIDES, OpenLoop
from boom_slope.sim.ultrasonic import first_echo_range


def _slope(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t, value) points (t relative to the newest, for conditioning)."""
    t_ref = points[-1][0]
    n = len(points)
    mean_t = sum(p[0] - t_ref for p in points) / n
    mean_v = sum(p[1] for p in points) / n
    stt = sum((p[0] - t_ref - mean_t) ** 2 for p in points)
    if stt <= 0.0:
        return 0.0
    return sum((p[0] - t_ref - mean_t) * (p[1] - mean_v) for p in points) / stt


class ReferenceRollEstimator(RollEstimator):
    def update(self, side: str, range_m: float, stamp: float, min_range: float | None = None) -> bool:
        """A range sample (metres, or a REP 117 code) of side 'left' or 'right' taken at `stamp`.
        Returns True when it was accepted. (min_range, a too-close code's value: added later, as in
        the fast loop, so that both answer the same question.)"""
        try:
            filt = self.sides[side]
        except KeyError:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}") from None
        accepted = filt.update(float(range_m), float(stamp), min_range)
        if accepted:
            self._add_pair()
        return accepted

    def update_imu(self, boom_roll: float, stamp: float) -> None:
        """Absolute roll of the boom [rad] (REP 103, gravity as reference) at `stamp`."""
        if math.isfinite(boom_roll) and (self._imu is None or stamp >= self._imu[0]):
            self._imu = (float(stamp), float(boom_roll))
            # the estimate's stamp is the newest sample taken, of any source (the sensing contract)
            self._newest_imu = max(getattr(self, "_newest_imu", -math.inf), float(stamp))

    def _add_pair(self) -> None:
        left, right = self.sides["left"], self.sides["right"]
        if left.height is None or right.height is None:
            return
        stamp = max(left.stamp, right.stamp)
        roll = math.atan2(left.height - right.height, self.config.baseline)
        mean = 0.5 * (left.height + right.height)
        if self._pairs and self._pairs[-1][0] == stamp:
            self._pairs[-1] = (stamp, roll, mean)  # the other side's sample at the same instant
        else:
            self._pairs.append((stamp, roll, mean))
        horizon = stamp - self.config.rate_window
        while len(self._pairs) > 2 and self._pairs[0][0] < horizon:
            self._pairs.popleft()

    def estimate(self, t: float) -> RollEstimate:
        cfg = self.config
        left, right = self.sides["left"], self.sides["right"]
        nan = math.nan
        imu_fresh = self._imu is not None and abs(t - self._imu[0]) <= cfg.imu_timeout
        boom_roll = self._imu[1] if imu_fresh else nan
        rejected = (left.counters.rejected, right.counters.rejected)
        if left.height is None or right.height is None or len(self._pairs) < 2:
            stamp = max((s.stamp for s in (left, right) if s.stamp is not None), default=-math.inf)
            newest_imu = getattr(self, "_newest_imu", -math.inf)
            stamp = t if stamp == -math.inf and newest_imu == -math.inf else max(stamp, newest_imu)
            return RollEstimate(
                stamp=stamp,
                valid=False, status=STATUS_NO_DATA, roll_to_ground=nan, roll_to_ground_rate=nan,
                height_left=nan if left.height is None else left.height,
                height_right=nan if right.height is None else right.height,
                height_difference=nan, height_mean=nan, height_rate=nan,
                age_left=nan if left.stamp is None else stamp - left.stamp,
                age_right=nan if right.stamp is None else stamp - right.stamp,
                rejected_left=rejected[0], rejected_right=rejected[1],
                imu_fused=imu_fresh, boom_roll=boom_roll, field_slope=nan)
        stamp = max(left.stamp, right.stamp, getattr(self, "_newest_imu", -math.inf))
        stale = t - left.stamp > cfg.timeout or t - right.stamp > cfg.timeout
        if stale:
            status = STATUS_STALE
        elif (abs(left.stamp - right.stamp) > cfg.max_pair_age or not left.last_accepted
              or not right.last_accepted):
            status = STATUS_COASTING
        else:
            status = STATUS_OK
        valid = not stale
        if valid:
            roll = math.atan2(left.height - right.height, cfg.baseline)
            recent = [p for p in self._pairs if p[0] >= self._pairs[-1][0] - cfg.rate_window]
            if len(recent) < 2:
                recent = list(self._pairs)[-2:]
            roll_rate = _slope([(p[0], p[1]) for p in recent])
            height_rate = _slope([(p[0], p[2]) for p in recent])
            difference = left.height - right.height
            mean = 0.5 * (left.height + right.height)
        else:
            roll = roll_rate = height_rate = difference = mean = nan
        return RollEstimate(
            stamp=stamp, valid=valid, status=status, roll_to_ground=roll, roll_to_ground_rate=roll_rate,
            height_left=left.height, height_right=right.height, height_difference=difference,
            height_mean=mean, height_rate=height_rate, age_left=stamp - left.stamp,
            age_right=stamp - right.stamp, rejected_left=rejected[0], rejected_right=rejected[1],
            imu_fused=imu_fresh, boom_roll=boom_roll,
            field_slope=boom_roll - roll if (imu_fresh and valid) else nan)


class ReferenceJrkDevice(JrkDevice):
    def update(self, t: float) -> int:
        """Advance to time `t`: serial timeout, then the PID at its period. Returns the duty cycle."""
        self.time = t
        s = self.settings
        if s.serial_timeout > 0 and t - self._last_valid_command > s.serial_timeout:
            self._raise(JrkError.SERIAL_TIMEOUT)
        if self._last_pid is None or t - self._last_pid > 100 * s.pid_period:
            self._last_pid = t - s.pid_period  # first call, or a jump in time: no long catch-up
        while t - self._last_pid >= s.pid_period:
            self._last_pid += s.pid_period
            self._pid_step()
        return self.duty_cycle

    def _pid_step(self) -> None:
        s = self.settings
        self.pid_period_count = (self.pid_period_count + 1) & 0xFFFF
        error = self.scaled_feedback - self.target
        if self.force_mode == 0:
            self.integral = max(-s.integral_limit, min(s.integral_limit, self.integral + error))
            derivative = 0 if self._last_error is None else error - self._last_error
            pid = (s.coefficient(s.proportional) * error + s.coefficient(s.integral) * self.integral
                   + s.coefficient(s.derivative) * derivative)
            # Positive duty drives the feedback up, so a feedback above the target needs negative duty.
            self.duty_cycle_target = int(max(-DUTY_MAX, min(DUTY_MAX, round(-pid))))
        elif self.force_mode == 1:
            self.integral = 0
            self.duty_cycle_target = self._forced_duty
        self._last_error = error
        if not self.motor_enabled:
            self.duty_cycle = 0
        elif self.force_mode == 2:
            self.duty_cycle = self._forced_duty
        else:
            limit = s.max_duty_cycle
            self.duty_cycle = max(-limit, min(limit, self.duty_cycle_target))


class ReferencePhysics(Physics):
    def ping(self, si: int, i: int) -> tuple[float, float, float]:
        """(reported range, true first-echo range, true vertical height) of ping i of side si now;
        the report in whole millimetres (the device's resolution) or a REP 117 infinity."""
        is_left, sensor, half_angle, k_y, line_z, line_slope, canopy, outcome, noise, fraction, echo = self._sides[si]
        k, j = self.k, 2 * self.k
        pose = self.plant.boom_pose(self.theta, self.act.position, self.roll[j], (self.frame_y[j], self.frame_z[j]))
        sy, sz = pose.sensor_left if is_left else pose.sensor_right
        ls = line_slope[k]
        height = sz - (line_z[k] + (sy - k_y) * math.tan(ls))
        target = height - canopy[k] if echo[i] else height
        true_range = first_echo_range(target * math.cos(ls), self.theta - ls, half_angle)
        reported = sensor.reported(true_range, outcome[i], noise[i], fraction[i])
        if reported - reported == 0.0:  # finite
            reported = round(reported * 1000.0) / 1000.0
        return reported, true_range, height

    def feedback_counts(self) -> int:
        """The potentiometer's reading now (0..4095, with its noise)."""
        return self.pot.counts(self.act.position, self.pot_noise[self.k])

    # -- one plant step -----------------------------------------------------------------------------
    def advance(self, duty: float) -> None:
        """Move the actuator at `duty` (-1..1) and integrate the plant over one step."""
        h, k = self.h, self.k
        j = 2 * k
        act = self.act
        self.actuator.step(act, duty, h, self.force, self.plant.load_inertia)
        alpha = self.alpha if act.continuous else None
        roll, roll_r, roll_a, acc_y, acc_z = self.roll, self.roll_r, self.roll_a, self.acc_y, self.acc_z
        in0 = (act.u0, act.w0, act.a0, roll[j], roll_r[j], roll_a[j], acc_y[j], acc_z[j])
        um, wm, am = act.at(0.5 * h)
        j1 = j + 1
        in_mid = (um, wm, am, roll[j1], roll_r[j1], roll_a[j1], acc_y[j1], acc_z[j1])
        ue, we, ae = act.at(h)
        j2 = j + 2
        in1 = (ue, we, ae, roll[j2], roll_r[j2], roll_a[j2], acc_y[j2], acc_z[j2])
        evaluate = self.plant.evaluate
        theta, omega = self.theta, self.omega
        th1, om1, alpha5, force5, e_th, e_om, used = rk4_step(evaluate, theta, omega, h, in0, in_mid, in1, alpha)
        stats = self.stats
        stats.evaluations += used
        if self.error_control:
            tol = self.tol
            e = max(abs(e_th) / (tol.atol_angle + tol.rtol * abs(th1)), abs(e_om) / (tol.atol_rate + tol.rtol * abs(om1)))
            if e > 1.0:
                # rejected: two error-controlled half steps
                stats.rejected += 1
                hh = 0.5 * h
                inputs_at = self._stage_inputs(j)
                th_m, om_m, al_m, _ = controlled_step(evaluate, theta, omega, hh, inputs_at, tol, stats, alpha, 1)
                th1, om1, alpha5, force5 = controlled_step(
                    evaluate, th_m, om_m, hh, lambda tau: inputs_at(hh + tau), tol, stats, al_m, 1)
            else:
                self._accepted += 1
                if e > self._max_error:
                    self._max_error = e
        self.theta, self.omega, self.alpha, self.force = th1, om1, alpha5, force5
        self.k = k + 1
        stats.steps += 1

    def truth(self) -> tuple[float, ...]:
        """Values of TRUTH_FIELDS now."""
        k, j = self.k, 2 * self.k
        act, theta = self.act, self.theta
        pose = self.plant.boom_pose(theta, act.position, self.roll[j], (self.frame_y[j], self.frame_z[j]))
        tan = math.tan
        heights = [lz - (zs[k] + (ly - y0) * tan(ss[k])) for (ly, lz), (y0, zs, ss) in
                   zip((pose.sensor_left, pose.sensor_right, pose.tip_left, pose.tip_right), self.lines)]
        st = self.st
        fs = st["field_slope"][k]
        return (self.t, st["distance"][k], st["speed"][k], fs, self.roll[j], self.roll_r[j], theta, self.omega,
                theta - fs, math.atan2(heights[0] - heights[1], self.baseline), act.position, act.velocity,
                self.force, self.force * act.velocity, act.motor_power, act.drive, *heights)


class ReferenceClosedLoop(ClosedLoop):
    def run(self, ol: OpenLoop, pot_rng: np.random.Generator, initial_u: float | None = None) -> dict:
        """Run the loop over the open-loop signals; returns the recorded series, pings and statistics."""
        wall0 = time.perf_counter()
        timing = self.timing
        h = ol.h
        if abs(h - timing.h) > 1e-12:
            raise ValueError(f"open-loop signals were made for h={h!r} s, the loop runs at {timing.h!r} s")
        n = ol.n_steps
        phys = ReferencePhysics(self.plant, self.actuator, self.pot, self.sensors, ol, pot_rng, self.tolerance,
                       self.error_control, initial_u)
        estimator, controller, driver, device = self.estimator, self.controller, self.driver, self.device
        counts = phys.feedback_counts()
        device.set_feedback(counts)
        device.set_target(counts)
        driver.feedback(counts, 0.0)

        ctrl_period = 1.0 / timing.controller_rate
        drv_period = 1.0 / timing.driver_rate
        ctrl_j = drv_j = 0
        next_ctrl = next_drv = 0
        rec_every = 1 if timing.record_rate <= 0 else max(1, round(timing.plant_rate / timing.record_rate))
        # a command or a state leaves during its step, after that step's deliveries: it arrives on
        # the next step at the earliest (an early command, sent on an estimate's arrival, too)
        d_cmd = max(1, round(timing.command_delay / h))
        d_state = max(1, round(timing.state_delay / h))
        delays = [round((timing.range_delay + self.sensors[side].latency) / h) for side in SIDES]
        latencies = [self.sensors[side].latency for side in SIDES]
        ranges: deque = deque()
        commands: deque = deque()
        states: deque = deque()
        feedback_position = driver.position
        estimate = None
        command = None
        rec = {name: array("d") for name in CHANNELS}
        record = tuple(rec[name].append for name in TRUTH_FIELDS)
        record_command = tuple(rec[name].append for name in CHANNELS if name not in TRUTH_FIELDS)
        pings_rec = {side: {name: array("d") for name in PING_CHANNELS} for side in SIDES}
        ping_record = [tuple(pings_rec[side][name].append for name in PING_CHANNELS) for side in SIDES]
        nan = math.nan
        range_drivers = [self.range_drivers[side] for side in SIDES]
        frames = [self.sensors[side].frame for side in SIDES]
        min_range_of = {side: getattr(self.range_drivers[side], "min_range", None) or self.sensors[side].min_range
                        for side in SIDES}  # added with the too-close change, as in the fast loop

        for k in range(n + 1):
            t = k * h
            # -- sensors: ping on the plant step nearest to their own clock --------------------------
            if phys.next_ping_step == k:
                for si, i in phys.due_pings():
                    reported, true_range, height = phys.ping(si, i)
                    # the sensor's frame reaches its driver `latency` after the ping
                    for value, stamp in range_drivers[si].receive(reported, frames[si](reported),
                                                                  t + latencies[si]):
                        ranges.append((k + delays[si], SIDES[si], value, stamp))
                    for append, value in zip(ping_record[si], (t, reported, true_range, height,
                                                               float(phys.ping_outcome(si, i)))):
                        append(value)
            while ranges and ranges[0][0] <= k:
                _, side, value, stamp = ranges.popleft()
                estimator.update(side, value, stamp, min_range_of[side])
                if getattr(controller, "preview", None) is not None:  # added with command_on_estimate, as in the fast loop
                    early = controller.preview(t, estimator.estimate(t), feedback_position)
                    if early is not None:
                        command = early
                        commands.append((k + d_cmd, early))
            while states and states[0][0] <= k:
                feedback_position = states.popleft()[1]
            while commands and commands[0][0] <= k:
                c = commands.popleft()[1]
                driver.command(c.mode, c.position, c.velocity, c.max_velocity, t)
            # -- actuator driver: read the device's feedback, send the next target --------------------
            if k == next_drv:
                driver.feedback(device.scaled_feedback, t)
                states.append((k + d_state, driver.position))
                target = driver.step(t)
                if target is not None:
                    device.set_target(driver.target_counts(target))
                drv_j += 1
                next_drv = round(drv_j * drv_period / h)
            # -- controller ----------------------------------------------------------------------
            if k == next_ctrl:
                estimate = estimator.estimate(t)
                out = controller.step(t, estimate, feedback_position)
                command = out[0] if isinstance(out, tuple) else out
                commands.append((k + d_cmd, command))
                ctrl_j += 1
                next_ctrl = round(ctrl_j * ctrl_period / h)
            # -- record (the state at t) ------------------------------------------------------------
            if k % rec_every == 0:
                for append, value in zip(record, phys.truth()):
                    append(value)
                for append, value in zip(record_command, (
                        command.position if command is not None else nan,
                        1.0 if command is not None and command.mode == 1 else 0.0,
                        estimate.roll_to_ground if estimate is not None else nan,
                        1.0 if estimate is not None and estimate.valid else 0.0)):
                    append(value)
            if k == n:
                break
            # -- motor controller, actuator and plant ------------------------------------------------
            device.set_feedback(phys.feedback_counts())
            phys.advance(device.update(t))

        return {
            "series": {name: np.frombuffer(values, dtype=float).copy() for name, values in rec.items()},
            "pings": {side: {name: np.frombuffer(v, dtype=float).copy() for name, v in r.items()}
                      for side, r in pings_rec.items()},
            "integrator": phys.integrator_stats(),
            "wall_time": time.perf_counter() - wall0,
        }
