"""Roll of the boom relative to the ground, from a left and a right ultrasonic range.

    roll_to_ground = atan2(h_left - h_right, y_left - y_right)

with h the range measured by each sensor (straight down in the boom frame, plus a mounting offset)
and y its lateral position (REP 103: y left, so y_left > y_right; positive = left tip up). Over a
flat field this is exactly the boom's roll relative to the field plane.

What the estimator does with the samples, per side:

* REP 117 codes: +Inf (no echo) and NaN (invalid) are dropouts: counted, never used. -Inf (too
  close) is counted and, when the sensor's `min_range` comes with it (the Range message's field),
  taken as a sample at min_range through the same gate: the side is at most that high, so a tip
  near the soil still steers the controller (upwards) instead of putting it in HOLD, which would
  leave the tip on the soil. Without a min_range it is a dropout. With three or more sensors and two
  measured heights besides it, such a sample is a bound on the ground line, not a point of it: it
  pulls the line only where the line of the others breaks it (`RollEstimator._fit_inner`).
* Outlier gate (a control window), per side: a constant-velocity tracker (a Kalman filter with
  white-noise acceleration of `height_acceleration`) predicts where the next sample should be, so
  a swinging boom or a gap of lost samples is not taken for an outlier: the tolerance widens with
  the time since the last accepted sample. A sample is rejected when it is further from the
  prediction than `max_step` (the hard window), or than the statistical gate
  max(gate_sigmas * sigma, gate_min_deviation). sigma is the larger of the tracker's own (its
  predicted variance plus `range_noise` squared, square-rooted) and 1.4826 times the median absolute
  deviation of the last `gate_window` accepted innovations, which grows on rough ground or crops:
  a Hampel identifier on the innovations.
* Relock: when `relock_count` samples in a row were rejected and lie on a line of their own
  (every residual within gate_min_deviation + max_step / 2), the ground really changed (a ditch, a
  ridge): the tracker restarts from them and the newest is accepted.
* The height used is the latest accepted sample, not the tracker's smoothed one (no lag). So a
  single outlier is either rejected or within max_step of a prediction made from clean samples:
  it moves height_left/right by at most max_step + the clean prediction error, and roll_to_ground
  by at most that over (y_left - y_right). The tests check this against the spread of the clean
  samples over a window.

Validity, at the time `t` of the question:

* NO_DATA: a side has never had an accepted sample (or fewer than two pairs exist, so no rate).
* STALE: a side's latest accepted sample is older than `timeout`.
* COASTING (valid): riding through a dropout or a rejection: a side's latest sample was not
  accepted, or the two sides' latest accepted samples are more than `max_pair_age` apart.
* OK: both sides fresh, accepted, and paired within `max_pair_age`.

Rates are least-squares slopes of roll_to_ground and height_mean over the pairs of the last
`rate_window` seconds (exact for a ramp, a lag of rate_window/2 for anything else).

With a boom IMU (`update_imu`), boom_roll is the IMU's absolute roll and field_slope =
boom_roll - roll_to_ground (NaN without a fresh IMU sample or without a valid estimate).
"""
from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

# the estimate and its status are BoomRoll's, in the package's one vocabulary (boom_slope.core.types)
from boom_slope.core.types import STATUS_COASTING, STATUS_NO_DATA, STATUS_OK, STATUS_STALE, RollEstimate
from boom_slope.core.types import STATUS_NAMES as STATUS_NAMES
from boom_slope.estimation.fusion import Handover, RollFusion
from boom_slope.estimation.imu import IMU_SOURCES, SOURCE_BOOM_IMU, SOURCE_RANGES, InertialChannel
from boom_slope.params import ParamSpec

ECHO_MODES = ("crop", "soil", "hybrid")
MAD_TO_SIGMA = 1.4826  # MAD of a normal distribution times this = its standard deviation
# the ground fit's scale of the heights' own scatter: the residuals of the last fits (a few seconds of
# ranges from 3 to 6 sensors), at least this many before it counts
FIT_SCATTER_WINDOW = 200
FIT_SCATTER_MIN = 30

