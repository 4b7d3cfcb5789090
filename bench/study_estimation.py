"""Studies behind the sensing figures of the README (issue 13): what was tried against the two goals
`bench_estimation.py` reports as missed, and what it measured. Hill_drive on lab_cable, passive
boom, the estimate sampled every plant step, as in `bench_estimation.py`.

* `instant`: 5 sensors, 20 % dropouts on the one at +0.9 m, ranges only, that sensor's false echoes
  off in both runs (`isolated`): every sensor's height taken to the newest sample's instant before
  the ground fit, by each sensor's tracker rate (`instant_tracker_*`), by the recent fits' line rates
  (`instant_line_*`), or each height weighted down with its age (`instant_age_*`), against the
  estimator as it is (`instant_none_*`): `error_rms_mrad` (no dropouts), `max_step_mrad` (the largest
  step the dropouts add), `step_to_noise`; and the truth's roll-to-ground rate (`skew.*`);
* `frame`: whether the frame IMU's roll rate says how the ground line's slope under the boom changes
  (`frame.*`: RMS rates of the ground's slope, the frame's roll and their difference; what is left of
  the ground's rate after the frame's, low-passed with 0.2 to 4 s);
* `trust`: both IMUs, `slope_rate_noise` swept (the gyro's faults counted: none is expected), on
  the crop and on the soil alone (`trust.<q>.<crop|soil>.error_rms_mrad`);
* `bound`: the non-causal Wiener bound (any delay allowed) on the ground line's slope from the ranges'
  roll with a perfect gyro, through the ranges-only estimate's own error once shifted by its delay
  (what is left when the boom's motion is known) and that error's spectrum (`bound.<crop|soil>.*`;
  `with_mean_mrad` adds the error's mean, which no filter removes; `with_mean_ratio` over the
  ranges-only estimate's error RMS);
* `gravity`: the frame's and the boom's absolute roll from their raw IMUs (the complementary filter,
  `imu_gravity_tau` swept) against the simulated truth, on hill_drive and turn_on_slope
  (`gravity.<tau>.<scenario>.<frame|boom>_roll_error_rms_mrad`): a short tau lets the lateral
  acceleration of the mounting point (the tractor rocking on its tyres, the turn's centripetal
  acceleration) tilt the apparent gravity; a long one lets the gyro's bias offset the roll by bias x tau;
* `lever`: the frame IMU's absolute roll with and without its lever arm about the frame's roll axis taken
  out of its accelerometer (`frame_imu_lever_arm`), `imu_gravity_tau` 1, 2 and 4 s, on hill_drive and
  turn_on_slope (`lever.<on|off>.<tau>.<scenario>.frame_roll_error_rms_mrad`).

    python bench/study_estimation.py [--only instant,frame,trust,bound,gravity,lever] [--duration 120]

Prints `name: value` lines. Experiments, not the product: the variants live here as subclasses.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_estimation as be  # the same scenario helpers and figures

STUDIES = ("instant", "frame", "trust", "bound", "gravity", "lever")
GRAVITY_TAUS = (0.5, 1.0, 2.0, 4.0, 8.0)
LEVER_TAUS = (1.0, 2.0, 4.0)
AGE_TAU = 0.45  # s: hill_drive's canopy texture correlation length (1.5 m) at 12 km/h
TRUST_LEVELS = (0.05, 0.02, 0.01, 0.005, 0.003)
LOW_PASS = (0.2, 0.5, 1.0, 2.0, 4.0)  # s


def _scenario(duration: float):
    from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

    base = load_scenario("hill_drive").with_(duration=duration)
    raw = dict(base.raw)
    raw["timing"] = {**(raw.get("timing") or {}), "controller_rate": 100.0, "record_rate": 100.0}
    return scenario_from_mapping(raw, base.name, base.source)


def _instant_variants():
    """RollEstimator subclasses whose ground fit takes each height to the newest sample's instant."""
    from boom_slope.estimation import roll as r

    class Instant(r.RollEstimator):
        def heights(self, newest: float) -> tuple[dict, dict | None]:
            raise NotImplementedError

        def _fit_inner(self):
            cfg = self.config
            newest = max(f.stamp for f in self.sides.values() if f.stamp is not None)
            points, prior = self.heights(newest)
            slope, weights, residual = r.ground_fit_weights(points, cfg.gate_min_deviation, self._fit_scatter(), prior)
            self._record_fit_residuals(points, [i for i, w in weights.items() if w == (prior or {}).get(i, 1.0)], slope)
            # the line's intercept too: the estimate's tip heights are taken over the fitted line
            intercept = r._weighted_line(points, {i: w for i, w in weights.items() if w > 0.0})[1]
            return math.atan(slope), {i: w > 0.0 for i, w in weights.items()}, residual, intercept

        def fresh(self, newest: float):
            return {sid: f for sid, f in self.sides.items()
                    if f.height is not None and newest - f.stamp <= self.config.timeout}

    class Tracker(Instant):
        def heights(self, newest):  # each sensor's own constant-velocity tracker's rate
            return {sid: (self.positions[sid], f.height + f._x[1] * (newest - f.stamp))
                    for sid, f in self.fresh(newest).items()}, None

    class Line(Instant):
        def heights(self, newest):  # the recent fits' rates of slope and mean height: the boom's motion
            roll_rate = height_rate = 0.0
            if len(self._pairs) >= 2:
                pairs = list(self._pairs)
                recent = [p for p in pairs if p[0] >= pairs[-1][0] - self.config.rate_window] or pairs[-2:]
                recent = recent if len(recent) >= 2 else pairs[-2:]
                roll_rate = r._slope([(p[0], math.tan(p[1])) for p in recent])
                height_rate = r._slope([(p[0], p[2]) for p in recent])
            mid = 0.5 * (self.config.y_left + self.config.y_right)
            return {sid: (self.positions[sid], f.height + (height_rate + roll_rate * (self.positions[sid] - mid))
                          * (newest - f.stamp)) for sid, f in self.fresh(newest).items()}, None

    class Age(Instant):
        def heights(self, newest):  # the last heights, weighted by how much of the texture they still share
            fresh = self.fresh(newest)
            prior = {sid: 1.0 / (1.0 + 2.0 * (1.0 - math.exp(-(newest - f.stamp) / AGE_TAU)))
                     for sid, f in fresh.items()}
            return {sid: (self.positions[sid], f.height) for sid, f in fresh.items()}, prior

    return {"none": r.RollEstimator, "tracker": Tracker, "line": Line, "age": Age}


