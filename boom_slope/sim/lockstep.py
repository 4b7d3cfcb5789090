"""Lockstep pacing of the simulated graph: the simulator advances a plant step only when the loop's
messages for the last one have arrived, so that a seed gives the same run on a quiet and on a loaded
machine (pure: no rclpy; wall times are arguments).

A plant step of the `suspension_sim` node has two halves:

A. the step's sensor samples are out, its clock is not: wait for the *estimator*, which answers every
   sample it takes with one BoomRoll (a range, through its ultrasonic driver, or an IMU sample), so
   as many estimates as samples sent to it. In two halves, in the in-process loop's order: first the
   step's IMU samples (`imu_samples_sent`) and their estimates, then the sensor frames
   (`frames_sent`) and theirs, so that the estimator takes the IMU samples before the ranges of the
   same step and the controller's tick on the next clock sees the estimate of every sample sent
   before it, as in the in-process loop; the simulator counts the IMU samples only on the topics
   the estimator subscribes to (an IMU it does not use is not answered);
B. the clock is out: wait for the *controller* (its ControllerStatus stamped with the latest tick of
   its period at or before the clock), the *actuator driver* (its bytes on sim/actuator/raw_in stamped
   likewise: its cycle ran, target out and feedback asked), then step.

A stage is waited for once it is expected or seen (its first message). Expected: named by the
supervisor (`boom-slope sim`, the launch files: the simulator's `lockstep_expect`), whose first tick
is then waited for too, so that a node slow to start on a loaded machine is not left behind by the
simulator; or its publisher was there when the scenario started. The tolerance is bounded and documented: a stage that keeps the
simulator waiting `timeout` seconds of wall time has lost a message (sensor-data QoS) or died: the
wait is given up (counted in `gave_up`, its count re-based) and the simulation steps on, which makes
a live node tick again; a stage that then keeps it waiting another `timeout` with nothing heard
from it since is dead: it is no longer waited for (the simulation goes on without it rather than
deadlocking, so the rest of the graph shows its reaction), `dead` says which node and why, until
a message from it arrives again. The supervisor (`boom-slope sim`), which sees a process exit at
once, releases the simulator to the wall clock without waiting for this.
The controller, on the simulated clock, takes the estimates already received at each tick
(`boom_slope.nodes.runtime.take_pending`): rclpy serves a ready timer before a ready subscription,
so an estimate that arrived just after the clock would otherwise miss the tick as the load decides
(with the IMUs' estimates on every plant step, measured: 0.059 against 0.047 rad RMS roll to ground,
quiet against loaded). An estimate still on its way to the controller when the clock reaches it (the
estimator's write to the simulator landing before its write to the controller) is not ordered.
What the graph cannot order remains: the actuator driver and the controller tick on the same clock,
so a command reaches the driver on its next tick, as in the in-process loop, unless the driver runs
its tick after the controller's command arrived (one driver period earlier); and the actuator state
that the driver publishes on the simulator's answer reaches the controller within the two plant
steps to its next tick, which the simulator does not check (it cannot tell a feedback answer from
another without parsing the driver's protocol).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

ESTIMATOR = "estimator"
CONTROLLER = "controller"
DRIVER = "driver"
STAGES = (ESTIMATOR, CONTROLLER, DRIVER)
WHAT = {ESTIMATOR: "roll estimates (roll/estimate) from the roll estimator, one per range and per IMU sample "
                   "(or ranges from the ultrasonic drivers feeding it)",
        CONTROLLER: "controller status (controller/status) from the slope controller",
        DRIVER: "actuator bytes (sim/actuator/raw_in) from the actuator driver"}


def parse_stages(text: str) -> tuple[str, ...]:
    """'estimator, controller' -> the stage names, in STAGES order; an unknown name is refused by name."""
    names = [n.strip().lower() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in STAGES]
    if unknown:
        raise ValueError(f"unknown lockstep stage{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                         f"(comma-separated, any of: {', '.join(STAGES)})")
    return tuple(n for n in STAGES if n in names)


@dataclass
class _Stage:
    name: str
    period: float = math.nan      # tick period of a ticking stage [s of sim time]
    active: bool = False
    last_stamp: float = -math.inf  # newest stamp received [s of sim time]
    forgiven_until: float = -math.inf  # a given-up wait: ticks up to this sim time are not waited for
    last_wall: float = -math.inf   # wall time of the newest message
    received: int = 0
    owed: int = 0                  # estimator: estimates still owed for the samples sent
    imu_samples: int = 0           # estimator: IMU samples sent to it
    waiting_since: float | None = None
    gave_up: int = 0
    silent_gave_up: int = 0        # waits given up since its last message
    first_tick: bool = False       # expected from the start: its first tick is waited for too
    dead: str = ""                 # why it is no longer waited for
    last_diff: float = math.nan


@dataclass
class Lockstep:
    """`frames_sent` and the `*_received` calls feed it; `blocking_a(wall)` and
    `blocking_b(t, wall)` say which stage (if any) the step still waits for."""

    h: float
    controller_period: float
    driver_period: float
    timeout: float = 5.0
    stages: dict[str, _Stage] = field(default_factory=dict)
    deaths: list[str] = field(default_factory=list)  # every stage declared dead, in order (for the log)

    def __post_init__(self):
        if not self.timeout > 0:
            raise ValueError(f"lockstep timeout must be > 0 s, got {self.timeout!r}")
        self.stages = {name: _Stage(name) for name in STAGES}
        self.stages[CONTROLLER].period = self.controller_period
        self.stages[DRIVER].period = self.driver_period

    # -- events ----------------------------------------------------------------------------
    def expect(self, stage: str, since: float | None = None) -> None:
        """Wait for `stage` from now on; with `since` (the sim time it ticks from: the scenario's
        start) its first tick after `since` is waited for too, not only those after its first message."""
        if stage not in self.stages:
            raise ValueError(f"unknown lockstep stage {stage!r} (one of: {', '.join(STAGES)})")
        s = self.stages[stage]
        s.active = True
        if since is not None and s.received == 0:
            s.first_tick = True
            s.forgiven_until = max(s.forgiven_until, since)

    def frames_sent(self, count: int) -> None:
        """`count` sensor frames are out: each makes a range, which the estimator answers."""
        if self.stages[ESTIMATOR].active:
            self.stages[ESTIMATOR].owed += count

    def imu_samples_sent(self, count: int) -> None:
        """`count` IMU samples are out on topics the estimator takes: it answers each."""
        s = self.stages[ESTIMATOR]
        if s.active:
            s.owed += count
            s.imu_samples += count

    def _seen(self, stage: str, stamp: float, wall: float) -> _Stage:
        s = self.stages[stage]
        if not s.active:
            s.active = True
        s.received += 1
        s.silent_gave_up = 0
        s.dead = ""
        s.last_wall = wall
        if stamp > s.last_stamp:
            diff = stamp - s.last_stamp
            if abs(diff - s.last_diff) < 0.5 * self.h:
                s.period = diff  # two equal intervals in a row: a live change of the node's rate is followed
            s.last_diff = diff
            s.last_stamp = stamp
        return s

    def estimate_received(self, wall: float) -> None:
        s = self._seen(ESTIMATOR, -math.inf, wall)
        s.owed = max(0, s.owed - 1)

    def status_received(self, stamp: float, wall: float) -> None:
        self._seen(CONTROLLER, stamp, wall)

    def driver_bytes_received(self, stamp: float, wall: float) -> None:
        self._seen(DRIVER, stamp, wall)

    # -- conditions --------------------------------------------------------------------------
    def _satisfied(self, s: _Stage, t: float) -> bool:
        if not s.active or s.dead:
            return True
        if s.name == ESTIMATOR:
            return s.owed == 0
        if s.received == 0 and not s.first_tick:
            return True  # not ticking yet: nothing to wait for
        # the latest tick at or before t is at most one period after the newest stamp seen
        return t - max(s.last_stamp, s.forgiven_until) < s.period - 0.5 * self.h

    def _check(self, names: tuple[str, ...], t: float, wall: float) -> str | None:
        for name in names:
            s = self.stages[name]
            if self._satisfied(s, t):
                s.waiting_since = None
                continue
            if s.waiting_since is None:
                s.waiting_since = wall
            if wall - s.waiting_since < self.timeout:
                return name
            s.waiting_since = None
            if s.silent_gave_up:
                heard = "never" if s.received == 0 else f"not for {wall - s.last_wall:.1f} s of wall time"
                where = "" if math.isnan(t) else f" at sim time {t:.3f} s"
                s.dead = (f"lockstep: {WHAT[name]}: heard {heard}, two waits of {self.timeout:g} s given up{where}; "
                          "is that node running? The simulation goes on without waiting for it")
                self.deaths.append(s.dead)
                continue
            # a message lost on the way, or a dead node: give this wait up, count it, go on
            s.gave_up += 1
            s.silent_gave_up += 1
            s.owed = 0
            if name in (CONTROLLER, DRIVER):
                s.forgiven_until = t
        return None

    def blocking_a(self, wall: float) -> str | None:
        """Before the clock of a step goes out: the stage still waited for, or None."""
        return self._check((ESTIMATOR,), math.nan, wall)

    def blocking_b(self, t: float, wall: float) -> str | None:
        """Before the next step, the clock being at t: the stage still waited for, or None."""
        return self._check((CONTROLLER, DRIVER), t, wall)

    def summary(self) -> dict[str, str]:
        out = {f"lockstep_{s.name}": ("off" if not s.active else s.dead or
                                      f"{s.received} received, {s.gave_up} given up")
               for s in self.stages.values()}
        out["lockstep_imu_samples"] = str(self.stages[ESTIMATOR].imu_samples)
        return out

    def dead(self) -> list[str]:
        """Why each stage no longer waited for is so."""
        return [s.dead for s in self.stages.values() if s.dead]