# Lab set-up (Deprez et al. 2003): a 4 m beam with a sensor left and right of the centre. Assumed
# until the presets say: sensors 0.2 m in from the tips, y = +-1.8 m.
PARAMS: tuple[ParamSpec, ...] = (
    # The machine's own sensor positions: the same `sensors:` entries of the preset's shared section
    # that the suspension models and the simulator read, so the estimator cannot disagree with them.
    ParamSpec("sensors.left_y", 1.8, "lateral position of the left sensor in boom_link (REP 103: y left)",
              unit="m"),
    ParamSpec("sensors.right_y", -1.8, "lateral position of the right sensor in boom_link", unit="m"),
    # 2 to 6 height sensors: those between the outermost two, by id and position (each has its
    # ultrasonic_driver with sensor_id:=<id> publishing ultrasonic/<id>/range)
    ParamSpec("sensors.inner", "", "height sensors between the left and the right one, left to right, as "
              "'id:y' pairs separated by spaces or commas (y in m, REP 103), e.g. 'centre:0.0'; empty: none "
              "(two sensors)", read_only=True, constraint=lambda v: _inner_problem(v)),
    # where the tips are, for their heights over the ground line: the shared `machine:` and `sensors:`
    # entries the suspension models read (tips on the boom's reference line z = 0, sensor faces at
    # mount_z), so that the tips the estimator protects are the model's
    ParamSpec("machine.boom_half_width", 2.0, "lateral distance from the boom's centre to each tip", unit="m",
              minimum=0.01, maximum=30.0),
    ParamSpec("sensors.mount_z", -0.05, "height of the sensors' faces above the boom's reference line, on which "
              "the tips are", unit="m", minimum=-5.0, maximum=5.0),
    ParamSpec("offset_left", 0.0, "added to the left range: mounting height of the sensor face above the "
              "boom's reference line", unit="m", minimum=-2.0, maximum=2.0),
    ParamSpec("offset_right", 0.0, "added to the right range", unit="m", minimum=-2.0, maximum=2.0),
    ParamSpec("max_pair_age", 0.15, "left and right samples further apart than this do not make a fresh "
              "pair (the estimate coasts)", unit="s", minimum=0.001, maximum=10.0),
    ParamSpec("timeout", 0.5, "a side without an accepted sample for this long makes the estimate "
              "invalid (stale)", unit="s", minimum=0.01, maximum=60.0),
    ParamSpec("max_step", 0.15, "a sample further than this from the side's predicted height is rejected",
              unit="m", minimum=0.001, maximum=10.0),
    ParamSpec("gate_sigmas", 3.0, "reject samples further than this many predicted standard deviations from "
              "the prediction", minimum=0.5, maximum=100.0),
    ParamSpec("gate_min_deviation", 0.03, "never reject a sample closer than this to the prediction",
              unit="m", minimum=0.0, maximum=10.0),
    ParamSpec("range_noise", 0.01, "standard deviation of a range sample on smooth ground", unit="m",
              minimum=1e-4, maximum=1.0),
    ParamSpec("height_acceleration", 2.0, "typical (1 sigma) vertical acceleration of a sensor: boom "
              "swing and terrain", unit="m/s^2", minimum=0.01, maximum=100.0),
    ParamSpec("gate_window", 7, "recent innovations whose MAD sets the measurement noise (Hampel)",
              minimum=3, maximum=101),
    ParamSpec("relock_count", 3, "rejected samples in a row that, lying on a line, mean the ground changed",
              minimum=2, maximum=100),
    ParamSpec("rate_window", 0.3, "time span of the least-squares rate estimates", unit="s", minimum=0.01,
              maximum=10.0),
    ParamSpec("imu_timeout", 0.2, "an IMU sample older than this is not fused", unit="s", minimum=0.001,
              maximum=10.0),
    ParamSpec("echo_mode", "crop", "what a first-echo sensor over a crop follows: 'crop' the canopy top (every "
              "echo as it comes), 'soil' the ground seen through the gaps (a high percentile of the side's "
              "ranges over echo_window), 'hybrid' a blend of the two (soil_share of soil)",
              choices=("crop", "soil", "hybrid")),
    ParamSpec("echo_window", 2.0, "time span of the ranges the soil percentile is taken over", unit="s",
              minimum=0.1, maximum=60.0),
    ParamSpec("soil_percentile", 90.0, "percentile of the recent ranges taken as the soil (the longest ranges "
              "are the echoes through the gaps)", unit="%", minimum=50.0, maximum=100.0),
    ParamSpec("soil_share", 0.5, "hybrid: the soil's share of the blend", minimum=0.0, maximum=1.0),
    ParamSpec("fuse_gyro", True, "fuse a raw boom IMU's gyro into roll_to_ground (Kalman filter, "
              "boom_slope.estimation.fusion); false: roll_to_ground from the ranges alone"),
    ParamSpec("slope_rate_noise", 0.05, "how fast the ground line's slope under the boom changes unseen by "
              "the gyro (process noise density of roll to ground): larger trusts the ranges more",
              unit="rad/s/sqrt(Hz)", minimum=1e-4, maximum=10.0),
    ParamSpec("gyro_noise", 1e-3, "boom gyro's white noise density as the filter assumes it",
              unit="rad/s/sqrt(Hz)", minimum=1e-6, maximum=1.0),
    ParamSpec("gyro_bias_walk", 1e-4, "random walk of the boom gyro's bias", unit="rad/s/sqrt(s)",
              minimum=1e-7, maximum=1.0),
    ParamSpec("gyro_bias_limit", 0.05, "a boom gyro whose bias, estimated against the ranges, exceeds this is "
              "faulty (not fused again until the estimator restarts); so is one whose integrated roll parts from "
              "the ranges' over 20 s by more than this bias and a 0.5 rad change of the ground's slope explain",
              unit="rad/s", minimum=1e-3, maximum=10.0),
    ParamSpec("gyro_stuck_count", 25, "this many identical boom gyro samples in a row: the gyro is stuck (faulty)",
              minimum=3, maximum=100000),
    ParamSpec("fallback_tau", 0.5, "when the gyro leaves the estimate, the difference to the ranges' roll "
              "fades with this time constant (no jump)", unit="s", minimum=0.01, maximum=60.0),
    # 4 s: the lateral acceleration of the IMU's mounting point (the tractor rocking on its tyres at 1-3 Hz,
    # a turn's centripetal pull) tilts the apparent gravity, and a longer tau lets less of it in; but the
    # gyro's bias offsets the roll by bias x tau, which beyond 4 s costs more than it saves
    # (`study_estimation.py --only gravity`: frame roll error on lab_cable's hill_drive 21.6 mrad at 1 s,
    # 9.8 at 4 s, 10.5 at 8 s; the boom's 18.0, 7.7, 12.3). With the frame IMU's lever arm taken out
    # (below) the frame's is 0.65, 1.02, 2.50 at 1, 2, 4 s, but on turn_on_slope 19.9, 18.9, 16.7 (a
    # turn's pull, which no tau removes; `--only lever`): 4 s stays, for the turns and for the boom
    ParamSpec("imu_gravity_tau", 4.0, "time constant pulling a raw IMU's integrated roll rate towards its "
              "accelerometer's gravity direction (complementary filter)", unit="s", minimum=0.01, maximum=100.0),
    # Where the frame IMU sits from the axis the frame rolls about, so that its accelerometer's share
    # of that rolling (the tangential and centripetal acceleration of its mounting point, from its own
    # gyro) is taken out before the gravity direction is read: a frame IMU 1.5 m above a tractor
    # rocking on its tyres reads a roll 6x the true one at 1 Hz. From the shared `machine:` and `imu:`
    # entries the simulator's IMU reads. `study_estimation.py --only lever`: the frame roll's error on
    # lab_cable's hill_drive 9.8 -> 2.5 mrad
    ParamSpec("machine.frame_height", 1.5, "height of the boom's pivot point on the frame above the ground",
              unit="m", minimum=0.0, maximum=20.0),
    ParamSpec("imu.frame_mount", [0.0, 0.0], "the frame IMU's position [y, z] from the boom's pivot point on "
              "the frame, frame axes", unit="m", constraint=lambda v: _pair_problem(v)),
    ParamSpec("frame_roll_axis_height", 0.0, "height above the ground of the axis the frame rolls about "
              "(0: a tractor or trailer rocking on its tyres)", unit="m", minimum=-5.0, maximum=20.0),
    ParamSpec("frame_imu_lever_arm", True, "take the frame IMU's own rolling about that axis (its mounting "
              "point's tangential and centripetal acceleration, from its gyro) out of its accelerometer; "
              "false: its accelerometer as it reads"),
)
# parameter name -> RollEstimatorConfig field, where they differ
PARAM_FIELDS = {"sensors.left_y": "y_left", "sensors.right_y": "y_right", "machine.boom_half_width": "half_width",
                "sensors.mount_z": "mount_z", "sensors.inner": "inner_sensors", "machine.frame_height": "frame_height",
                "imu.frame_mount": "frame_imu_mount"}