def study_instant(scenario, machine) -> None:
    from boom_slope.sim.compose import make_estimator, run_variant, with_inner_sensors

    five = with_inner_sensors(machine, 5)
    quiet = be.with_sensor(scenario, be.DROPOUT_SENSOR, false_echo_probability=0.0)
    dropping = be.with_sensor(quiet, be.DROPOUT_SENSOR, dropout_probability=be.DROPOUT_PROBABILITY)
    config = make_estimator(five).config
    for name, cls in _instant_variants().items():
        series = {}
        for label, scen in (("clean", quiet), ("dropping", dropping)):
            result = run_variant(scen, five, "passive", imus=be.SETS["ranges_only"], estimator=cls(config))
            s = result.series
            keep = (s["t"] > be.LEAD_IN) & (s["estimate_valid"] > 0.5)
            series[label] = (np.where(keep, s["estimate_roll"], np.nan), be.fitted_truth(scen, five, result))
        (a, truth), (b, _) = series["clean"], series["dropping"]
        ok = np.isfinite(a)
        error = 1e3 * float(np.sqrt(np.mean((a[ok] - truth[ok]) ** 2)))
        added = b - a
        steps = np.abs(np.diff(added))
        max_step = 1e3 * float(np.nanmax(steps))
        print(f"instant_{name}.error_rms_mrad: {error:.3f}", flush=True)
        print(f"instant_{name}.max_step_mrad: {max_step:.3f}", flush=True)
        print(f"instant_{name}.step_to_noise: {max_step / error:.3f}", flush=True)
        if name == "none":
            t = np.arange(len(truth)) * (1.0 / 100.0)
            rate = np.gradient(truth, t)[t > be.LEAD_IN]
            print(f"skew.roll_to_ground_rate_rms_rad_s: {float(np.sqrt(np.mean(rate ** 2))):.4f}", flush=True)


