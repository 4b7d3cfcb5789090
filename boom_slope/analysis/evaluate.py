"""The figures of a run, from its data (`rundata.RunData`): pure numpy, no ROS, no plotting.

    analysis = evaluate(load_run(bag), Options(preset="lab_cable"))
    analysis.metrics["roll_to_ground"]["rms"]          # rad

`metrics` is a nested dict ready for JSON (SI units, radians; a figure that could not be computed
is None, and `metrics["not_computed"]` says why). Two kinds of window:

* performance (roll, tip heights, actuator, estimator error, transmissibility) over the metrics
  window: from `start` (default: `warmup` after t = 0, the simulation's start or the first sample;
  2 s as in `boom-slope simulate`: the estimator needs a few pings) to `end` (default: the last
  sample); `segments` splits it at each parameter change (live tuning: before and after);
* what happened (modes, sensor dropouts, latency, loop timing, parameter changes, diagnostics,
  settling after slope changes, when the boom became parallel) over the whole record.

A bag with the simulator's ground truth (sim/state) is judged on the truth; a bag from the machine
on what the machine measured: roll to ground from the estimate, tip heights extrapolated from the
two sensor heights (with the preset's geometry); a bag of ranges only on the two distances paired
as the estimator pairs them, with the preset's geometry and its roll_estimator offsets. An invalid
span (an invalid estimate, an unpaired range) is a gap, never the last value held over it.

Latency (`latency`) is from the messages' own stamps and ages, on the nodes' clock: the older side's
sample age in each estimate (age_left/age_right), the controller's estimate_age at each step in
AUTO/MANUAL (range sample -> command), and at the first step on each estimate. How far behind the
recorder received each topic is `recorder_lag`, the recorder's and not the loop's.
What cannot be computed from a bag is said.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.rundata import SIM_TIME_LIMIT, RunData, role_topic
from boom_slope.core.types import MODE_AUTO, MODE_MANUAL, STATUS_NAMES
from boom_slope.core.types import MODE_NAMES as CONTROL_MODE_NAMES

if TYPE_CHECKING:  # the machine is the simulator's; sim is imported only when a preset is loaded
    from boom_slope.sim.compose import Machine

DEG = 180.0 / math.pi
# the shared vocabulary's tables (ControllerStatus.mode, BoomRoll.status), not numbers copied here
MODE_NAMES = dict(CONTROL_MODE_NAMES)
ESTIMATE_STATUS = {code: name.upper().replace(" ", "_") for code, name in STATUS_NAMES.items()}
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
SETTLE_BAND = math.radians(0.5)  # "parallel to the field", as boom-slope simulate judges it
SETTLE_HOLD = 1.0  # s the roll must stay in the band before the next slope change to count as settled
MIN_SLOPE_STEP = math.radians(1.0)
IMU_SLOPE_RATE = math.radians(0.1)  # rad/s: a measured slope that moves slower than this is holding
TRANSMISSIBILITY_FMAX = 5.0  # Hz: above this the boom's roll is the structure's, not the suspension's
# When a transmissibility is supported by the frame's excitation (else it is "not supported: why"):
# unrelated signals reach coherence c on a line with probability (1 − c)^(n − 1) for n averages (one
# average gives exactly 1, whatever the signals): 6 % at c = 0.6 with 4
TRANSMISSIBILITY_MIN_AVERAGES = 4.0  # Welch's equivalent averages (Hann, 50 % overlap: 5 segments give 4.8)
TRANSMISSIBILITY_COHERENCE = 0.6  # a line is coherent from this on
TRANSMISSIBILITY_COHERENT_SHARE = 0.5  # of the band's lines coherent, at least
TRANSMISSIBILITY_EXCITED_DB = 30.0  # a line is excited when the frame roll's spectrum is within this of its peak
TRANSMISSIBILITY_EXCITED_SHARE = 0.5  # of the band's lines excited, at least (a ramp's spectrum falls off fast)
DIAGNOSTIC_SILENCE = 3.5  # s without a status from a task (published at 1 Hz) before the end: it stopped
MAX_LISTED = 200  # spans and episodes listed in the metrics; the rest counted
CLOCK_LATENCY_MAX = 5.0  # s: a stamp-to-receive delay above this is a recorder on another clock
RUNNING_MODES = (MODE_AUTO, MODE_MANUAL)  # the loop commands on the estimate
STAMP_MATCH = 1e-4  # s: two stamps this close are the same sample's (float seconds of an epoch: ~0.2 µs apart)


class AnalysisError(ValueError):
    """Bad options or a run that cannot be analysed at all; the message says what and why."""


@dataclass(frozen=True)
class Options:
    preset: str | Path | None = None
    target_height: float | None = None
    warmup: float = 2.0
    start: float | None = None
    end: float | None = None
    settle_band: float = SETTLE_BAND
    segment: float | None = None  # s, Welch segment for the transmissibility (default: from the record)
    namespace: str = "/boom"

    def check(self) -> None:
        def finite(name, value, low=None, strict=False):
            if value is None:
                return
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise AnalysisError(f"{name} must be a finite number, got {value!r}")
            if low is not None and (value <= low if strict else value < low):
                raise AnalysisError(f"{name} must be {'>' if strict else '≥'} {low:g}, got {value!r}")

        finite("target height", self.target_height, 0.0, strict=True)
        finite("warmup", self.warmup, 0.0)
        finite("start", self.start)
        finite("end", self.end)
        finite("settle band", self.settle_band, 0.0, strict=True)
        finite("segment", self.segment, 0.0, strict=True)
        if self.start is not None and self.end is not None and not self.start < self.end:
            raise AnalysisError(f"start ({self.start:g} s) must come before end ({self.end:g} s)")


# ---- the preset's machine: the simulator's (boom_slope.sim.compose.Machine), read here ----------
def load_preset(preset: str | Path) -> Machine:
    """The machine of a preset (name or parameter file): `sim.compose.load_machine`'s, the one the
    simulator runs; a bad preset is an AnalysisError naming it."""
    from boom_slope.config import ConfigError
    from boom_slope.params import ParameterError
    from boom_slope.sim.compose import load_machine

    try:
        return load_machine(preset)
    except (ConfigError, ParameterError) as exc:
        raise AnalysisError(f"preset '{preset}': {exc}") from exc


def theta_phi(machine: Machine, frequency_hz) -> np.ndarray:
    """θ/φ of the passive suspension: the frame rolling about its own reference point (the pivot)."""
    lm = machine.linear
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    return np.polyval(lm.num_phi, s) / np.polyval(lm.den, s)


def transmissibility(machine: Machine, frequency_hz) -> np.ndarray:
    """Boom roll per frame roll of the passive suspension for a tractor rolling about the ground: its
    reference point, `frame_height` up, then moves sideways, a_y = −h φ'' (REP 103: positive roll =
    left up), so θ/φ − h s² θ/a_y. This is what a field (or a simulated one) puts into the suspension."""
    lm, h = machine.linear, machine.plant.frame_height
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    return (np.polyval(lm.num_phi, s) - h * s * s * lm.num_ay) / np.polyval(lm.den, s)


def natural_frequency_hz(machine: Machine) -> float | None:
    wn = machine.linear.natural_frequency if machine.linear is not None else None
    return None if wn is None or not math.isfinite(wn) else wn / (2 * math.pi)


def damping_ratio(machine: Machine) -> float | None:
    return machine.linear.damping_ratio if machine.linear is not None else None


def rest_heights(machine: Machine) -> tuple[float, float]:
    """(tips, sensors): their mean height over level ground with the machine at rest."""
    p = machine.plant
    pose = p.boom_pose(p.rest_state[0], p.rest_u, 0.0, (0.0, p.frame_height))
    return 0.5 * (pose.tip_left[1] + pose.tip_right[1]), p.sensor_rest_height


@dataclass
class Analysis:
    """A run's metrics and what the figures draw."""

    label: str
    run: RunData
    options: Options
    machine: Machine | None
    window: tuple[float, float]
    metrics: dict
    slope_events: list[dict] = field(default_factory=list)
    frf: object = None  # identification.frf.FrequencyResponse
    tip_series: tuple | None = None  # (t, heights n×2, 'tip' or 'sensor') the height metrics judged
    latency_series: dict = field(default_factory=dict)  # latency name -> the values its statistics are of (s)
    ranges_roll: tuple | None = None  # (t, roll to ground, NaN where unpaired) of a bag of ranges only
    notes: list[str] = field(default_factory=list)
    not_computed: dict[str, str] = field(default_factory=dict)