def _pair_problem(value) -> str | None:
    if len(value) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
        return f"{list(value)!r} is not [y, z] in metres"
    return None


def parse_inner_sensors(text: str) -> tuple[tuple[str, float], ...]:
    """'centre:0.0, b:-0.9' -> (('centre', 0.0), ('b', -0.9)); ValueError naming what is wrong."""
    out = []
    for item in text.replace(",", " ").split():
        sensor_id, sep, y = item.partition(":")
        if not sep or not sensor_id:
            raise ValueError(f"sensors.inner: {item!r} is not 'id:y' (e.g. 'centre:0.0')")
        if not (sensor_id.isascii() and sensor_id.replace("_", "a").isalnum() and sensor_id[0].isalpha()
                and sensor_id == sensor_id.lower()):
            raise ValueError(f"sensors.inner: sensor id {sensor_id!r} is not a lower-case name token")
        try:
            value = float(y)
        except ValueError:
            raise ValueError(f"sensors.inner: the position of {sensor_id!r}, {y!r}, is not a number in m") from None
        if not math.isfinite(value):
            raise ValueError(f"sensors.inner: the position of {sensor_id!r} must be finite, got {y!r}")
        out.append((sensor_id, value))
    return tuple(out)


def _inner_problem(text: str) -> str | None:
    try:
        parse_inner_sensors(text)
    except ValueError as exc:
        return str(exc)
    return None


@dataclass(frozen=True)
class RollEstimatorConfig:
    y_left: float = 1.8
    y_right: float = -1.8
    half_width: float = 2.0
    mount_z: float = -0.05
    offset_left: float = 0.0
    offset_right: float = 0.0
    max_pair_age: float = 0.15
    timeout: float = 0.5
    max_step: float = 0.15
    gate_sigmas: float = 3.0
    gate_min_deviation: float = 0.03
    range_noise: float = 0.01
    height_acceleration: float = 2.0
    gate_window: int = 7
    relock_count: int = 3
    rate_window: float = 0.3
    imu_timeout: float = 0.2
    imu_gravity_tau: float = 4.0
    echo_mode: str = "crop"
    echo_window: float = 2.0
    soil_percentile: float = 90.0
    soil_share: float = 0.5
    fuse_gyro: bool = True
    slope_rate_noise: float = 0.05
    gyro_noise: float = 1e-3
    gyro_bias_walk: float = 1e-4
    gyro_bias_limit: float = 0.05
    gyro_stuck_count: int = 25
    fallback_tau: float = 0.5
    frame_height: float = 1.5
    frame_imu_mount: tuple[float, float] = (0.0, 0.0)
    frame_roll_axis_height: float = 0.0
    frame_imu_lever_arm: bool = True
    # height sensors between the outermost two (2 to 6 in all): (id, lateral position y), left to right
    inner_sensors: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        reason = check_config(self)
        if reason:
            raise ValueError(reason)

    @property
    def baseline(self) -> float:
        return self.y_left - self.y_right

    @property
    def frame_imu_lever(self) -> tuple[float, float]:
        """The frame IMU's position [y, z] from the frame's roll axis (m, frame axes); (0, 0) when its
        lever arm is not taken out."""
        if not self.frame_imu_lever_arm:
            return (0.0, 0.0)
        y, z = self.frame_imu_mount
        return (y, self.frame_height - self.frame_roll_axis_height + z)

    @classmethod
    def from_params(cls, values: dict[str, Any]) -> RollEstimatorConfig:
        names = cls.__dataclass_fields__
        renamed = {PARAM_FIELDS.get(k, k): v for k, v in values.items()}
        if isinstance(renamed.get("inner_sensors"), str):
            renamed["inner_sensors"] = parse_inner_sensors(renamed["inner_sensors"])
        if "frame_imu_mount" in renamed:
            renamed["frame_imu_mount"] = tuple(float(v) for v in renamed["frame_imu_mount"])
        return cls(**{k: v for k, v in renamed.items() if k in names})


def check_config(config: RollEstimatorConfig) -> str | None:
    if not config.y_left > config.y_right:
        return (f"sensors.left_y ({config.y_left} m) must be left of sensors.right_y ({config.y_right} m): "
                "REP 103 has y pointing left")
    if config.max_pair_age > config.timeout:
        return f"max_pair_age ({config.max_pair_age} s) must not exceed timeout ({config.timeout} s)"
    if len(config.inner_sensors) > 4:
        return f"at most 6 height sensors, got {2 + len(config.inner_sensors)}"
    ys = [config.y_left, *(y for _, y in config.inner_sensors), config.y_right]
    if any(not a > b for a, b in itertools.pairwise(ys)):
        return f"the height sensors must be listed left to right (y decreasing), got y = {ys}"
    ids = ["left", *(i for i, _ in config.inner_sensors), "right"]
    if len(set(ids)) != len(ids):
        return f"the height sensors' ids must be unique, got {ids}"
    if config.echo_mode not in ECHO_MODES:
        return f"echo_mode must be one of {', '.join(ECHO_MODES)}, got {config.echo_mode!r}"
    if config.gate_window < 3:
        return f"gate_window must be at least 3 samples, got {config.gate_window}"
    if config.relock_count < 2:
        return f"relock_count must be at least 2 samples, got {config.relock_count}"
    for name in ("max_pair_age", "timeout", "max_step", "rate_window", "imu_timeout", "range_noise",
                 "height_acceleration", "imu_gravity_tau"):
        if not getattr(config, name) > 0:
            return f"{name} must be > 0, got {getattr(config, name)!r}"
    return None


