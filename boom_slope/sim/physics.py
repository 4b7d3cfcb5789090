"""The simulated machine, stepped: plant, actuator, potentiometer and sensors over the open-loop
signals. The in-process loop (`boom_slope.sim.loop`) and the `suspension_sim` node both drive this
one object, so the graph and the in-process loop run the same physics.

Per plant step h: `advance(duty)` moves the actuator under the motor controller's duty against the
force the plant needed at the end of the last step, then integrates the plant with RK4 and its
embedded error estimate (`boom_slope.sim.integrate`), the actuator's cubic and the frame's motion
(tabulated at half steps) giving each stage its inputs. Between steps: `due_pings()` lists the
sensors' pings at this step and `ping()` answers one from the present pose; `feedback_counts()`
is the potentiometer's reading; `truth()` the ground truth (`SuspensionState`'s fields).

State: the plant is reset (`SimPlant.reset`: the models' warm starts) when a Physics is made, so
the same signals and duties give the same bits. The pose of the boom (sensors and tips, from
`SimPlant.world_points`) is computed once per step and shared by that step's pings and truth.
"""
from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np

from boom_slope.sim.actuator import ActuatorState
from boom_slope.sim.integrate import StepStats, Tolerance, controlled_step, error_norm, rk4_step
from boom_slope.sim.signals import SIDES, OpenLoop
from boom_slope.sim.ultrasonic import first_echo_range

TRUTH_FIELDS = (
    "t", "distance", "speed", "field_slope", "frame_roll", "frame_roll_rate", "boom_roll", "boom_roll_rate",
    "roll_to_field", "roll_to_ground", "actuator_position", "actuator_velocity", "actuator_force",
    "actuator_power", "motor_power", "drive", "height_left", "height_right", "tip_height_left",
    "tip_height_right", "tip_contact_left", "tip_contact_right", "tip_contact_force_left", "tip_contact_force_right",
    "cable_tension_left", "cable_tension_right",
)


@dataclass(frozen=True)
class TipContact:
    """Tip-ground contact: a stiff, lossy, one-sided contact (penalty spring and damper on the tip's
    penetration below the ground under it; it pushes, never pulls). Not a breakaway: the breakaway
    hinges of real booms yield fore and aft, outside the roll plane this simulator models.

    A tip p below the ground under it (measured vertically; p' its rate, a finite difference over the
    last step) gets F = max(0, k p + c p'), acting on the boom's roll as the generalized force
    Q = F dh/dθ (h = -p, the tip's height above the ground): the gradient of the penalty's potential,
    a frictionless force along the ground's normal (its vertical part is F). Its acceleration Q / M
    (M the boom's generalized inertia in θ, from the plant's kinetic energy) is held over the step. c = 2 ζ sqrt(k m_tip), m_tip = M / (dz_tip/dθ)^2
    the boom's effective mass at the tip, so every machine's contact has the same damping ratio.

    k = 2e4 N/m: a boom-end skid pressed into tilled soil (a plate of about 0.1 m x 0.2 m on soil of
    about 1e6 N/m^3 subgrade modulus); stiff enough that the machines' gravity moments hold a tip a
    few millimetres deep (paper_pendulum 5 degrees off rest: about 30 N at the tip, 1.5 mm). zeta = 0.7:
    soil is plastic, a tip digging in does not bounce. The contact's frequency is at most 8 Hz on the
    presets (lab_cable, the lightest tip), so the 100 Hz step resolves it; the force held over a step
    adds h^2 w^2 / 2 of energy a step, which zeta > h w / 4 more than takes away. The contact's
    reaction on the actuator's load is left out (second order: the load is the boom's own weight)."""

    stiffness: float = 2.0e4      # N/m
    damping_ratio: float = 0.7

    def __post_init__(self):
        if not (self.stiffness > 0 and math.isfinite(self.stiffness)):
            raise ValueError(f"tip contact: stiffness must be a positive number of N/m, got {self.stiffness!r}")
        if not (self.damping_ratio >= 0 and math.isfinite(self.damping_ratio)):
            raise ValueError(f"tip contact: damping_ratio must be >= 0, got {self.damping_ratio!r}")


TIP_CONTACT = TipContact()