# ---- helpers ---------------------------------------------------------------------------------
def _f(x) -> float | None:
    """A float for JSON: None for NaN/inf (the reason is in not_computed)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def clean(obj):
    """Nested dict/list with numpy scalars made plain and non-finite floats None (valid JSON)."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _f(obj)
    return obj


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"count": 0, "p50": None, "p99": None, "max": None, "mean": None}
    p = mx.percentiles(v, (50, 99))
    return {"count": int(v.size), "p50": p["p50"], "p99": p["p99"], "max": float(v.max()), "mean": float(v.mean())}


def _rate(t: np.ndarray) -> float | None:
    """Messages per second: 1 / the median step between distinct times (a repeated stamp, as a
    recorder that got a message twice or a clock that stood still gives, is no step of zero)."""
    dt = np.diff(np.asarray(t, dtype=float))
    dt = dt[dt > 0]
    return _f(1.0 / np.median(dt)) if dt.size else None


def _weighted_rms(weights: np.ndarray, values: np.ndarray) -> float:
    return math.sqrt(float(np.sum(weights * values * values) / np.sum(weights))) if values.size else math.nan


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) of the runs of True in `mask`, each sample holding until the next."""
    if not mask.any():
        return []
    w = mx.sample_weights(t)
    m = np.concatenate([[False], mask, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(m))
    return [(float(t[a]), float(t[b - 1] + w[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def _smooth(t: np.ndarray, x: np.ndarray, span: float) -> np.ndarray:
    """Centred moving average over `span` seconds (for a measured, noisy slope)."""
    steps = np.diff(t)
    steps = steps[steps > 0]  # a repeated time is no step
    if t.size < 3 or not steps.size:
        return x
    dt = float(np.median(steps))
    n = max(1, round(span / dt))  # dt is a Python float: round gives an int
    if n < 2:
        return x
    kernel = np.ones(n) / n
    padded = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def pair_ranges(left: tuple[np.ndarray, np.ndarray], right: tuple[np.ndarray, np.ndarray], max_pair_age: float):
    """Both sides' distances at every sample of either, as the estimator pairs them: each side's latest
    distance (+Inf, no echo, and NaN are none; a −Inf, too close, is only a bound, left out too: there is
    no outlier gate here to catch a bound far from the ground). `left`, `right`: (time, range) arrays.
    Returns (t, range_left, range_right, paired): paired where both sides have a distance and the two
    are no more than `max_pair_age` apart (else a gap)."""
    t = np.union1d(left[0], right[0])
    out = []
    for ts, r in (left, right):
        ok = np.isfinite(r)
        ts, r = ts[ok], r[ok]
        i = np.searchsorted(ts, t, side="right") - 1
        have = i >= 0
        k = np.clip(i, 0, None)
        out.append((np.where(have, r[k] if r.size else math.nan, math.nan),
                    np.where(have, ts[k] if ts.size else math.nan, math.nan)))
    (rl, tl), (rr, tr) = out
    with np.errstate(invalid="ignore"):
        paired = np.isfinite(rl) & np.isfinite(rr) & (np.abs(tl - tr) <= max_pair_age)
    return t, rl, rr, paired


# ---- the evaluation --------------------------------------------------------------------------
class _Evaluator:
    def __init__(self, run: RunData, options: Options, machine: Machine | None, label: str):
        self.run, self.o, self.machine, self.label = run, options, machine, label
        self.notes: list[str] = list(run.notes)
        self.not_computed: dict[str, str] = {}
        self.slope_events: list[dict] = []
        self.frf = None
        self.tip_series = None
        self.roll_series = None
        self.actuator_series = None
        self.latency_series: dict[str, np.ndarray] = {}
        self._estimator = None  # RollEstimatorConfig of the preset, when needed
        self.ranges_roll = None
        self.sim = run.series_by_role.get("sim_state") if run.has("sim_state") else None
        self.est = run.series_by_role.get("estimate") if run.has("estimate") else None
        self.ranges = self._ranges() if self.sim is None and self.est is None else None
        first, last = run.span
        self.record = (first, last)
        if options.start is not None:
            start = options.start
        else:
            # t = 0 is the simulation's start (or the first sample): the estimator warms up from there,
            # whenever the recorder joined
            start = max(first, options.warmup)
            if last - first < 2 * options.warmup and start > first:
                start = first + 0.5 * (last - first)
                self.notes.append(f"the record is {last - first:.3g} s long: warm-up shortened to "
                                  f"{start - first:.3g} s")
        end = last if options.end is None else options.end
        if last == first:
            raise AnalysisError(f"the record is a single instant (t = {first:.6g} s): no time to analyse over")
        if not start < end:
            raise AnalysisError(f"the metrics window {start:.6g}..{end:.6g} s is empty: the record spans "
                                f"{first:.6g}..{last:.6g} s")
        if start >= last or end <= first:
            raise AnalysisError(f"the metrics window {start:.6g}..{end:.6g} s lies outside the record "
                                f"{first:.6g}..{last:.6g} s")
        self.window = (float(start), float(end))

    def topic(self, role: str) -> str:
        return role_topic(role, self.run.namespace)

    def _estimator_config(self):
        """The roll estimator's configuration in the preset (sensor positions and mounting, tips,
        offsets, pairing), as the graph's estimator gets it; None with a note when it makes none."""
        if self._estimator is not None or self.machine is None:
            return self._estimator
        from boom_slope.config import ConfigError, node_parameters
        from boom_slope.estimation.roll import RollEstimatorConfig

        node = f"{self.run.namespace.rstrip('/')}/roll_estimator"
        try:
            if self.machine.source is None:
                raise ConfigError("it names no parameter file")
            self._estimator = RollEstimatorConfig.from_params(node_parameters(self.machine.source, node))
        except (ConfigError, ValueError, TypeError) as exc:
            self.notes.append(f"preset {self.machine.name}: its {node} parameters do not make an estimator ({exc}): "
                              "no tip heights from the sensors' heights")
        return self._estimator

    def _ranges(self):
        """A bag of ranges only: (t, height_left, height_right, paired, estimator config, source), the
        heights the estimator would take (range + the preset's offset), or None with the reason said."""
        needed = f"{self.topic('sim_state')} or {self.topic('estimate')}"
        sides = [r for r in ("range_left", "range_right") if self.run.has(r)]
        if len(sides) < 2:
            if sides:
                self.notes.append(f"roll and tip heights need both sensors' ranges (or {needed}); only "
                                  f"{self.topic(sides[0])} is in the bag")
            return None
        if self.machine is None:
            self.notes.append(f"a bag of ranges only: give --preset for the sensors' positions (roll to ground "
                              f"and tip heights from the ranges), or record {needed}")
            return None
        config = self._estimator_config()
        if config is None:
            return None
        series = [self.run.series(r) for r in sides]
        t, rl, rr, paired = pair_ranges(*((s.time, s["range"]) for s in series), config.max_pair_age)
        if not paired.any():
            self.notes.append(f"the two sensors never gave distances within {config.max_pair_age:g} s of each other "
                              "(max_pair_age): no roll or tip heights from the ranges")
            return None
        source = (f"{series[0].topic} and {series[1].topic} paired as the estimator pairs them (each side's latest "
                  f"distance, at most max_pair_age = {config.max_pair_age:g} s apart, else a gap; no outlier gate) "
                  f"with preset {self.machine.name}'s geometry")
        return t, rl + config.offset_left, rr + config.offset_right, paired, config, source

    def skip(self, key: str, reason: str) -> None:
        self.not_computed[key] = reason

    def _capped(self, what: str, items: list) -> list:
        """The first MAX_LISTED of a list that can grow with the record (a flapping status)."""
        if len(items) > MAX_LISTED:
            self.notes.append(f"{len(items)} {what}: the first {MAX_LISTED} are listed")
            return items[:MAX_LISTED]
        return items

    def in_window(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.window[0]) & (t <= self.window[1])

    # ---- sections -----------------------------------------------------------------------------
    def bag(self) -> dict:
        run = self.run
        topics = {}
        for role, series in run.series_by_role.items():
            t = series.time
            dt = np.diff(t) if t.size > 1 else np.array([])
            gap_i = int(np.argmax(dt)) if dt.size else 0
            topics[series.topic] = {
                "role": role, "type": series.msgtype, "count": len(series),
                "rate_hz": _rate(t), "repeated_times": int(np.count_nonzero(dt == 0)),
                "first": _f(t[0]), "last": _f(t[-1]),
                "longest_gap": _f(dt[gap_i]) if dt.size else None,
                "longest_gap_at": _f(t[gap_i]) if dt.size else None,
                "placed_by_receive_time": series.placed_by_receive,
            }
        for role, key in (("parameter_events", "parameter_events"), ("diagnostics", "diagnostics")):
            topic = self.topic(role)
            if topic in run.topics and role not in run.missing:
                topics[topic] = {"role": key, "type": run.topics[topic][0], "count": run.topics[topic][1]}
        expected_missing = sorted(t for r, t in run.missing.items() if r != "sim_state")
        other = {name: {"type": typ, "count": count} for name, (typ, count) in run.topics.items()
                 if name not in topics}
        if expected_missing:
            self.notes.append("topics missing from the bag: " + ", ".join(expected_missing))
        return {"path": str(run.bag), "storage": run.storage, "recovered": run.recovered,
                "time_base": run.time_base, "origin": run.origin,
                "record": list(self.record), "duration": self.record[1] - self.record[0],
                "topics": topics, "other_topics": other, "missing_topics": expected_missing,
                "ground_truth": self.sim is not None}

    def roll(self, out: dict) -> None:
        band = self.o.settle_band
        weights = None
        if self.sim is not None:
            t, rtg = self.sim.time, self.sim["roll_to_ground"]
            source = f"simulation truth ({self.sim.topic})"
            rtf = self.sim["roll_to_field"]
            m = self.in_window(t)
            if m.any():
                out["roll_to_field"] = {"rms": mx.rms(t[m], rtf[m]), "max": float(np.max(np.abs(rtf[m]))),
                                        "source": source}
            else:
                self.skip("roll_to_field", "no sample in the metrics window")
        elif self.est is not None:
            valid = (self.est["valid"] > 0.5) & np.isfinite(self.est["roll_to_ground"])
            # an invalid span is a gap: a valid sample stands for its own step of the full time axis,
            # never for the span after it (that would fill the gap with the last valid value)
            weights = mx.sample_weights(self.est.time)[valid]
            t, rtg = self.est.time[valid], self.est["roll_to_ground"][valid]
            source = f"roll estimate, valid samples ({self.est.topic})"
            self.skip("roll_to_field", f"needs the field's slope: {self.topic('sim_state')} (simulation) is not "
                                       "in the bag, and the estimate holds no field slope without a boom IMU")
            if not t.size:
                self.skip("roll_to_ground", f"every sample of {self.est.topic} is invalid")
                return
        elif self.ranges is not None:
            tr, hl, hr, paired, config, source = self.ranges
            # a span without a pair is a gap, as an invalid estimate's (see above)
            weights = mx.sample_weights(tr)[paired]
            t = tr[paired]
            rtg = np.arctan2(hl[paired] - hr[paired], config.y_left - config.y_right)
            self.ranges_roll = (tr, np.where(paired, np.arctan2(hl - hr, config.y_left - config.y_right), math.nan))
            self.skip("roll_to_field", f"needs the field's slope: {self.topic('sim_state')} (simulation) is not "
                                       "in the bag, and ranges alone see only the ground under the boom")
        else:
            self.skip("roll_to_ground", f"needs {self.topic('sim_state')} or {self.topic('estimate')} (or both "
                                        "sensors' ranges and --preset)")
            self.skip("roll_to_field", f"needs {self.topic('sim_state')}")
            return
        if weights is None:
            weights = mx.sample_weights(t)
        self.roll_series = (t, rtg, weights)
        m = self.in_window(t)
        if not m.any():
            self.skip("roll_to_ground", "no sample in the metrics window")
            return
        tail = t >= t[-1] - min(5.0, 0.25 * (t[-1] - t[0]))
        settled = mx.settling_time(t, rtg, start=float(t[0]), band=band)
        if not math.isfinite(settled):
            self.skip("roll_to_ground.settled_after", f"|roll to ground| is outside ±{band * DEG:.2g}° at the end")
        out["roll_to_ground"] = {
            "rms": _weighted_rms(weights[m], rtg[m]), "max": float(np.max(np.abs(rtg[m]))),
            "mean": float(np.mean(rtg[m])),
            "final": float(np.mean(rtg[tail])), "settled_after": float(t[0]) + settled,
            "settling_duration": settled, "band": band,
            "source": source}

    def estimator(self, out: dict) -> None:
        if self.est is None:
            self.skip("estimator", f"needs {self.topic('estimate')}")
            return
        e = self.est
        valid = e["valid"] > 0.5
        status = e["status"]
        counts = {name: float(np.mean(status == code)) for code, name in ESTIMATE_STATUS.items()}
        in_w = self.in_window(e.time)
        section = {"valid_share": float(np.mean(valid)),
                   "valid_share_window": float(np.mean(valid[in_w])) if in_w.any() else math.nan,
                   "status_share": counts,
                   "imu_fused": bool(np.any(e["imu_fused"] > 0.5))}
        if self.sim is not None:
            m = valid & self.in_window(e.time) & np.isfinite(e["roll_to_ground"])
            if m.any():
                truth = np.interp(e.time[m], self.sim.time, self.sim["roll_to_ground"])
                err = e["roll_to_ground"][m] - truth
                section.update(error_rms=mx.rms(e.time[m], err), error_mean=float(np.mean(err)),
                               error_max=float(np.max(np.abs(err))))
        else:
            self.skip("estimator.error_rms", "needs the simulator's truth to compare with")
        out["estimator"] = section

    def _tip_heights(self):
        """(t, heights n×2, source, kind) for the height metrics, or None with the reason skipped."""
        if self.sim is not None:
            h = np.column_stack([self.sim["tip_height_left"], self.sim["tip_height_right"]])
            return self.sim.time, h, f"true tip heights ({self.sim.topic})", "tip"
        if self.est is None and self.ranges is not None:
            tr, hl, hr, paired, config, source = self.ranges
            from boom_slope.estimation.roll import tip_heights

            left, right = tip_heights(config, hl, hr)  # the estimator's own extrapolation
            # the full time axis, NaN where unpaired: a gap, not the last pair held over it
            tips = np.where(paired[:, None], np.column_stack([left, right]), math.nan)
            return tr, tips, "tip heights over the ground line through " + source, "tip"
        if self.est is None:
            self.skip("tip_height", f"needs {self.topic('sim_state')} or {self.topic('estimate')} (or both sensors' "
                                    "ranges and --preset)")
            return None
        e = self.est
        hl, hr = e["height_left"], e["height_right"]
        ok = (e["valid"] > 0.5) & np.isfinite(hl) & np.isfinite(hr)
        if not ok.any():
            self.skip("tip_height", f"no valid heights in {e.topic}")
            return None
        # the full time axis, NaN where invalid: an invalid span is a gap, not the last valid height held
        t, hl, hr = e.time, np.where(ok, hl, math.nan), np.where(ok, hr, math.nan)
        config = self._estimator_config()
        if config is None:
            if self.machine is None:
                self.notes.append("no preset: the boom height is judged at the two sensors, not at the tips")
            return t, np.column_stack([hl, hr]), f"sensor heights from {e.topic} (no preset: tips unknown)", "sensor"
        from boom_slope.estimation.roll import tip_heights

        left, right = tip_heights(config, hl, hr)  # the estimator's own extrapolation
        return t, np.column_stack([left, right]), (f"tip heights extrapolated from {e.topic}'s sensor heights (ground assumed plane "
                         "between the sensors; a crop's top is the ground the sensors see)"), "tip"

    def tip_height(self, out: dict) -> None:
        got = self._tip_heights()
        if got is None:
            return
        t, h, source, kind = got
        self.tip_series = (t, h, kind)
        m = self.in_window(t)
        if not m.any():
            self.skip("tip_height", "no sample in the metrics window")
            return
        t, h = t[m], h[m]
        if not np.isfinite(h).any():
            self.skip("tip_height", "no valid height in the metrics window")
            return
        if self.o.target_height is not None:
            target, target_source = float(self.o.target_height), "given"
        elif self.machine is not None:
            tips, sensors = rest_heights(self.machine)
            target = tips if kind == "tip" else sensors
            target_source = f"preset {self.machine.name}: rest height above level ground"
        else:
            target = float(np.median(h[np.isfinite(h)]))
            target_source = "median of the heights (no preset and no target height given)"
            self.notes.append(f"tip-height target is the median height, {target:.3f} m: give --target-height or "
                              "--preset to judge against the intended height")
        hm = mx.height_metrics(t, h, target)
        out["tip_height"] = {**hm.to_dict(), "target": target, "target_source": target_source,
                             "source": source, "at": kind}

    def tip_strikes(self, out: dict) -> None:
        """Tips at or below the ground: from the simulator's true tip heights only (a real machine's
        estimate cannot see a tip in the soil)."""
        if self.sim is None:
            self.skip("tip_strikes", f"needs {self.topic('sim_state')} (the true tip heights)")
            return
        t = self.sim.time
        m = self.in_window(t)
        if not m.any():
            self.skip("tip_strikes", "no sample in the metrics window")
            return
        out["tip_strikes"] = mx.tip_strikes(t[m], self.sim["tip_height_left"][m],
                                            self.sim["tip_height_right"][m]).to_dict()

    def slope_changes(self, out: dict) -> None:
        band = self.o.settle_band
        if self.sim is not None:
            t, slope, err = self.sim.time, self.sim["field_slope"], self.sim["roll_to_field"]
            source = f"field slope and roll to the field from {self.sim.topic}"
            events = mx.slope_changes(t, slope, MIN_SLOPE_STEP)
        elif self.est is not None and np.any(self.est["imu_fused"] > 0.5):
            e = self.est
            ok = (e["valid"] > 0.5) & np.isfinite(e["field_slope"]) & np.isfinite(e["roll_to_ground"])
            t, slope, err = e.time[ok], _smooth(e.time[ok], e["field_slope"][ok], 2.0), e["roll_to_ground"][ok]
            source = f"field slope (boom IMU, smoothed over 2 s) and roll to ground from {e.topic}"
            events = mx.slope_changes(t, slope, MIN_SLOPE_STEP, min_rate=IMU_SLOPE_RATE)
        else:
            self.skip("settling", f"needs the field's slope: {self.topic('sim_state')} or a boom IMU fused in "
                                  f"{self.topic('estimate')}")
            return
        items = []
        for k, (t0, t1) in enumerate(events):
            nxt = events[k + 1][0] if k + 1 < len(events) else float(t[-1]) + 1e-9
            seg = (t >= t0) & (t < nxt)
            ts, es = t[seg], err[seg]
            step = float(np.interp(t1, t, slope) - np.interp(t0, t, slope))
            settle = mx.settling_time(ts, es, start=t1, band=band, hold=SETTLE_HOLD)
            items.append({"start": t0, "end": t1, "step": step, "settling_time": settle,
                          "overshoot": mx.overshoot(ts, es, start=t1, step=step),
                          "peak_error": float(np.max(np.abs(es))) if es.size else math.nan,
                          "settled": math.isfinite(settle)})
        self.slope_events = items
        settled = [i["settling_time"] for i in items if i["settled"]]
        out["slope_changes"] = items
        out["settling"] = {"count": len(items), "settled": len(settled),
                           "median": float(np.median(settled)) if settled else math.nan,
                           "max": float(np.max(settled)) if settled else math.nan,
                           "overshoot_max": max((i["overshoot"] for i in items), default=math.nan),
                           "band": band, "source": source}
        if not items:
            self.skip("settling", f"no slope change of {MIN_SLOPE_STEP * DEG:.0f}° or more in the record")
        elif len(settled) < len(items):
            self.notes.append(f"{len(items) - len(settled)} of {len(items)} slope changes never settled within "
                              f"±{band * DEG:.2g}° before the next one (or the end)")

    def actuator(self, out: dict) -> None:
        section: dict = {}
        if self.sim is not None:
            t, pos, vel = self.sim.time, self.sim["actuator_position"], self.sim["actuator_velocity"]
            power = self.sim["actuator_power"]
            section["source"] = f"simulation truth ({self.sim.topic})"
        elif self.run.has("actuator_state"):
            a = self.run.series("actuator_state")
            ok = np.isfinite(a["position"])
            t, pos, vel, power = a.time[ok], a["position"][ok], a["velocity"][ok], None
            section["source"] = f"{a.topic} (the driver's measurement)"
            self.skip("actuator.power_mean", "the power is known only in simulation (sim/state)")
        else:
            self.skip("actuator", f"needs {self.topic('sim_state')} or {self.topic('actuator_state')}")
            t = None
        if t is not None:
            self.actuator_series = (t, pos)
            whole = {"travel": float(np.sum(np.abs(np.diff(pos)))) if pos.size > 1 else 0.0,
                     "speed_max": float(np.nanmax(np.abs(vel))) if np.isfinite(vel).any() else math.nan}
            if power is not None:
                whole["power_delivered_max"] = float(np.max(power))
            section["record"] = whole  # over the whole record, as boom-slope simulate counts them
            m = self.in_window(t)
            if m.any():
                section.update(mx.actuator_metrics(t[m], pos[m], power=None if power is None else power[m]))
                v = vel[m][np.isfinite(vel[m])]
                section["speed_max"] = float(np.max(np.abs(v))) if v.size else math.nan
                if power is not None:
                    section["power_delivered_max"] = float(np.max(power[m]))
                if self.machine is not None:
                    lo, hi = self.machine.plant.actuator_range
                    section["end_stop_margin"] = float(min(np.min(pos[m]) - lo, hi - np.max(pos[m])))
                    section["stroke"] = [lo, hi]
        if self.machine is not None:
            section["unit"] = self.machine.plant.actuator_unit
        if self.run.has("status"):
            s = self.run.series("status")
            m = self.in_window(s.time)
            if m.any():
                sp, sv = s["saturated_position"][m] > 0.5, s["saturated_velocity"][m] > 0.5
                section["time_saturated"] = mx.weighted_share(s.time[m], sp | sv)
                section["time_saturated_position"] = mx.weighted_share(s.time[m], sp)
                section["time_saturated_velocity"] = mx.weighted_share(s.time[m], sv)
        else:
            self.skip("actuator.time_saturated", f"needs {self.topic('status')}")
        if section:
            out["actuator"] = section

    def modes(self, out: dict) -> None:
        if not self.run.has("status"):
            self.skip("modes", f"needs {self.topic('status')}")
            return
        s = self.run.series("status")
        t, mode, requested = s.time, s["mode"].astype(int), s["requested_mode"].astype(int)
        seconds = mx.mode_times(t, mode, MODE_NAMES)
        total = float(np.sum(mx.sample_weights(t)))
        w = mx.sample_weights(t)
        reasons: dict[str, float] = {}
        for k in np.flatnonzero(mode != requested):
            reason = s.labels["reason"][k] or "(no reason given)"
            reasons[reason] = reasons.get(reason, 0.0) + float(w[k])
        out["modes"] = {"seconds": seconds, "share": {k: v / total for k, v in seconds.items()},
                        "transitions": int(np.count_nonzero(np.diff(mode))),
                        "not_as_requested": reasons,
                        "spans": self._capped("mode spans", sorted(
                            ({"mode": MODE_NAMES.get(int(code), str(code)), "start": a, "end": b}
                             for code in np.unique(mode) if int(code) != MODE_AUTO for a, b in _spans(t, mode == code)),
                            key=lambda x: x["start"])),
                        "design": s.labels["design"][-1] if s.labels.get("design") else None}

    def sensors(self, out: dict) -> None:
        section: dict = {}
        for side in ("left", "right"):
            role = f"range_{side}"
            if not self.run.has(role):
                self.skip(f"sensors.{side}", f"needs {self.topic(role)}")
                continue
            r = self.run.series(role)
            x = r["range"]
            finite = np.isfinite(x)
            outside = finite & ((x < r["min_range"]) | (x > r["max_range"]))
            section[side] = {"count": len(r), "rate_hz": _rate(r.time),
                             "dropout_rate": mx.dropout_rate(x),
                             "no_echo": float(np.mean(np.isposinf(x))), "too_close": float(np.mean(np.isneginf(x))),
                             "invalid": float(np.mean(np.isnan(x))), "outside_limits": float(np.mean(outside))}
        if self.est is not None:
            section["estimate_valid_share"] = float(np.mean(self.est["valid"] > 0.5))
        if section:
            out["sensors"] = section

    def latency(self, out: dict) -> None:
        """Range sample → estimate → command from the messages' own stamps and ages, on the nodes'
        clock. The estimate carries its newest range sample's stamp and each side's age at it; the
        controller's status, the age of the estimate it stepped on. The recorder's receive times
        never enter (how far the recorder lagged is `recorder_lag`)."""
        section: dict = {}
        older = None  # per estimate: the older side's sample age at the estimate's stamp
        if self.est is not None:
            e = self.est
            ages = np.column_stack([e["age_left"], e["age_right"]])
            ok = (e["valid"] > 0.5) & np.all(np.isfinite(ages), axis=1)
            if ok.any():
                older = np.where(ok, np.max(ages, axis=1), math.nan)
                section["range_to_estimate"] = _stats(older[ok])
                self.latency_series["range_to_estimate"] = older[ok]
            else:
                self.skip("latency.range_to_estimate", f"no valid estimate on {e.topic} with finite age_left/age_right")
        else:
            self.skip("latency.range_to_estimate", f"needs {self.topic('estimate')}")
        if not self.run.has("status"):
            self.skip("latency.end_to_end", f"needs {self.topic('status')}: a command carries its estimate's stamp, "
                                            "not the time it was sent; the controller's status has the estimate's age "
                                            "(estimate_age) at each step")
        else:
            s = self.run.series("status")
            age_all = s["estimate_age"]
            running = np.isin(s["mode"].astype(int), RUNNING_MODES) & np.isfinite(age_all)
            if not running.any():
                self.skip("latency.end_to_end", f"the loop never ran (AUTO or MANUAL in {s.topic}): no command "
                                                "answered an estimate")
            else:
                age = age_all[running]
                used = s.stamp[running] - age  # the stamp of the estimate each step used
                # the first step on each estimate (steps in time order; a new stamp starts a new estimate)
                first = np.concatenate([[True], np.abs(np.diff(used)) > STAMP_MATCH])
                section["end_to_end"] = _stats(age)
                section["first_command"] = _stats(age[first])
                self.latency_series["end_to_end"] = age
                self.latency_series["first_command"] = age[first]
                if older is not None:
                    order = np.argsort(self.est.stamp, kind="stable")
                    stamps, older_sorted = self.est.stamp[order], older[order]
                    i = np.clip(np.searchsorted(stamps, used), 1, max(stamps.size - 1, 1)) if stamps.size > 1 \
                        else np.zeros(used.size, dtype=int)
                    j = np.where(np.abs(stamps[i] - used) <= np.abs(stamps[i - 1] - used), i, i - 1)
                    matched = np.abs(stamps[j] - used) <= STAMP_MATCH
                    oldest = age + np.where(matched, older_sorted[j], math.nan)
                    if np.isfinite(oldest).any():
                        section["oldest_sample_to_command"] = _stats(oldest)
                        section["oldest_sample_to_command"]["matched_share"] = float(np.mean(np.isfinite(oldest)))
                    else:
                        self.skip("latency.oldest_sample_to_command",
                                  f"no step's estimate (status stamp − estimate_age) is among {self.est.topic}'s stamps")
        if self.run.has("command") and any(self.run.has(r) for r in ("range_left", "range_right")):
            ranges = np.sort(np.concatenate([self.run.series(r).stamp for r in ("range_left", "range_right")
                                             if self.run.has(r)]))
            command = self.run.series("command")
            cmd = command.stamp
            if command.placed_by_receive:
                self.skip("latency.commands_traced_to_a_range_sample",
                          f"{command.topic}'s stamps are unset or on another clock: not the range samples' stamps")
            elif ranges.size > 1:
                i = np.clip(np.searchsorted(ranges, cmd), 1, ranges.size - 1)
                near = np.minimum(np.abs(ranges[i] - cmd), np.abs(ranges[i - 1] - cmd))
            else:
                near = np.abs(ranges[0] - cmd)
            matched_share = None if command.placed_by_receive else float(np.mean(near <= STAMP_MATCH))
            if matched_share is not None:
                section["commands_traced_to_a_range_sample"] = matched_share
            if matched_share is not None and matched_share < 0.9:
                self.notes.append(f"only {100 * matched_share:.0f} % of the commands carry the stamp of a range sample: "
                                  "they cannot be traced to the sample they answer")
        if section:
            section["clock"] = ("the nodes' own: range_to_estimate is the older side's sample age at the estimate's "
                                "stamp (age_left/age_right; the newer sample's is 0), end_to_end the controller's "
                                "estimate_age at each step in AUTO/MANUAL (from the newest range sample to the step's "
                                "command), first_command the same at the first step on each estimate, "
                                "oldest_sample_to_command the two added; with command_on_estimate the command left "
                                "on the estimate's arrival, before the step reported it: these are upper bounds. "
                                "Never the recorder's receive times")
            out["latency"] = section
        self.recorder_lag(out)

    def recorder_lag(self, out: dict) -> None:
        """How far behind the stamps the recorder received each topic: the recorder's lag (its
        backlog on a busy machine), not the loop's latency."""
        section: dict = {}
        for role in ("range_left", "range_right", "estimate", "command", "status", "sim_state"):
            if not self.run.has(role):
                continue
            s = self.run.series(role)
            delay = s.receive - s.stamp
            med = float(np.median(delay))
            if s.placed_by_receive or not (-1e-3 <= med <= CLOCK_LATENCY_MAX) or np.all(s.stamp == 0):
                sim_stamps = bool(np.all(s.stamp < SIM_TIME_LIMIT))
                sim_receive = bool(np.all(s.receive < SIM_TIME_LIMIT))
                advice = ("record on the nodes' clock (boom-slope record --use-sim-time with the simulator)"
                          if sim_stamps and not sim_receive else
                          "both are on simulated time: the recorder fell that far behind, or the stamps are not "
                          "the nodes' own" if sim_stamps else "record on the machine's clock")
                self.skip(f"recorder_lag.{role}", f"{s.topic}: its stamps and the recorder's receive times are on "
                                                  f"different clocks (median receive − stamp {med:.6g} s); {advice}")
                continue
            section[role] = _stats(delay)
        if section:
            section["clock"] = "the recorder's receive time minus each message's stamp: the recorder's lag, not the loop's"
            out["recorder_lag"] = section

    def controller(self, out: dict) -> None:
        if not self.run.has("status"):
            self.skip("controller", f"needs {self.topic('status')}")
            return
        s = self.run.series("status")
        period = s["loop_period"]
        period = period[np.isfinite(period) & (period > 0)]
        stats = _stats(period)
        if period.size:
            stats["jitter_std"] = float(np.std(period))
            stats["rate_hz"] = 1.0 / stats["p50"]
        sens = s["sensitivity"][np.isfinite(s["sensitivity"])]
        if not sens.size:
            sens = np.array([math.nan])
        out["controller"] = {"loop_period": stats, "status_interval": _stats(np.diff(s.time)),
                             "sensitivity": {"first": _f(sens[0]), "last": _f(sens[-1]),
                                             "min": _f(np.min(sens)), "max": _f(np.max(sens))},
                             "estimate_age": _stats(s["estimate_age"])}

    def transmissibility(self, out: dict) -> None:
        from scipy import signal

        from boom_slope.identification import IdentificationError
        from boom_slope.identification.frf import welch_frf
        from boom_slope.identification.signals import common_grid, resample

        if self.sim is None:
            self.skip("transmissibility", "needs the frame's roll: only the simulator's truth "
                                          f"({self.topic('sim_state')}) has it")
            return
        t = self.sim.time
        m = self.in_window(t)
        t, phi, theta = t[m], self.sim["frame_roll"][m], self.sim["boom_roll"][m]
        last = np.append(np.diff(t) > 0, True)  # a repeated time: its last message (the grid needs steps)
        t, phi, theta = t[last], phi[last], theta[last]
        if t.size < 64 or np.ptp(phi) == 0:
            self.skip("transmissibility", "the frame did not roll in the metrics window: nothing to transmit")
            return
        span = float(t[-1] - t[0])
        # by default segments long enough for 0.1 Hz lines, yet at least 5 of them (4.8 averages)
        segment = self.o.segment or min(float(np.clip(span / 4.0, 10.0, 120.0)), span / 3.2)
        segment = min(segment, span / 2.0)
        try:
            grid = common_grid([("frame_roll", t), ("boom_roll", t)])
            u = resample("frame_roll", t, phi, grid)
            y = resample("boom_roll", t, theta, grid)
            nseg = round(float(segment * grid.sample_rate))
            fmax = min(TRANSMISSIBILITY_FMAX, 0.45 * grid.sample_rate)
            band = (0.99 / segment, fmax)
            frf = welch_frf(u.values, y.values, grid.sample_rate, nseg, estimator="H1",
                            frequency_range=band, input_name="frame roll", output_name="boom roll")
        except IdentificationError as exc:
            self.skip("transmissibility", str(exc))
            return
        g = np.abs(frf.response)
        coherent = frf.coherence >= TRANSMISSIBILITY_COHERENCE
        # the frame roll's own spectrum on the same lines (Welch's, as welch_frf takes it)
        f_all, puu = signal.welch(u.values, fs=grid.sample_rate, window="hann", nperseg=nseg,
                                  noverlap=round(0.5 * nseg), detrend="constant")
        puu = np.interp(frf.frequency_hz, f_all, puu)
        excited = puu >= puu.max() * 10 ** (-TRANSMISSIBILITY_EXCITED_DB / 10)
        support = {"averages": float(frf.averages), "excited_share": float(np.mean(excited)),
                   "coherent_share": float(np.mean(coherent)), "band_hz": [float(frf.frequency_hz[0]),
                                                                            float(frf.frequency_hz[-1])]}
        why = []
        if frf.averages < TRANSMISSIBILITY_MIN_AVERAGES:
            why.append(f"only {frf.averages:.2g} Welch averages ({nseg / grid.sample_rate:.3g} s segments in "
                       f"{span:.3g} s), fewer than {TRANSMISSIBILITY_MIN_AVERAGES:g}: with few averages the coherence "
                       "is near 1 whatever the signals; record longer or give a shorter --segment")
        if support["excited_share"] < TRANSMISSIBILITY_EXCITED_SHARE:
            why.append(f"the frame roll's spectrum is within {TRANSMISSIBILITY_EXCITED_DB:g} dB of its peak on only "
                       f"{100 * support['excited_share']:.0f} % of the lines of {band[0]:.3g}..{fmax:.3g} Hz: a ramp "
                       "or a step, not an excitation across the band (drive over rough ground, or roll the frame "
                       "with noise or a multisine)")
        if support["coherent_share"] < TRANSMISSIBILITY_COHERENT_SHARE:
            why.append(f"the coherence is ≥ {TRANSMISSIBILITY_COHERENCE:g} on only "
                       f"{100 * support['coherent_share']:.0f} % of the band's lines (median "
                       f"{float(np.median(frf.coherence)):.2g}): the boom's roll is not the frame's through the "
                       "suspension there")
        if why:
            self.skip("transmissibility", "not supported by the frame's excitation: " + "; ".join(why))
            return
        self.frf = frf
        coherent &= excited
        section = {"estimator": "Welch H1, Hann, 50 % overlap", "segment": nseg / grid.sample_rate,
                   "resolution_hz": frf.resolution_hz, "lines": frf.lines,
                   "coherence_median": float(np.median(frf.coherence)),
                   "coherent_share": float(np.mean(coherent)), "support": support,
                   "warnings": list(frf.warnings)}
        if coherent.any():
            k = int(np.argmax(np.where(coherent, g, -np.inf)))
            section.update(peak_gain=float(g[k]), peak_frequency_hz=float(frf.frequency_hz[k]))
        else:
            self.skip("transmissibility.peak_gain", f"no excited line with coherence ≥ {TRANSMISSIBILITY_COHERENCE:g}")
        mc = self.machine
        if mc is not None and mc.linear is not None:
            dense = np.geomspace(frf.frequency_hz[0], frf.frequency_hz[-1], 2000)
            model = np.abs(transmissibility(mc, dense))
            fn = natural_frequency_hz(mc)
            section.update(model=f"passive suspension of preset {mc.name}, the frame rolling about the ground "
                                 f"{mc.plant.frame_height:g} m below its reference point: θ/φ − h s² θ/a_y",
                           model_natural_frequency_hz=fn, model_damping_ratio=damping_ratio(mc),
                           model_peak_gain=float(model.max()), model_peak_frequency_hz=float(dense[np.argmax(model)]))
            if fn:
                above = coherent & (frf.frequency_hz >= 2 * fn)
                if above.any():
                    ratio = g[above] / np.abs(transmissibility(mc, frf.frequency_hz[above]))
                    section["above_resonance_vs_model_db"] = float(np.median(20 * np.log10(ratio)))
                section["warnings"] += _resolution_warning(frf, mc)
        else:
            self.skip("transmissibility.model", "give --preset to draw the passive suspension's θ/φ beside it")
        out["transmissibility"] = section
        self.notes.extend(f"transmissibility: {w}" for w in section["warnings"])

    def parameters(self, out: dict) -> None:
        run = self.run
        if "parameter_events" in run.missing and not run.parameters:
            self.skip("parameter_changes", f"{self.topic('parameter_events')} is not in the bag")
        declared: dict[str, dict] = {}
        changes = []
        for p in run.parameters:
            if p.kind == "declared":
                declared.setdefault(p.node, {})[p.name] = p.value
            else:
                changes.append({"time": p.time, "node": p.node, "name": p.name, "value": p.value, "kind": p.kind})
        out["parameter_changes"] = changes
        out["parameters_declared"] = declared

    def segments(self, out: dict) -> None:
        """The metrics window split at each parameter change: what the loop did before and after."""
        w0, w1 = self.window
        changes = out.get("parameter_changes", [])
        edges = sorted({c["time"] for c in changes if w0 < c["time"] < w1})
        if not edges:
            return
        status = self.run.series("status") if self.run.has("status") else None
        items = []
        for a, b in itertools.pairwise([w0, *edges, w1]):
            seg: dict = {"start": a, "end": b,
                         "changes": [f"{c['node']}: {c['name']} = {c['value']}" for c in changes if c["time"] == a]}
            if self.roll_series is not None:
                t, r, w = self.roll_series
                m = (t >= a) & (t < b)
                if m.sum() > 1:
                    seg["roll_to_ground_rms"] = _weighted_rms(w[m], r[m])
                    seg["roll_to_ground_max"] = float(np.max(np.abs(r[m])))
            if self.tip_series is not None and "tip_height" in out:
                t, h, _ = self.tip_series
                m = (t >= a) & (t < b)
                if m.sum() > 1:
                    seg["tip_f10"] = mx.height_metrics(t[m], h[m], out["tip_height"]["target"]).f10
            if self.actuator_series is not None:
                t, u = self.actuator_series
                m = (t >= a) & (t < b)
                if m.sum() > 1:
                    seg["actuator_travel_per_s"] = float(np.sum(np.abs(np.diff(u[m]))) / (t[m][-1] - t[m][0]))
            if status is not None:
                m = (status.time >= a) & (status.time < b)
                if m.any():
                    sat = (status["saturated_position"][m] > 0.5) | (status["saturated_velocity"][m] > 0.5)
                    seg["time_saturated"] = mx.weighted_share(status.time[m], sat)
                    # the value that held over the segment: its median (the status that reports a
                    # change can reach the bag a step before the parameter event does)
                    seg["sensitivity"] = float(np.median(status["sensitivity"][m]))
            items.append(seg)
        out["segments"] = items

    def diagnostics(self, out: dict) -> None:
        run = self.run
        if not run.diagnostics:
            self.skip("diagnostics", f"{self.topic('diagnostics')} is not in the bag (or empty)")
            out["diagnostics"] = {"episodes": [], "worst": {}}
            return
        end = self.record[1]
        by_name: dict[str, list] = {}
        for d in run.diagnostics:
            by_name.setdefault(d.name, []).append(d)
        episodes, worst = [], {}
        for name, items in by_name.items():
            worst[name] = LEVELS.get(max(d.level for d in items), str(max(d.level for d in items)))
            current = None
            for d in items:
                if d.level != 0 and (current is None or current["level"] != LEVELS.get(d.level, str(d.level))):
                    if current is not None:
                        current["end"] = d.time
                    current = {"name": name, "level": LEVELS.get(d.level, str(d.level)), "message": d.message,
                               "start": d.time, "end": None}
                    episodes.append(current)
                elif d.level == 0 and current is not None:
                    current["end"] = d.time
                    current = None
            last = items[-1].time
            if end - last > DIAGNOSTIC_SILENCE:
                episodes.append({"name": name, "level": "SILENT", "start": last, "end": None,
                                 "message": f"no status after t = {last:.1f} s ({end - last:.1f} s before the end "
                                            "of the record): the node stopped or lost its link"})
                worst[name] = "SILENT" if worst[name] == "OK" else worst[name] + ", then SILENT"
        episodes.sort(key=lambda e: e["start"])
        out["diagnostics"] = {"episodes": self._capped("diagnostic episodes", episodes), "worst": worst,
                              "episode_count": len(episodes)}

    def identity(self, out: dict) -> None:
        scenario = None
        if self.sim is not None and self.sim.labels.get("scenario"):
            scenario = self.sim.labels["scenario"][0]
        out["scenario"] = scenario
        out["source"] = "simulation" if self.sim is not None else "machine"
        out["preset"] = self.machine.name if self.machine is not None else None