def _passive(scenario, machine, imus, estimator=None):
    from boom_slope.sim.compose import make_estimator, run_variant

    return run_variant(scenario, machine, "passive", imus=imus, estimator=estimator or make_estimator(machine))


def study_frame(scenario, machine) -> None:
    from scipy.signal import lfilter

    result = _passive(scenario, machine, be.SETS["both_imus"])
    s = result.series
    h = result.h
    keep = s["t"] > be.LEAD_IN
    ground = s["boom_roll"] - s["roll_to_ground"]  # slope of the ground line under the sensors

    def rms(x):
        x = x[keep]
        return 1e3 * float(np.sqrt(np.mean((x - x.mean()) ** 2)))

    ground_rate = np.gradient(ground, h)
    print(f"frame.ground_slope_rate_rms_mrad_s: {rms(ground_rate):.2f}")
    print(f"frame.frame_roll_rate_rms_mrad_s: {rms(s['frame_roll_rate']):.2f}")
    print(f"frame.frame_to_ground_rate_rms_mrad_s: {rms(np.gradient(s['frame_roll'] - ground, h)):.2f}")
    for tau in LOW_PASS:
        a = math.exp(-h / tau)
        low = lfilter([1.0 - a], [1.0, -a], s["frame_roll_rate"])
        print(f"frame.ground_rate_left_after_frame_low_pass_{tau:g}s_rms_mrad_s: {rms(ground_rate - low):.2f}",
              flush=True)


def study_trust(scenario, machine) -> None:
    import dataclasses

    from boom_slope.estimation.roll import RollEstimator
    from boom_slope.sim.compose import make_estimator

    bare = be.without_canopy_echoes(scenario)
    for q in TRUST_LEVELS:
        for label, scen in (("crop", scenario), ("soil", bare)):
            estimator = RollEstimator(dataclasses.replace(make_estimator(machine).config, slope_rate_noise=q))
            s = _passive(scen, machine, be.SETS["both_imus"], estimator).series
            keep = (s["t"] > be.LEAD_IN) & (s["estimate_valid"] > 0.5)
            error = s["estimate_roll"][keep] - s["roll_to_ground"][keep]
            print(f"trust.{q:g}.{label}.error_rms_mrad: {1e3 * float(np.sqrt(np.mean(error ** 2))):.3f}", flush=True)
            print(f"trust.{q:g}.{label}.gyro_faults: {estimator.fusion.faults}", flush=True)


def study_bound(scenario, machine) -> None:
    from scipy.signal import welch

    for label, scen in (("crop", scenario), ("soil", be.without_canopy_echoes(scenario))):
        result = _passive(scen, machine, be.SETS["ranges_only"])
        s = result.series
        keep = s["t"] > be.LEAD_IN
        # the ranges' own error, less their delay (a gyro knows the boom's motion the delay costs)
        lag = max(0, round(be.delay_of(s["estimate_roll"][keep], s["roll_to_ground"][keep], result.h) / result.h))
        estimate = s["estimate_roll"][keep][lag:]
        truth = s["roll_to_ground"][keep][: len(estimate)]
        error = estimate - truth
        ground = (s["boom_roll"] - s["roll_to_ground"])[keep][: len(estimate)]
        f, s_ground = welch(ground - ground.mean(), 1.0 / result.h, nperseg=2048)
        _, s_error = welch(error - error.mean(), 1.0 / result.h, nperseg=2048)
        bound = float(np.sqrt(np.sum(s_ground * s_error / (s_ground + s_error)) * (f[1] - f[0])))
        share = np.cumsum(s_error) / np.sum(s_error)
        rms = float(np.sqrt(np.mean((s["estimate_roll"] - s["roll_to_ground"])[keep] ** 2)))
        with_mean = math.hypot(bound, float(error.mean()))
        print(f"bound.{label}.ranges_only_error_rms_mrad: {1e3 * rms:.3f}")
        print(f"bound.{label}.ranges_only_delay_steps: {lag}")
        print(f"bound.{label}.aligned_error_rms_mrad: {1e3 * float(np.sqrt(np.mean(error ** 2))):.3f}")
        print(f"bound.{label}.ranges_only_error_mean_mrad: {1e3 * float(error.mean()):.3f}")
        print(f"bound.{label}.error_half_power_below_hz: {f[np.searchsorted(share, 0.5)]:.3f}")
        print(f"bound.{label}.wiener_bound_mrad: {1e3 * bound:.3f}")
        print(f"bound.{label}.with_mean_mrad: {1e3 * with_mean:.3f}")
        print(f"bound.{label}.with_mean_ratio: {with_mean / rms:.3f}", flush=True)


