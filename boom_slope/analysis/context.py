"""One analysis in progress: the run, its options and machine, the metrics window, and what the
sections (boom_slope.analysis.sections) leave for each other, the figures and the notes.

The sources a section judges on, best first: the simulator's ground truth (`sim`, sim/state), what
the machine measured (`est`, the roll estimate), or a bag of ranges only (`ranges`, the two
distances paired as the estimator pairs them, with the preset's geometry)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from boom_slope.analysis.options import AnalysisError, Options
from boom_slope.analysis.ranges_only import PairedHeights, pair_ranges
from boom_slope.analysis.rundata import RunData, Series, role_topic

if TYPE_CHECKING:  # the machine is the simulator's; sim is imported only when a preset is loaded
    from boom_slope.estimation.roll import RollEstimatorConfig
    from boom_slope.identification.frf import FrequencyResponse
    from boom_slope.sim.compose import Machine

MAX_LISTED = 200  # spans and episodes listed in the metrics; the rest counted


class RunContext:
    """The shared state of one evaluation (`evaluate` makes it, each section reads and adds to it)."""

    def __init__(self, run: RunData, options: Options, machine: Machine | None, label: str):
        self.run, self.options, self.machine, self.label = run, options, machine, label
        self.notes: list[str] = list(run.notes)
        self.not_computed: dict[str, str] = {}
        # left by the sections for the figures and for each other
        self.slope_events: list[dict] = []
        self.frf: FrequencyResponse | None = None
        self.tip_series: tuple[np.ndarray, np.ndarray, str] | None = None  # (t, heights n×2, 'tip'/'sensor')
        self.roll_series: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (t, roll, weights)
        self.actuator_series: tuple[np.ndarray, np.ndarray] | None = None  # (t, position)
        self.latency_series: dict[str, np.ndarray] = {}
        self.ranges_roll: tuple[np.ndarray, np.ndarray] | None = None  # (t, roll, NaN where unpaired)
        self._estimator: RollEstimatorConfig | None = None  # of the preset, when needed
        self.sim: Series | None = run.series_by_role.get("sim_state") if run.has("sim_state") else None
        self.est: Series | None = run.series_by_role.get("estimate") if run.has("estimate") else None
        self.ranges: PairedHeights | None = self._ranges() if self.sim is None and self.est is None else None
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
        judged = self.sim if self.sim is not None else self.est
        if judged is not None and len(judged.time) and judged.time[0] > self.window[0] + 0.5:
            # t = 0 is the scenario's start: a recorder that joined late leaves its transient out
            self.notes.append(f"{self.topic('sim_state' if self.sim is not None else 'estimate')} begins at "
                              f"t = {judged.time[0]:.3g} s, after the metrics window's start ({self.window[0]:.3g} s): "
                              "the recorder joined late, and what happened before is not judged")

    def topic(self, role: str) -> str:
        return role_topic(role, self.run.namespace)

    def estimator_config(self) -> RollEstimatorConfig | None:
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

    def _ranges(self) -> PairedHeights | None:
        """A bag of ranges only: the heights the estimator would take (range + the preset's offset),
        paired as it pairs them, or None with the reason said."""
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
        config = self.estimator_config()
        if config is None:
            return None
        series = [self.run.series(r) for r in sides]
        t, rl, rr, paired = pair_ranges((series[0].time, series[0]["range"]), (series[1].time, series[1]["range"]),
                                        config.max_pair_age)
        if not paired.any():
            self.notes.append(f"the two sensors never gave distances within {config.max_pair_age:g} s of each other "
                              "(max_pair_age): no roll or tip heights from the ranges")
            return None
        source = (f"{series[0].topic} and {series[1].topic} paired as the estimator pairs them (each side's latest "
                  f"distance, at most max_pair_age = {config.max_pair_age:g} s apart, else a gap; no outlier gate) "
                  f"with preset {self.machine.name}'s geometry")
        return PairedHeights(time=t, height_left=rl + config.offset_left, height_right=rr + config.offset_right,
                             paired=paired, config=config, source=source)

    def skip(self, key: str, reason: str) -> None:
        """A figure not computed, and why (metrics["not_computed"])."""
        self.not_computed[key] = reason

    def capped(self, what: str, items: list[Any]) -> list[Any]:
        """The first MAX_LISTED of a list that can grow with the record (a flapping status)."""
        if len(items) > MAX_LISTED:
            self.notes.append(f"{len(items)} {what}: the first {MAX_LISTED} are listed")
            return items[:MAX_LISTED]
        return items

    def in_window(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.window[0]) & (t <= self.window[1])