def _resolution_warning(frf, machine: Machine) -> list[str]:
    """A warning when the Welch lines are too coarse for the passive resonance's half-power band:
    the measured peak is then flattened (Hann window; Bendat & Piersol's bias −(B_e/B_r)²/3 under 2 %
    needs B_e ≤ 0.245 B_r), so it is a lower bound."""
    fn, zeta = natural_frequency_hz(machine), damping_ratio(machine)
    if not fn or zeta is None or not 0 < zeta < 1:
        return []
    band = 2 * zeta * fn
    enbw = 1.5 * frf.resolution_hz  # Hann window's noise bandwidth
    if enbw <= 0.245 * band:
        return []
    segment = 1.5 / (0.245 * band)
    return [f"lines {frf.resolution_hz:.3g} Hz apart cannot resolve the resonance at {fn:.3g} Hz (half-power "
            f"band {band:.3g} Hz, ζ ≈ {zeta:.2g}): the measured peak there is flattened, a lower bound; segments of "
            f"{segment:.0f} s (a record of at least {2 * segment:.0f} s, --segment) would resolve it"]


def default_label(bag: str | Path) -> str:
    """The bag's name, with its parent's when the name says nothing (runs/demo/bag -> demo/bag)."""
    p = Path(bag).resolve()
    if p.suffix in (".mcap", ".db3"):
        p = p.parent
    return f"{p.parent.name}/{p.name}" if p.name in ("bag", "rosbag", "record", "recording") and p.parent.name \
        else p.name


