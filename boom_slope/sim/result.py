"""What a simulation returns: recorded series, pings, metrics, JSON and a figure."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SETTLE_BAND = math.radians(0.5)  # "parallel to the field": roll to ground within 0.5°
WARMUP = 2.0  # s before the metrics start: the estimator needs a few pings


@dataclass
class SimResult:
    scenario: str
    variant: str
    preset: str
    seed: int
    h: float
    duration: float
    series: dict[str, np.ndarray]
    pings: dict[str, dict[str, np.ndarray]]
    integrator: dict
    wall_time: float
    parts: dict[str, str]
    machine: dict
    notes: dict = field(default_factory=dict)
    frequency: np.ndarray | None = None
    cpu_time: float = math.nan  # the loop's process CPU time: less disturbed by a busy machine

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else math.inf

    @property
    def cpu_realtime_factor(self) -> float:
        """Simulated seconds per second of the process's CPU time."""
        return self.duration / self.cpu_time if self.cpu_time > 0 else math.inf

    def settling_time(self, band: float = SETTLE_BAND) -> float:
        """Time after which |roll to ground| stays within `band` (inf if it never does)."""
        t, r = self.series["t"], np.abs(self.series["roll_to_ground"])
        outside = np.nonzero(r > band)[0]
        if outside.size == 0:
            return 0.0
        last = outside[-1]
        return math.inf if last == len(t) - 1 else float(t[last + 1])

    def metrics(self) -> dict[str, float]:
        s = self.series
        t = s["t"]
        keep = t >= min(WARMUP, 0.5 * t[-1])
        rtg = s["roll_to_ground"][keep]
        rtf = s["roll_to_field"][keep]
        nominal = self.machine["rest_tip_height"]
        tips = np.concatenate([s["tip_height_left"][keep], s["tip_height_right"][keep]]) - nominal
        u = s["actuator_position"]
        speed = np.abs(s["actuator_velocity"])
        tail = t >= t[-1] - min(5.0, 0.25 * t[-1])
        from boom_slope.analysis.metrics import tip_strikes

        # safety events over the whole run (the estimator's warm-up does not excuse a tip in the soil)
        strikes = tip_strikes(t, s["tip_height_left"], s["tip_height_right"])
        out = {
            # first: a tip in the soil is the failure that matters most (the contact holds it there)
            "tip_strikes": float(strikes.count),
            "tip_strike_time": strikes.time,
            "tip_strike_share": strikes.share,
            "tip_strike_deepest": strikes.deepest,
            # a cable that would have to push has gone slack: the model (both halves taut) no longer holds
            **_cable_slack(t, s.get("cable_tension_left"), s.get("cable_tension_right")),
            "roll_to_ground_rms": _rms(rtg),
            "roll_to_ground_max": float(np.max(np.abs(rtg))),
            "roll_to_field_rms": _rms(rtf),
            "final_roll_to_ground": float(np.mean(s["roll_to_ground"][tail])),
            "settling_time": self.settling_time(),
            "tip_height_error_rms": _rms(tips),
            "tip_within_0_10_m": float(np.mean(np.abs(tips) <= 0.10)),
            "tip_within_0_25_m": float(np.mean(np.abs(tips) <= 0.25)),
            "actuator_travel": float(np.sum(np.abs(np.diff(u)))),
            "actuator_speed_max": float(np.max(speed)),
            "time_at_max_speed": float(np.mean(speed >= 0.98 * self.machine["max_speed"])),
            "motor_power_max": float(np.max(s["motor_power"])),
            "delivered_power_max": float(np.max(s["actuator_power"])),
            "estimate_valid_share": float(np.mean(s["estimate_valid"][keep])),
            "realtime_factor": self.realtime_factor,
        }
        for side, p in self.pings.items():
            n = max(len(p["t"]), 1)
            out[f"pings_{side}"] = float(len(p["t"]))
            out[f"no_echo_rate_{side}"] = float(np.sum(np.isposinf(p["reported"])) / n)
            out[f"false_echo_rate_{side}"] = float(np.sum(p["outcome"] == 2) / n)
        return out

    def to_dict(self, series: bool = False) -> dict:
        out = {
            "scenario": self.scenario, "variant": self.variant, "preset": self.preset, "seed": self.seed,
            "plant_step": self.h, "duration": self.duration, "wall_time": self.wall_time,
            "cpu_time": self.cpu_time,
            "metrics": self.metrics(), "integrator": self.integrator, "parts": self.parts,
            "machine": self.machine, "notes": self.notes,
        }
        if series:
            out["series"] = {k: v.tolist() for k, v in self.series.items()}
        return _finite(out)