def equilibrium(plant, u: float, roll: float, acc_y: float = 0.0, acc_z: float = 0.0, guess: float = 0.0) -> float:
    """The boom's roll at rest for actuator u and a frame standing at `roll` (Newton on θ'' = 0)."""
    theta = guess
    inputs = (u, 0.0, 0.0, roll, 0.0, 0.0, acc_y, acc_z)
    for _ in range(50):
        f = plant.evaluate((theta, 0.0), inputs)[0]
        d = 1e-6
        df = (plant.evaluate((theta + d, 0.0), inputs)[0] - plant.evaluate((theta - d, 0.0), inputs)[0]) / (2 * d)
        if df == 0.0 or not math.isfinite(df):
            break
        step = -f / df
        theta += step
        if abs(step) < 1e-13:
            return theta
    raise ValueError(f"no equilibrium of the boom found for u={u!r}, frame roll={roll!r}")


def fast_array(x) -> array:
    """A float array with cheap scalar indexing (Python floats, not numpy scalars)."""
    out = array("d")
    out.frombytes(np.ascontiguousarray(x, dtype=float).tobytes())
    return out


class Physics:
    def __init__(self, plant, actuator, potentiometer, sensors, ol: OpenLoop, pot_rng: np.random.Generator,
                 tolerance: Tolerance | None = None, error_control: bool = True, initial_u: float | None = None,
                 contact: TipContact | None = TIP_CONTACT):
        self.contact = contact
        self.contact_force = [0.0, 0.0]   # N, at the left and right tip over the last step
        self.contact_steps = 0            # plant steps with a tip in contact
        self._contact_q = 0.0             # the contact's generalized force on θ over the last step
        self._cable_tensions = getattr(plant, "cable_tensions", None)
        self.plant, self.actuator, self.pot, self.sensors, self.ol = plant, actuator, potentiometer, sensors, ol
        plant.reset()  # the plant's warm starts from before (e.g. a settled start's search) must not count
        self.h = ol.h
        self.n = ol.n_steps
        self.tol = tolerance or Tolerance()
        self.error_control = error_control
        self.stats = StepStats()
        self._accepted = 0
        self._max_error = 0.0
        half = ol.half
        self.roll, self.roll_r, self.roll_a = (fast_array(half[k]) for k in
                                               ("frame_roll", "frame_roll_rate", "frame_roll_acceleration"))
        self.acc_y, self.acc_z = fast_array(half["frame_acc_y"]), fast_array(half["frame_acc_z"])
        self.frame_y, self.frame_z = fast_array(half["frame_y"]), fast_array(half["frame_z"])
        self.st = {k: fast_array(v) for k, v in ol.steps.items()}
        self.pot_noise = fast_array(pot_rng.standard_normal(ol.n_steps + 1))
        self.lines = [(ol.line_y[name], self.st[f"{name}_z"], self.st[f"{name}_slope"])
                      for name in ("sensor_left", "sensor_right", "tip_left", "tip_right")]
        self.baseline = plant.sensor_y[0] - plant.sensor_y[1]
        # bound once: the step's callees
        self._evaluate = plant.evaluate
        self._actuator_step = actuator.step
        self._load_inertia = plant.load_inertia
        self._counts = potentiometer.counts
        self._world_points = getattr(plant, "world_points", None) or self._pose_points
        self._peek_points = getattr(plant, "peek_points", None) or self._world_points
        self._pose_k = -1
        self._pose_at = ()
        # initial state: the boom at rest on the first frame sample, unless the scenario releases it
        self.k = 0
        u = plant.rest_u if initial_u is None else float(initial_u)
        if ol.initial_roll is None:
            self.theta = equilibrium(plant, u, self.roll[0], self.acc_y[0], self.acc_z[0],
                                     plant.rest_state[0] + self.roll[0])
        else:
            self.theta = float(ol.initial_roll)
        self.omega = 0.0
        self.act = ActuatorState(u)
        self.alpha, self.force = plant.evaluate((self.theta, 0.0), self._inputs(0, u, 0.0, 0.0))
        # every sensor's pings merged into one schedule: (step, sensor index, ping index); sensors in
        # the order of ol.pings (left, right, the inner ones). An inner sensor is on the line through
        # the outer two (a rigid boom): its point is right + w (left - right), w from the positions
        self.sensor_ids = tuple(ol.pings)
        y_left, y_right = ol.line_y["sensor_left"], ol.line_y["sensor_right"]
        self._sides = []
        schedule: list[tuple[int, int, int]] = []
        for si, side in enumerate(self.sensor_ids):
            p = ol.pings[side]
            sensor = sensors[side]
            # True: the left sensor, False: the right one, else an inner sensor's weight w
            where = (side == "left") if side in SIDES else (ol.line_y[f"sensor_{side}"] - y_right) / (y_left - y_right)
            self._sides.append((where, sensor, sensor.half_angle, ol.line_y[f"sensor_{side}"],
                                self.st[f"sensor_{side}_z"], self.st[f"sensor_{side}_slope"],
                                self.st[f"canopy_{side}"], p.outcome.tolist(), p.noise.tolist(),
                                p.fraction.tolist(), p.canopy_echo.tolist()))
            schedule.extend((int(step), si, i) for i, step in enumerate(p.steps))
        schedule.sort()
        schedule.append((self.n + 2, 0, 0))
        self._schedule = schedule
        self._next_ping = 0
        self.next_ping_step = schedule[0][0]  # the step of the next ping (cheap to test every step)
        self._penetration = list(self._tip_penetrations())  # of the last step: the contact's rate

    # -- tip-ground contact -------------------------------------------------------------------------
    def _tip_penetrations(self) -> tuple[float, float]:
        """How far each tip is below the ground under it now (m; negative: above)."""
        k, j, tan = self.k, 2 * self.k, math.tan
        points: tuple[complex, ...]
        if self._pose_k == k:
            points = self._pose_at
        else:
            points = self._peek_points(self.theta, self.act.position, self.roll[j], self.frame_y[j], self.frame_z[j])
        return tuple((zs[k] + (p.real - y0) * tan(ss[k])) - p.imag
                     for p, (y0, zs, ss) in zip(points[2:], self.lines[2:]))

    def _contact_acceleration(self) -> float:
        """The boom's roll acceleration from the tips' contact with the ground at this step (TipContact)."""
        pen = self._tip_penetrations()
        last = self._penetration
        self._penetration = list(pen)
        if pen[0] <= 0.0 and pen[1] <= 0.0:
            self.contact_force[0] = self.contact_force[1] = 0.0
            self._contact_q = 0.0
            return 0.0
        c = self.contact
        k, j, h = self.k, 2 * self.k, self.h
        theta, u, roll = self.theta, self.act.position, self.roll[j]
        inputs = (u, 0.0, 0.0, roll, 0.0, 0.0, 0.0, 0.0)
        # generalized inertia in θ: twice the kinetic energy at θ' = 1, everything else still
        inertia = 2.0 * (self.plant.energy((theta, 1.0), inputs) - self.plant.energy((theta, 0.0), inputs))
        d = 1e-6
        up = self._peek_points(theta + d, u, roll, self.frame_y[j], self.frame_z[j])
        down = self._peek_points(theta - d, u, roll, self.frame_y[j], self.frame_z[j])
        q = 0.0
        for i in (0, 1):
            if pen[i] <= 0.0:
                self.contact_force[i] = 0.0
                continue
            slope = math.tan(self.lines[2 + i][2][k])
            dp = (up[2 + i] - down[2 + i]) / (2.0 * d)
            lever = dp.imag - dp.real * slope   # d(height above the ground)/dθ
            m_tip = inertia / (lever * lever) if lever else math.inf
            damping = 2.0 * c.damping_ratio * math.sqrt(c.stiffness * m_tip) if math.isfinite(m_tip) else 0.0
            force = max(0.0, c.stiffness * pen[i] + damping * (pen[i] - last[i]) / h)
            self.contact_force[i] = force
            q += force * lever
        self.contact_steps += 1
        self._contact_q = q
        return q / inertia

    def _pose_points(self, theta, u, roll, origin_y, origin_z):
        """world_points for a plant that only has boom_pose."""
        pose = self.plant.boom_pose(theta, u, roll, (origin_y, origin_z))
        return tuple(complex(*getattr(pose, k)) for k in ("sensor_left", "sensor_right", "tip_left", "tip_right"))

    @property
    def t(self) -> float:
        return self.k * self.h

    @property
    def u(self) -> float:
        return self.act.position

    def _inputs(self, j: int, u: float, w: float, a: float) -> tuple:
        return (u, w, a, self.roll[j], self.roll_r[j], self.roll_a[j], self.acc_y[j], self.acc_z[j])

    # -- sensors ---------------------------------------------------------------------------------
    def due_pings(self) -> list[tuple[int, int]]:
        """(sensor index, ping index) of every ping at the present step (0 left, 1 right, then the
        inner sensors: `sensor_ids`)."""
        out = []
        schedule = self._schedule
        while schedule[self._next_ping][0] == self.k:
            _, si, i = schedule[self._next_ping]
            out.append((si, i))
            self._next_ping += 1
        self.next_ping_step = schedule[self._next_ping][0]
        return out

    def _pose(self):
        """World positions (y + i z) of sensors and tips now; computed once per step (pings and the
        truth of the same step share it)."""
        if self._pose_k != self.k:
            j = 2 * self.k
            self._pose_at = self._world_points(self.theta, self.act.position, self.roll[j], self.frame_y[j],
                                               self.frame_z[j])
            self._pose_k = self.k
        return self._pose_at

    def ping(self, si: int, i: int) -> tuple[float, float, float]:
        """(reported range, true first-echo range, true vertical height) of ping i of side si now;
        the report in whole millimetres (the device's resolution) or a REP 117 infinity."""
        where, sensor, half_angle, k_y, line_z, line_slope, canopy, outcome, noise, fraction, echo = self._sides[si]
        k = self.k
        if type(where) is bool:
            p = self._pose()[0 if where else 1]
        else:  # an inner sensor, on the line through the outer two
            # a look that leaves the plant's warm start alone where the step's pose is not known yet:
            # the outer sensors, the truth and the plant keep the bits of a run without inner sensors
            pose: tuple[complex, ...]
            if self._pose_k == k:
                pose = self._pose_at
            else:
                j = 2 * k
                pose = self._peek_points(self.theta, self.act.position, self.roll[j], self.frame_y[j], self.frame_z[j])
            p = pose[1] + where * (pose[0] - pose[1])
        sy, sz = p.real, p.imag
        ls = line_slope[k]
        height = sz - (line_z[k] + (sy - k_y) * math.tan(ls))
        target = height - canopy[k] if echo[i] else height
        true_range = first_echo_range(target * math.cos(ls), self.theta - ls, half_angle)
        reported = sensor.reported(true_range, outcome[i], noise[i], fraction[i])
        if reported - reported == 0.0:  # finite
            reported = round(reported * 1000.0) / 1000.0
        return reported, true_range, height

    def ping_outcome(self, si: int, i: int) -> int:
        return self._sides[si][7][i]

    # -- actuator feedback ------------------------------------------------------------------------
    def feedback_counts(self) -> int:
        """The potentiometer's reading now (0..4095, with its noise)."""
        return self._counts(self.act.position, self.pot_noise[self.k])

    # -- one plant step -----------------------------------------------------------------------------
    def advance(self, duty: float) -> None:
        """Move the actuator at `duty` (-1..1) and integrate the plant over one step.

        The step is `integrate.rk4_step` from the first stage's acceleration (the last step's, when the
        actuator's motion is continuous), with the actuator's cubic (`ActuatorState.at`) inline for
        the stage inputs."""
        h, k = self.h, self.k
        j = 2 * k
        act = self.act
        contact = self._contact_acceleration() if self.contact is not None else 0.0
        self._actuator_step(act, duty, h, self.force, self._load_inertia)
        roll, roll_r, roll_a, acc_y, acc_z = self.roll, self.roll_r, self.roll_a, self.acc_y, self.acc_z
        evaluate = self._evaluate
        if contact:
            plant_evaluate = evaluate

            def evaluate(state, inputs):
                alpha, force = plant_evaluate(state, inputs)
                return alpha + contact, force
        theta, omega = self.theta, self.omega
        u0, w0, a0 = act.u0, act.w0, act.a0
        da, ah = act.a1 - a0, act.h
        if act.continuous:
            alpha1 = self.alpha + contact if contact else self.alpha
            used = 4
        else:
            alpha1 = evaluate((theta, omega), (u0, w0, a0, roll[j], roll_r[j], roll_a[j], acc_y[j], acc_z[j]))[0]
            used = 5
        hh = 0.5 * h
        j1 = j + 1
        in_mid = (u0 + hh * (w0 + hh * (0.5 * a0 + hh * da / (6.0 * ah))), w0 + hh * (a0 + 0.5 * hh * da / ah),
                  a0 + da * hh / ah, roll[j1], roll_r[j1], roll_a[j1], acc_y[j1], acc_z[j1])
        j2 = j + 2
        in1 = (u0 + h * (w0 + h * (0.5 * a0 + h * da / (6.0 * ah))), w0 + h * (a0 + 0.5 * h * da / ah),
               a0 + da * h / ah, roll[j2], roll_r[j2], roll_a[j2], acc_y[j2], acc_z[j2])
        th1, om1, alpha5, force5, e_th, e_om, _ = rk4_step(evaluate, theta, omega, h, None, in_mid, in1, alpha1)
        stats = self.stats
        stats.evaluations += used
        if self.error_control:
            tol = self.tol
            e = error_norm(e_th, e_om, th1, om1, tol)
            if e > 1.0:
                # rejected: two error-controlled half steps
                stats.rejected += 1
                alpha = alpha1 if act.continuous else None
                inputs_at = self._stage_inputs(j)
                th_m, om_m, al_m, _ = controlled_step(evaluate, theta, omega, hh, inputs_at, tol, stats, alpha, 1)
                th1, om1, alpha5, force5 = controlled_step(
                    evaluate, th_m, om_m, hh, lambda tau: inputs_at(hh + tau), tol, stats, al_m, 1)
            else:
                self._accepted += 1
                if e > self._max_error:
                    self._max_error = e
        # the stored acceleration is the plant's own: the next step adds its own contact
        self.theta, self.omega, self.alpha, self.force = th1, om1, (alpha5 - contact if contact else alpha5), force5
        self.k = k + 1
        stats.steps += 1

    def _stage_inputs(self, j: int):
        """Inputs at any local time τ of the step: the actuator's cubic, the frame's samples interpolated."""
        act, h = self.act, self.h
        series = (self.roll, self.roll_r, self.roll_a, self.acc_y, self.acc_z)

        def inputs_at(tau: float):
            x = 2.0 * tau / h
            i = min(int(x), 1)
            f = x - i
            a, b = j + i, j + i + 1
            return act.at(tau) + tuple(s[a] + f * (s[b] - s[a]) for s in series)
        return inputs_at

    def integrator_stats(self) -> dict:
        s = self.stats
        s.max_error = max(s.max_error, self._max_error)
        s.depth_histogram[0] = self._accepted
        return s.to_dict() | {"error_control": self.error_control}

    # -- ground truth -------------------------------------------------------------------------------
    def cable_tensions(self) -> tuple[float, float]:
        """The cable halves' tensions now (N; negative: that half would have to push, it is slack;
        NaN without cables), the ground's force on a tip in contact included."""
        if self._cable_tensions is None:
            return math.nan, math.nan
        k, j, act = self.k, 2 * self.k, self.act
        inputs = (act.position, act.velocity, act.acceleration, self.roll[j], self.roll_r[j], self.roll_a[j],
                  self.acc_y[j], self.acc_z[j])
        external = 0j
        for i in (0, 1):
            if self.contact_force[i]:
                # the ground's force: vertical part F, along the ground's normal; in frame coordinates
                slope = math.tan(self.lines[2 + i][2][k])
                external += self.contact_force[i] * complex(-slope, 1.0)
        external *= complex(math.cos(self.roll[j]), -math.sin(self.roll[j]))
        return self._cable_tensions((self.theta, self.omega), inputs, external, self._contact_q)

    def truth(self) -> tuple[float, ...]:
        """Values of TRUTH_FIELDS now."""
        k, j = self.k, 2 * self.k
        act, theta = self.act, self.theta
        tan = math.tan
        heights = [p.imag - (zs[k] + (p.real - y0) * tan(ss[k])) for p, (y0, zs, ss) in zip(self._pose(), self.lines)]
        st = self.st
        fs = st["field_slope"][k]
        return (self.t, st["distance"][k], st["speed"][k], fs, self.roll[j], self.roll_r[j], theta, self.omega,
                theta - fs, math.atan2(heights[0] - heights[1], self.baseline), act.position, act.velocity,
                self.force, self.force * act.velocity, act.motor_power, act.drive, *heights,
                1.0 if heights[2] <= 0.0 else 0.0, 1.0 if heights[3] <= 0.0 else 0.0, *self.contact_force,
                *self.cable_tensions())