def infer_preset(run: RunData) -> str | None:
    """The simulator's preset, from its declared parameters or its diagnostics in the bag."""
    for p in run.parameters:
        if p.name == "preset" and p.node.rsplit("/", 1)[-1] == "suspension_sim" and isinstance(p.value, str):
            return p.value
    for d in run.diagnostics:
        if d.name.split(":")[0].endswith("suspension_sim") and d.values.get("preset"):
            return d.values["preset"]
    return None


def evaluate(run: RunData, options: Options | None = None, label: str | None = None) -> Analysis:
    options = options or Options()
    options.check()
    notes: list[str] = []
    machine = None
    if options.preset is not None:
        machine = load_preset(options.preset)
    else:
        guess = infer_preset(run)
        if guess is not None:
            try:
                machine = load_preset(guess)
                notes.append(f"preset '{guess}' taken from the simulator's parameters in the bag")
            except AnalysisError as exc:
                notes.append(f"the bag names preset '{guess}', which cannot be loaded here ({exc}); give --preset")
    ev = _Evaluator(run, options, machine, label or default_label(run.bag))
    ev.notes.extend(notes)
    out: dict = {"label": ev.label}
    ev.identity(out)
    out["bag"] = ev.bag()
    out["window"] = {"start": ev.window[0], "end": ev.window[1]}
    for section in (ev.tip_strikes, ev.roll, ev.estimator, ev.tip_height, ev.slope_changes, ev.actuator, ev.modes, ev.sensors,
                    ev.latency, ev.controller, ev.transmissibility, ev.parameters, ev.segments, ev.diagnostics):
        section(out)
    out["notes"] = ev.notes
    out["not_computed"] = ev.not_computed
    return Analysis(label=ev.label, run=run, options=options, machine=machine, window=ev.window,
                    metrics=clean(out), slope_events=ev.slope_events, frf=ev.frf, tip_series=ev.tip_series,
                    latency_series=ev.latency_series, ranges_roll=ev.ranges_roll, notes=ev.notes,
                    not_computed=ev.not_computed)


def lookup(metrics: dict, path: str):
    """metrics['a']['b'] for 'a.b' (None when absent)."""
    node = metrics
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node