def _cable_slack(t, left, right) -> dict[str, float]:
    """Time with a cable half slack (tension <= 0), how often one went slack, the lowest tension; NaN
    without cables."""
    if left is None or right is None or not np.any(np.isfinite(left)):
        return {"cable_slack_time": math.nan, "cable_slack_events": math.nan, "cable_tension_min": math.nan}
    from boom_slope.analysis.metrics import sample_weights

    low = np.minimum(left, right)
    slack = low <= 0.0
    events = int(slack[0]) + int(np.sum(slack[1:] & ~slack[:-1]))
    return {"cable_slack_time": float(np.sum(sample_weights(t)[slack])), "cable_slack_events": float(events),
            "cable_tension_min": float(np.min(low))}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def _finite(value):
    """JSON has no inf/nan: write them as strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def plot(results: list[SimResult], path: str | Path) -> Path:
    """One figure for the variants of a scenario: the ground and the boom, roll to ground, the actuator
    and its power (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deg = 180.0 / math.pi
    first = results[0]
    colours = {"controller": "tab:blue", "passive": "tab:red", "dampers": "tab:green"}
    colour = [colours.get(r.variant, f"C{i + 3}") for i, r in enumerate(results)]
    fig, axes = plt.subplots(4, 1, figsize=(11, 11), sharex=True, constrained_layout=True)
    s = first.series
    t = s["t"]
    ax = axes[0]
    ax.plot(t, s["frame_roll"] * deg, color="0.7", lw=0.7, label="frame roll")
    ax.plot(t, s["field_slope"] * deg, color="k", lw=1.6, label="field slope under the boom")
    for r, c in zip(results, colour):
        ax.plot(r.series["t"], r.series["boom_roll"] * deg, lw=1.0, color=c, label=f"boom roll ({r.variant})")
    ax.set_ylabel("angle [°]")
    ax.set_title(f"{first.scenario} on {first.preset} (seed {first.seed})")
    ax.legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.85)
    ax = axes[1]
    est = s["estimate_roll"] * deg
    if np.any(np.isfinite(est)) and first.variant == "controller":
        ax.plot(t, est, lw=0.5, color="0.6", label="estimate used by the controller")
    for r, c in zip(results, colour):
        ax.plot(r.series["t"], r.series["roll_to_ground"] * deg, lw=1.0, color=c, label=f"true ({r.variant})")
    ax.axhspan(-SETTLE_BAND * deg, SETTLE_BAND * deg, color="tab:green", alpha=0.12, label="±0.5°")
    ax.set_ylabel("roll to ground [°]")
    ax.legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.85)
    ax = axes[2]
    unit = first.machine["actuator_unit"]
    for r, c in zip(results, colour):
        ax.plot(r.series["t"], r.series["actuator_position"], lw=1.0, color=c, label=f"actuator ({r.variant})")
    lo, hi = first.machine["stroke"]
    ax.axhline(lo, color="0.5", ls=":", lw=0.8)
    ax.axhline(hi, color="0.5", ls=":", lw=0.8, label="end stops")
    ax.set_ylabel(f"actuator [{unit}]")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    ax = axes[3]
    for r, c in zip(results, colour):
        ax.plot(r.series["t"], r.series["motor_power"], lw=0.8, color=c, label=f"motor power ({r.variant})")
    ax.axhline(first.machine["max_power"], color="tab:red", ls="--", lw=0.8,
               label=f"motor's maximum {first.machine['max_power']:.0f} W")
    ax.set_ylabel("power [W]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    if first.frequency is not None and np.all(np.diff(first.frequency) > 0):
        t_steps = np.arange(len(first.frequency)) * first.h
        freq = first.frequency
        top = axes[0].secondary_xaxis("top", functions=(lambda x: np.interp(x, t_steps, freq),
                                                         lambda f: np.interp(f, freq, t_steps)))
        top.set_xlabel("shaker frequency [Hz]")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