def tip_heights(config: RollEstimatorConfig, height_left: float, height_right: float) -> tuple[float, float]:
    """Heights of the left and right tip over the ground line through the two sensors' heights (boom
    frame, small roll to ground): the line's height at y = +-half_width, plus the tips' height above the
    sensor faces (-mount_z)."""
    slope = (height_left - height_right) / config.baseline
    return line_tip_heights(config, slope, height_right - slope * config.y_right)


def line_tip_heights(config: RollEstimatorConfig, slope: float, intercept: float) -> tuple[float, float]:
    """Heights of the left and right tip over the ground line h = intercept + slope y of the sensors'
    heights (as `tip_heights`)."""
    rise = -config.mount_z
    w = config.half_width
    return intercept + slope * w + rise, intercept - slope * w + rise


def ground_fit(points: dict[str, tuple[float, float]], min_deviation: float,
               scatter: float = 0.0) -> tuple[float, dict, float]:
    """Robust weighted least-squares line h = a + b y through the sensors' (y, height) points.

    Worst first, while more than three points' worth of weight remains: each point not yet judged is
    measured against the weighted line of the others (leave one out: an outlier cannot hide by pulling
    the line towards itself), its residual over the tolerance max(min_deviation, 3 x 1.4826 x the
    others' median absolute residual, 3 x `scatter` x sqrt(1 + leverage)); the worst with a ratio above
    1 is judged: its weight falls from 1 at ratio 1 to 0 at ratio 2 (`outlier_weight`) and the others
    are measured again. A false echo on one sensor (far beyond the tolerance) leaves the line exactly;
    a sensor whose residual wanders about the tolerance, as a crop's texture makes them do, fades in
    and out of the line instead of stepping it by its whole weight. `scatter` [m]: the heights' own
    scatter about the ground line as seen over recent fits (a crop's texture under first-echo sensors,
    a rough soil), so that what every sensor sees all the time is not taken for one sensor's outlier.
    Returns (slope b, {id: in the line (weight > 0)}, RMS residual of the points in the line); the
    weights themselves: `ground_fit_weights`."""
    slope, weights, rms = ground_fit_weights(points, min_deviation, scatter)
    return slope, {i: w > 0.0 for i, w in weights.items()}, rms


def outlier_weight(ratio: float) -> float:
    """A point's weight in the ground line from its residual over the tolerance: 1 up to 1, a
    biweight-shaped fall to 0 at 2 (continuous with a continuous derivative at both ends)."""
    if ratio <= 1.0:
        return 1.0
    if ratio >= 2.0:
        return 0.0
    x = ratio - 1.0
    return (1.0 - x * x) ** 2


def _weighted_line(points: dict[str, tuple[float, float]], weights: dict[str, float]) -> tuple[float, float]:
    """Weighted least-squares (slope, intercept) through the points with weight > 0."""
    total = sum(weights.values())
    my = sum(w * points[i][0] for i, w in weights.items()) / total
    mh = sum(w * points[i][1] for i, w in weights.items()) / total
    syy = sum(w * (points[i][0] - my) ** 2 for i, w in weights.items())
    b = sum(w * (points[i][0] - my) * (points[i][1] - mh) for i, w in weights.items()) / syy
    return b, mh - b * my


def ground_fit_weights(points: dict[str, tuple[float, float]], min_deviation: float,
                       scatter: float = 0.0, prior: dict[str, float] | None = None
                       ) -> tuple[float, dict[str, float], float]:
    """`ground_fit` with each point's weight in the line (0 to 1): (slope, {id: weight}, RMS
    residual of the points with weight > 0). `prior` (0 to 1, default 1): each point's weight
    before the outlier test (e.g. less for an older height; bench/study_estimation.py tries that),
    multiplied by what the test leaves of it."""
    prior = prior or {}
    factors = dict.fromkeys(points, 1.0)  # what the outlier test leaves of each point
    weights = {i: prior.get(i, 1.0) for i in points}
    judged: set[str] = set()
    while sum(factors.values()) > 3.0 + 1e-12:
        worst, worst_ratio = None, 1.0
        for i in points:
            if i in judged:
                continue
            others = {j: w for j, w in weights.items() if j != i and w > 0.0}
            b, a = _weighted_line(points, others)
            r = abs(points[i][1] - (a + b * points[i][0]))
            spread = _median([abs(points[j][1] - (a + b * points[j][0])) for j in others])
            # the others' line is itself uncertain where it is extrapolated: a point's residual
            # against it has the heights' scatter times sqrt(1 + leverage) (an outer sensor's: 1.6x)
            total = sum(others.values())
            my = sum(w * points[j][0] for j, w in others.items()) / total
            leverage = 1.0 / total + (points[i][0] - my) ** 2 / sum(
                w * (points[j][0] - my) ** 2 for j, w in others.items())
            ratio = r / max(min_deviation, 3.0 * MAD_TO_SIGMA * spread,
                            3.0 * scatter * math.sqrt(1.0 + leverage))
            if ratio > worst_ratio:
                worst, worst_ratio = i, ratio
        if worst is None:
            break
        judged.add(worst)
        # never below three points' worth of weight (a line through fewer is no robust fit)
        rest = sum(f for j, f in factors.items() if j != worst)
        factors[worst] = max(outlier_weight(worst_ratio), min(1.0, 3.0 - rest))
        weights[worst] = prior.get(worst, 1.0) * factors[worst]
    inside = {i: w for i, w in weights.items() if w > 0.0}
    b, a = _weighted_line(points, inside)
    residuals = [points[i][1] - (a + b * points[i][0]) for i in inside]
    rms = math.sqrt(sum(r * r for r in residuals) / len(residuals))
    return b, weights, rms


def validate(values: dict[str, Any]) -> str | None:
    """Cross-parameter check of the node's parameters (reason to refuse, or None)."""
    try:
        RollEstimatorConfig.from_params(values)
    except (ValueError, TypeError) as exc:
        return str(exc)
    return None


def _median(values: list[float]) -> float:
    s = sorted(values)
    n = len(s)
    mid = n // 2
    return s[mid] if n % 2 else 0.5 * (s[mid - 1] + s[mid])