class _AbsoluteRolls:
    """The estimator, its absolute frame and boom rolls kept (t, frame, boom) at every estimate."""

    def __init__(self, inner):
        self.inner, self.update, self.update_inertial = inner, inner.update, inner.update_inertial
        self.rows: list[tuple[float, float, float]] = []

    def estimate(self, t):
        e = self.inner.estimate(t)
        if e is not None:
            self.rows.append((t, e.frame_roll, e.boom_roll))
        return e


def _absolute_roll_errors(scenario, machine, config) -> dict[str, float]:
    """The frame's and the boom's absolute roll error RMS [mrad] of an estimator with `config`, both
    IMUs fitted, passive boom, after the lead-in, against the simulated truth."""
    from boom_slope.estimation.roll import RollEstimator

    spy = _AbsoluteRolls(RollEstimator(config))
    s = _passive(scenario, machine, be.SETS["both_imus"], spy).series
    rows = np.array(spy.rows)
    keep = (rows[:, 0] > 2 * be.LEAD_IN) & np.isfinite(rows[:, 1]) & np.isfinite(rows[:, 2])
    out = {}
    for column, name in ((1, "frame"), (2, "boom")):
        truth = np.interp(rows[keep, 0], s["t"], s[f"{name}_roll"])
        out[name] = 1e3 * float(np.sqrt(np.mean((rows[keep, column] - truth) ** 2)))
    return out


def study_gravity(scenario, machine) -> None:
    import dataclasses

    from boom_slope.sim.compose import make_estimator
    from boom_slope.sim.scenario import load_scenario

    turn = load_scenario("turn_on_slope")
    config = make_estimator(machine).config
    for tau in GRAVITY_TAUS:
        for scen in (scenario, turn):
            errors = _absolute_roll_errors(scen, machine, dataclasses.replace(config, imu_gravity_tau=tau))
            for name, error in errors.items():
                print(f"gravity.{tau:g}.{scen.name}.{name}_roll_error_rms_mrad: {error:.2f}", flush=True)


def study_lever(scenario, machine) -> None:
    import dataclasses

    from boom_slope.sim.compose import make_estimator
    from boom_slope.sim.scenario import load_scenario

    turn = load_scenario("turn_on_slope")
    config = make_estimator(machine).config
    print(f"lever.frame_imu_lever_m: {list(dataclasses.replace(config, frame_imu_lever_arm=True).frame_imu_lever)}")
    for tau in LEVER_TAUS:
        for on in (False, True):
            for scen in (scenario, turn):
                errors = _absolute_roll_errors(scen, machine,
                                               dataclasses.replace(config, imu_gravity_tau=tau, frame_imu_lever_arm=on))
                print(f"lever.{'on' if on else 'off'}.{tau:g}.{scen.name}.frame_roll_error_rms_mrad: "
                      f"{errors['frame']:.2f}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="lab_cable")
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--only", default=",".join(STUDIES), help="comma-separated: " + ", ".join(STUDIES))
    args, _ = parser.parse_known_args(argv)
    chosen = [x.strip() for x in args.only.split(",") if x.strip()]
    unknown = sorted(set(chosen) - set(STUDIES))
    if unknown:
        parser.error(f"--only: unknown {', '.join(unknown)} (choose from {', '.join(STUDIES)})")
    from boom_slope.sim.compose import load_machine

    scenario, machine = _scenario(args.duration), load_machine(args.preset)
    print(f"scenario: {scenario.name} on {args.preset}, {args.duration:g} s, passive suspension")
    for name in chosen:
        globals()[f"study_{name}"](scenario, machine)
    return 0


if __name__ == "__main__":
    sys.exit(main())