@dataclass
class SideCounters:
    accepted: int = 0
    rejected: int = 0
    relocks: int = 0
    no_echo: int = 0
    too_close: int = 0
    invalid: int = 0
    out_of_order: int = 0


def robust_line(points: list[tuple[float, float]]) -> tuple[float, float, float]:
    """Theil-Sen line through (t, h) points: (slope, value at t_ref, t_ref = the newest t)."""
    slopes = [(h2 - h1) / (t2 - t1) for i, (t1, h1) in enumerate(points) for t2, h2 in points[i + 1:]
              if t2 != t1]
    slope = _median(slopes) if slopes else 0.0
    t_ref = points[-1][0]
    level = _median([h - slope * (t - t_ref) for t, h in points])
    return slope, level, t_ref


INITIAL_RATE_SIGMA = 1.0  # m/s: what the tracker assumes about a side's height rate before it knows


class SideFilter:
    """Outlier gate (a constant-velocity tracker) and the latest accepted sample of one sensor."""

    def __init__(self, config: RollEstimatorConfig, offset: float):
        self.config = config
        self.offset = offset
        self.candidates: deque[tuple[float, float]] = deque(maxlen=config.relock_count)  # rejected run
        self.innovations: deque[float] = deque(maxlen=config.gate_window)
        self.counters = SideCounters()
        self.height: float | None = None  # latest accepted
        self.stamp: float | None = None  # its time
        self.last_input: float | None = None  # time of the latest sample of any kind
        self.last_accepted = False  # was the latest sample accepted?
        # the latest accepted height is an upper bound (a -Inf taken at min_range), not a measurement
        self.bound = False
        self._x = (0.0, 0.0)  # tracker state: height, rate
        self._p = (0.0, 0.0, 0.0)  # covariance: var h, cov, var rate
        self._t: float | None = None

    def _restart(self, height: float, rate: float, t: float) -> None:
        self._x = (height, rate)
        self._p = (self.config.range_noise ** 2, 0.0, INITIAL_RATE_SIGMA ** 2)
        self._t = t
        self.innovations.clear()

    def predict(self, t: float) -> tuple[float, float, tuple[float, float, float]]:
        """Predicted height, rate and covariance at `t`."""
        dt = max(0.0, t - self._t)
        h, v = self._x
        phh, phv, pvv = self._p
        qa = self.config.height_acceleration ** 2
        phh_ = phh + 2 * dt * phv + dt * dt * pvv + qa * dt ** 4 / 4
        phv_ = phv + dt * pvv + qa * dt ** 3 / 2
        pvv_ = pvv + qa * dt * dt
        return h + v * dt, v, (phh_, phv_, pvv_)

    def robust_sigma(self) -> float:
        """1.4826 MAD of the recent innovations: how far off the predictions have been (Hampel scale)."""
        if len(self.innovations) < 3:
            return 0.0
        return MAD_TO_SIGMA * _median([abs(x) for x in self.innovations])

    def _relock(self) -> bool:
        cfg = self.config
        run = list(self.candidates)
        if len(run) < cfg.relock_count:
            return False
        slope, level, t_ref = robust_line(run)
        limit = cfg.gate_min_deviation + 0.5 * cfg.max_step
        if all(abs(h - (level + slope * (ti - t_ref))) <= limit for ti, h in run):
            self._restart(level, slope, t_ref)
            return True
        return False

    def update(self, range_m: float, stamp: float, min_range: float | None = None) -> bool:
        """Returns True when the sample was accepted. `min_range`: the sensor's, for a -Inf."""
        c = self.counters
        if self.last_input is not None and stamp < self.last_input:
            c.out_of_order += 1  # an old sample must not replace a newer one
            return False
        self.last_input = stamp
        self.last_accepted = False
        if math.isnan(range_m):
            c.invalid += 1
            return False
        if range_m == math.inf:
            c.no_echo += 1
            return False
        bound = range_m == -math.inf
        if bound:
            c.too_close += 1
            if min_range is None or not math.isfinite(min_range):
                return False
            range_m = min_range  # an upper bound of the range, the best value there is
        height = range_m + self.offset
        cfg = self.config
        if self._t is None:
            self._restart(height, 0.0, stamp)
        else:
            h_pred, v_pred, (phh, phv, pvv) = self.predict(stamp)
            s = phh + cfg.range_noise ** 2
            innovation = height - h_pred
            sigma = max(math.sqrt(s), self.robust_sigma())
            gate = min(cfg.max_step, max(cfg.gate_sigmas * sigma, cfg.gate_min_deviation))
            if abs(innovation) <= gate:
                self.candidates.clear()
                k_h, k_v = phh / s, phv / s
                self._x = (h_pred + k_h * innovation, v_pred + k_v * innovation)
                self._p = ((1 - k_h) * phh, (1 - k_h) * phv, pvv - k_v * phv)
                self._t = stamp
                self.innovations.append(innovation)
            else:
                self.candidates.append((stamp, height))
                if not self._relock():
                    c.rejected += 1
                    return False
                c.relocks += 1
                self.candidates.clear()
        c.accepted += 1
        self.height, self.stamp = height, stamp
        self.last_accepted = True
        self.bound = bound
        return True


def _slope(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t, value) points (t relative to the newest, for conditioning)."""
    t_ref = points[-1][0]
    n = len(points)
    # sum() of lists rather than of generators: the same additions in the same order (sum() is
    # compensated on Python >= 3.12, so it stays sum()), fewer interpreter frames
    dt = [p[0] - t_ref for p in points]
    mean_t = sum(dt) / n
    mean_v = sum([p[1] for p in points]) / n
    dt = [x - mean_t for x in dt]
    stt = sum([x ** 2 for x in dt])
    if stt <= 0.0:
        return 0.0
    return sum([x * (p[1] - mean_v) for x, p in zip(dt, points)]) / stt


class EchoSelector:
    """One side's echo mode (RollEstimatorConfig.echo_mode): the range the side's filter gets.

    'crop' passes every range (a first-echo sensor over a crop sees mostly the canopy top); 'soil'
    gives the `soil_percentile` of the finite ranges of the last `echo_window` seconds (the longest
    ranges are the pings that went through the gaps to the ground: it lags by up to the window);
    'hybrid' blends the two, `soil_share` of soil. REP 117 codes pass unchanged."""

    def __init__(self, config: RollEstimatorConfig):
        self.mode = config.echo_mode
        self.window = config.echo_window
        self.fraction = config.soil_percentile / 100.0
        self.share = config.soil_share
        self.recent: deque[tuple[float, float]] = deque()

    def select(self, range_m: float, stamp: float) -> float:
        if self.mode == "crop" or not math.isfinite(range_m):
            return range_m
        recent = self.recent
        recent.append((stamp, range_m))
        while recent[0][0] < stamp - self.window:
            recent.popleft()
        values = sorted(v for _, v in recent)
        # the percentile, linear between order statistics
        x = self.fraction * (len(values) - 1)
        i = int(x)
        soil = values[i] if i + 1 >= len(values) else values[i] + (x - i) * (values[i + 1] - values[i])
        if self.mode == "soil":
            return soil
        return self.share * soil + (1.0 - self.share) * range_m


class RollEstimator:
    """`update(side, range_m, stamp)` per range sample, `update_imu(roll, stamp)` per IMU sample,
    `estimate(t)` whenever an answer is needed. Pure and deterministic: time is an argument."""

    def __init__(self, config: RollEstimatorConfig | None = None):
        self.config = config or RollEstimatorConfig()
        self.sides = {
            "left": SideFilter(self.config, self.config.offset_left),
            "right": SideFilter(self.config, self.config.offset_right),
        }
        # sensors between the two outermost (their heights enter the robust ground fit, `ground_fit`)
        self.inner = {sensor_id: SideFilter(self.config, 0.0) for sensor_id, _ in self.config.inner_sensors}
        self.sides.update(self.inner)
        self.positions = {"left": self.config.y_left, **dict(self.config.inner_sensors), "right": self.config.y_right}
        # roll to ground, used, RMS residual, the line's height at y = 0
        self._fit: tuple[float, dict[str, bool], float, float] = (math.nan, {}, 0.0, math.nan)
        self._fit_version = -1
        # the used sensors' residuals about the fitted line over the last fits: the heights' own
        # scatter (a crop's texture), the fit's scale for what is an outlier (`ground_fit`)
        self._fit_residuals: deque[float] = deque(maxlen=FIT_SCATTER_WINDOW)
        self.echo = {side: EchoSelector(self.config) for side in self.sides}
        self._pairs: deque[tuple[float, float, float]] = deque()  # (stamp, roll, mean height)
        self._imu: tuple[float, float] | None = None  # (stamp, boom roll)
        self._newest_imu = -math.inf  # stamp of the newest IMU sample taken (the estimate's stamp, with the ranges')
        # raw IMUs (gyro + accelerometer): the boom's and the frame's
        levers = {"frame": self.config.frame_imu_lever}
        self.inertial = {name: InertialChannel(self.config.imu_gravity_tau, levers.get(name, (0.0, 0.0)))
                         for name in IMU_SOURCES}
        cfg = self.config
        self.fusion = RollFusion(cfg.slope_rate_noise, cfg.gyro_noise, cfg.gyro_bias_walk, bias_limit=cfg.gyro_bias_limit,
                                 stuck_count=cfg.gyro_stuck_count)
        self.handover = Handover(cfg.fallback_tau)
        self._fusing = False  # was the last estimate fused?
        self._fusion_innovations: deque[float] = deque(maxlen=15)
        self._range_roll_sigma = math.sqrt(2.0) * cfg.range_noise / cfg.baseline
        # What estimate(t) returns depends on t only through staleness and the IMU's freshness: the
        # answer is kept for the inputs seen so far (`_version` counts them) and those two flags.
        self._version = 0
        self._rates_version = -1
        self._rates = (0.0, 0.0)
        self._answer_key: tuple | None = None
        self._answer: RollEstimate | None = None

    def update(self, side: str, range_m: float, stamp: float, min_range: float | None = None) -> bool:
        """A range sample (metres, or a REP 117 code) of side 'left' or 'right' taken at `stamp`;
        `min_range` is the sensor's (sensor_msgs/Range.min_range), what a -Inf (too close) stands
        for. Returns True when it was accepted."""
        try:
            filt = self.sides[side]
        except KeyError:
            raise ValueError(f"side must be one of {', '.join(map(repr, self.sides))}, got {side!r}") from None
        self._version += 1  # even a refused sample changes counters and freshness
        range_m = self.echo[side].select(float(range_m), float(stamp))
        accepted = filt.update(range_m, float(stamp), min_range)
        if accepted:
            self._add_pair()
            self._fusion_update()
        return accepted

    def update_imu(self, boom_roll: float, stamp: float) -> None:
        """Absolute roll of the boom [rad] (REP 103, gravity as reference) at `stamp`."""
        if math.isfinite(boom_roll) and (self._imu is None or stamp >= self._imu[0]):
            self._imu = (float(stamp), float(boom_roll))
            self._newest_imu = max(self._newest_imu, float(stamp))
            self._version += 1

    def update_inertial(self, which: str, gyro_x: float, accel_y: float, accel_z: float, stamp: float) -> bool:
        """A raw IMU sample of the 'boom' or the 'frame' IMU at `stamp`: roll rate about x [rad/s] and
        the accelerometer's y and z [m/s^2] (REP 103/145 body axes). Returns True when accepted."""
        try:
            channel = self.inertial[which]
        except KeyError:
            raise ValueError(f"IMU must be one of {', '.join(IMU_SOURCES)}, got {which!r}") from None
        self._version += 1
        accepted = channel.update(float(gyro_x), float(accel_y), float(accel_z), float(stamp))
        if accepted:
            self._newest_imu = max(self._newest_imu, float(stamp))
        if accepted and which == "boom" and self.config.fuse_gyro:
            self._fuse_gyro(float(gyro_x), float(stamp))
        return accepted

    def _fuse_gyro(self, gyro: float, stamp: float) -> None:
        fusion = self.fusion
        fusion.check_stuck(gyro)
        if fusion.fault is not None:
            return
        if fusion.started and stamp - fusion.stamp > self.config.imu_timeout:
            fusion.reset()  # a gap in the gyro: start again from the present estimate
        if not fusion.started:
            raw = self._raw_roll()
            if raw is None:
                return
            # from the value the estimate has now (the ranges' plus what is left of a handover): no jump
            fusion.start(raw + self.handover.value(stamp), stamp, self._range_roll_sigma)
            self._fusion_innovations.clear()
            return
        fusion.predict(gyro, stamp)

    def _raw_roll(self) -> float | None:
        left, right = self.sides["left"], self.sides["right"]
        if left.height is None or right.height is None:
            return None
        return self._ground_roll()

    def _ground_roll(self) -> float:
        """Roll to ground of the ground line: through the two sensors' heights, or with more sensors
        the robust fit (`ground_fit`) of the fresh ones."""
        left, right = self.sides["left"], self.sides["right"]
        if not self.inner:
            return math.atan2(left.height - right.height, self.config.baseline)
        if self._fit_version != self._version:
            self._fit = self._fit_inner()
            self._fit_version = self._version
        return self._fit[0]

    def _fit_inner(self) -> tuple[float, dict, float, float]:
        cfg = self.config
        newest = max(f.stamp for f in self.sides.values() if f.stamp is not None)
        # a sensor stays in the line with its last height until it times out, as the outer pair
        # coasts through a dropout: a missing or rejected sample does not switch the set of points
        # (each switch would step the line by the sensors' own scatter times the change of weights)
        fresh = {sid: (self.positions[sid], f.height) for sid, f in self.sides.items()
                 if f.height is not None and newest - f.stamp <= cfg.timeout}
        if len(fresh) < 2:  # the outermost two, whatever their age (they exist: checked by the caller)
            fresh = {sid: (self.positions[sid], self.sides[sid].height) for sid in ("left", "right")}
        scatter = self._fit_scatter()
        bounds = [i for i in fresh if self.sides[i].bound]
        measured = {i: p for i, p in fresh.items() if i not in bounds}
        points, fit = fresh, None
        if bounds and len(measured) >= 2:
            # A too-close reading (-Inf, taken at min_range) says only that the ground there is nearer
            # than that: with two measured heights to define the line it is a bound on the line, not a
            # point of it (a censored sample). It is left out while the line of the measured heights
            # keeps it, and is a point of the line where that line breaks it (the others say it should
            # read beyond min_range: a ridge under it). No step either way: at the switch the bound lies
            # on the line. A tip on the soil then tilts the line as far as the other sensors see.
            fit = ground_fit_weights(measured, cfg.gate_min_deviation, scatter)
            b, weights = fit[:2]
            a = _weighted_line(measured, {i: w for i, w in weights.items() if w > 0.0})[1]
            points = {i: p for i, p in fresh.items() if i not in bounds or a + b * p[0] > p[1]}
            if len(points) > len(measured):  # a bound taken in: the line again, with it
                fit = None
        slope, weights, residual = fit or ground_fit_weights(points, cfg.gate_min_deviation, scatter)
        intercept = _weighted_line(points, {i: w for i, w in weights.items() if w > 0.0})[1]
        used = {i: weights.get(i, 0.0) > 0.0 for i in fresh}
        # the scatter's record: the measured points not judged outliers (within their tolerance: weight 1)
        self._record_fit_residuals(points, [i for i, w in weights.items() if w == 1.0 and i not in bounds], slope)
        return math.atan(slope), used, residual, intercept

    def _fit_scatter(self) -> float:
        """The sensors' scatter about the ground line (m, robust), 0 until enough fits are recorded."""
        if len(self._fit_residuals) < FIT_SCATTER_MIN:
            return 0.0
        return MAD_TO_SIGMA * _median([abs(r) for r in self._fit_residuals])

    def _record_fit_residuals(self, points: dict, ids: list, slope: float) -> None:
        """Record the residuals of the points `ids` (sensor -> (y, height)) about their line of `slope`."""
        if len(ids) > 2:
            # residuals of n points about their own line are shrunk by about (n - 2) / n in variance
            mean_y = sum(points[i][0] for i in ids) / len(ids)
            mean_h = sum(points[i][1] for i in ids) / len(ids)
            inflate = math.sqrt(len(ids) / (len(ids) - 2))
            self._fit_residuals.extend(inflate * (points[i][1] - mean_h - slope * (points[i][0] - mean_y))
                                       for i in ids)

    def _fusion_update(self) -> None:
        """A new pair of ranges corrects the fused roll (measured at the mean of its two stamps)."""
        fusion = self.fusion
        if not fusion.started or fusion.fault is not None:
            return
        left, right = self.sides["left"], self.sides["right"]
        z = self._ground_roll()
        t_z = 0.5 * (left.stamp + right.stamp)
        recent = self._fusion_innovations
        sigma = self._range_roll_sigma
        if len(recent) >= 5:  # the ground's and the crop's own roughness: what the ranges really scatter by
            # (capped: a faulty gyro's growing innovations must not buy it the ranges' silence)
            sigma = min(max(sigma, MAD_TO_SIGMA * _median([abs(x) for x in recent])), 5.0 * self._range_roll_sigma)
        recent.append(fusion.update(z, t_z, sigma))

    def _inertial_fields(self, t: float) -> dict:
        """The IMU fields of the estimate at `t` and the sources bits of the fresh IMUs."""
        nan = math.nan
        timeout = self.config.imu_timeout
        boom, frame = self.inertial["boom"], self.inertial["frame"]
        out: dict[str, Any] = {"sources": 0, "boom_roll_rate": nan, "frame_roll": nan, "frame_roll_rate": nan,
               "inertial_boom_roll": nan}
        if boom.fresh(t, timeout):
            out["sources"] |= IMU_SOURCES["boom"]
            out["boom_roll_rate"] = boom.rate
            out["inertial_boom_roll"] = boom.roll
        if frame.fresh(t, timeout):
            out["sources"] |= IMU_SOURCES["frame"]
            out["frame_roll"] = frame.roll
            out["frame_roll_rate"] = frame.rate
        return out

    def _add_pair(self) -> None:
        left, right = self.sides["left"], self.sides["right"]
        if left.height is None or right.height is None:
            return
        stamp = max(left.stamp, right.stamp)
        roll = self._ground_roll()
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
        inertial = self._inertial_fields(t)
        raw_boom_roll = inertial.pop("inertial_boom_roll")
        if not imu_fresh and raw_boom_roll == raw_boom_roll:  # a raw boom IMU's roll when no fused one
            imu_fresh, boom_roll = True, raw_boom_roll
        rejected = (left.counters.rejected, right.counters.rejected)
        if left.height is None or right.height is None or len(self._pairs) < 2:
            stamp = max((s.stamp for s in (left, right) if s.stamp is not None), default=-math.inf)
            stamp = t if stamp == -math.inf and self._newest_imu == -math.inf else max(stamp, self._newest_imu)
            return RollEstimate(
                stamp=stamp,
                valid=False, status=STATUS_NO_DATA, roll_to_ground=nan, roll_to_ground_rate=nan,
                height_left=nan if left.height is None else left.height,
                height_right=nan if right.height is None else right.height,
                height_difference=nan, height_mean=nan, height_rate=nan,
                age_left=nan if left.stamp is None else stamp - left.stamp,
                age_right=nan if right.stamp is None else stamp - right.stamp,
                rejected_left=rejected[0], rejected_right=rejected[1],
                imu_fused=imu_fresh, boom_roll=boom_roll, field_slope=nan, **inertial)
        # the newest sample taken, of any source: monotonic, so an estimate published on an IMU sample
        # is stamped with it and one falling back to the ranges does not go back in time
        stamp = max(left.stamp, right.stamp, self._newest_imu)
        stale = t - left.stamp > cfg.timeout or t - right.stamp > cfg.timeout
        fused = (not stale and cfg.fuse_gyro and bool(inertial["sources"] & SOURCE_BOOM_IMU)
                 and self.fusion.started and self.fusion.fault is None)
        if self._fusing and not fused and not stale:  # the gyro left: fade from its last value
            raw = self._raw_roll()
            self.handover.begin(self.fusion.roll - raw, t)
            self._version += 1
        self._fusing = fused
        handing_over = not fused and self.handover.t0 is not None and t - self.handover.t0 < 10 * cfg.fallback_tau
        key = (self._version, stale, imu_fresh, inertial["sources"], t if handing_over else None)
        if key == self._answer_key:
            return self._answer
        if stale:
            status = STATUS_STALE
        elif (abs(left.stamp - right.stamp) > cfg.max_pair_age or not left.last_accepted
              or not right.last_accepted):
            status = STATUS_COASTING
        else:
            status = STATUS_OK
        valid = not stale
        if valid:
            inertial["sources"] |= SOURCE_RANGES
            roll = self._ground_roll()
            roll_rate, height_rate = self._pair_rates()
            difference = left.height - right.height
            mean = 0.5 * (left.height + right.height)
            if self.inner:  # the tips over the fitted ground line (a bound's own height is not on it)
                tip_left, tip_right = line_tip_heights(cfg, math.tan(self._fit[0]), self._fit[3])
            else:
                tip_left, tip_right = tip_heights(cfg, left.height, right.height)
            if fused:
                # the gyro's fast roll about the ranges' slow ground line: the tips turn with the boom
                turn = math.tan(self.fusion.roll) - math.tan(roll)
                tip_left, tip_right = tip_left + cfg.half_width * turn, tip_right - cfg.half_width * turn
                roll, roll_rate = self.fusion.roll, self.fusion.rate
            elif handing_over:
                roll += self.handover.value(t)
            if not fused:
                inertial["sources"] &= ~SOURCE_BOOM_IMU
        else:
            roll = roll_rate = height_rate = difference = mean = tip_left = tip_right = nan
        answer = RollEstimate(
            stamp=stamp, valid=valid, status=status, roll_to_ground=roll, roll_to_ground_rate=roll_rate,
            height_left=left.height, height_right=right.height, height_difference=difference,
            height_mean=mean, height_rate=height_rate, age_left=stamp - left.stamp,
            age_right=stamp - right.stamp, rejected_left=rejected[0], rejected_right=rejected[1],
            imu_fused=imu_fresh, boom_roll=boom_roll,
            field_slope=boom_roll - roll if (imu_fresh and valid) else nan,
            tip_height_left=tip_left, tip_height_right=tip_right, **inertial, **self._sensor_fields())
        self._answer_key, self._answer = key, answer
        return answer

    def _sensor_fields(self) -> dict:
        """BoomRoll's per-sensor arrays, left to right."""
        ids = tuple(self.positions)
        heights = tuple(math.nan if self.sides[i].height is None else self.sides[i].height for i in ids)
        if self.inner:
            self._ground_roll()
            used = tuple(self._fit[1].get(i, False) for i in ids)
            residual = self._fit[2]
        else:
            used = tuple(self.sides[i].height is not None for i in ids)
            residual = 0.0
        return {"sensor_ids": ids, "sensor_y": tuple(self.positions[i] for i in ids), "sensor_heights": heights,
                "sensor_used": used, "ground_fit_residual": residual}

    def _pair_rates(self) -> tuple[float, float]:
        """Least-squares rates of roll_to_ground and height_mean over the last rate_window of pairs
        (recomputed only when a sample came in)."""
        if self._rates_version != self._version:
            pairs = self._pairs
            horizon = pairs[-1][0] - self.config.rate_window
            recent = [p for p in pairs if p[0] >= horizon]
            if len(recent) < 2:
                recent = list(pairs)[-2:]
            self._rates = (_slope([(p[0], p[1]) for p in recent]), _slope([(p[0], p[2]) for p in recent]))
            self._rates_version = self._version
        return self._rates

    def counters(self) -> dict[str, dict[str, int]]:
        return {side: dict(f.counters.__dict__) for side, f in self.sides.items()}

    def silent_sensors(self, t: float) -> dict[str, float]:
        """The height sensors without an accepted sample within `timeout` at t: id -> seconds since
        their last one (inf: none yet), left to right. An outer one makes the estimate stale; an
        inner one is left out of the ground fit, and the estimate goes on from the others."""
        timeout = self.config.timeout
        silent = {}
        for sensor_id in self.positions:
            stamp = self.sides[sensor_id].stamp
            age = math.inf if stamp is None else t - stamp
            if age > timeout:
                silent[sensor_id] = age
        return silent
