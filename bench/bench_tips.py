"""Tip strikes on hill_drive under each preset's default design (issue 14 item 4), in one run:

- before: the tips pass through the soil (no contact) and the controller is not told the tip heights,
  as on main before tip protection: the share of time a tip is below the soil and how deep;
- contact: the simulator's tip-ground contact (sim.physics.TipContact), the controller as it is
  (its tip guard acts when the estimate carries tip heights): strikes, time in the ground, deepest;
- guard: the same with the tip heights the estimate would carry, extrapolated here from its two
  sensor heights along the boom when the estimator leaves them NaN (until the estimator fills
  them: the `sensing` work), so that the controller's tip guard (min_tip_height 0.2 m) acts.

Prints `name: value` lines.  python bench/bench_tips.py [PRESET ...] [--duration S]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys

PRESETS = ("paper_pendulum", "inuma_sprayer", "trapezium_example", "curved_profile_example", "lab_cable")


class _NoTips:
    """The estimator as on main: the estimates' tip heights unknown (NaN)."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def estimate(self, t):
        e = self._inner.estimate(t)
        return dataclasses.replace(e, tip_height_left=math.nan, tip_height_right=math.nan)


class _ExtrapolatedTips(_NoTips):
    """Tip heights from the estimate's two sensor heights: the ground line through the sensors' feet,
    the tips on the boom's line (the sensors hang mount_z below it)."""

    def __init__(self, inner, plant):
        super().__init__(inner)
        points = plant.model.boom_points
        self._sensor = (points["sensor_left"][0], points["sensor_right"][0])
        self._mount = points["sensor_left"][1]
        self._tip = (points["tip_left"][0], points["tip_right"][0])

    def estimate(self, t):
        e = self._inner.estimate(t)
        if math.isfinite(e.tip_height_left) or not (math.isfinite(e.height_left) and math.isfinite(e.height_right)):
            return e
        (yl, yr), (tl, tr) = self._sensor, self._tip
        slope = (e.height_left - e.height_right) / (yl - yr)
        return dataclasses.replace(e, tip_height_left=e.height_left + (tl - yl) * slope - self._mount,
                                   tip_height_right=e.height_right + (tr - yr) * slope - self._mount)


def main(argv: list[str] | None = None) -> int:
    from boom_slope.sim.compose import load_machine, make_estimator, make_sensors
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.controllers import run_variant

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("presets", nargs="*", default=list(PRESETS))
    parser.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    args = parser.parse_args(argv)
    scenario = load_scenario("hill_drive")
    if args.duration:
        scenario = scenario.with_(duration=args.duration)
    for preset in args.presets:
        machine = load_machine(preset)
        sensors = make_sensors(machine, scenario)
        before = run_variant(scenario, machine, "controller", contact=None,
                             estimator=_NoTips(make_estimator(machine, sensors))).metrics()
        after = run_variant(scenario, machine, "controller").metrics()
        guard = run_variant(scenario, machine, "controller",
                            estimator=_ExtrapolatedTips(make_estimator(machine, sensors), machine.plant)).metrics()
        print(f"{preset}.before.tip_below_soil_share: {before['tip_strike_share']:.4f}")
        print(f"{preset}.before.deepest_m: {before['tip_strike_deepest']:.3f}")
        print(f"{preset}.contact.tip_strikes: {after['tip_strikes']:.0f}")
        print(f"{preset}.contact.tip_in_ground_share: {after['tip_strike_share']:.4f}")
        print(f"{preset}.contact.tip_in_ground_s: {after['tip_strike_time']:.1f}")
        print(f"{preset}.contact.deepest_m: {after['tip_strike_deepest']:.4f}")
        print(f"{preset}.guard.tip_strikes: {guard['tip_strikes']:.0f}")
        print(f"{preset}.guard.tip_in_ground_share: {guard['tip_strike_share']:.4f}")
        print(f"{preset}.guard.tip_in_ground_s: {guard['tip_strike_time']:.1f}")
        print(f"{preset}.guard.deepest_m: {guard['tip_strike_deepest']:.4f}")
        print(f"{preset}.roll_to_ground_rms_deg.before_contact_guard: {math.degrees(before['roll_to_ground_rms']):.2f} "
              f"{math.degrees(after['roll_to_ground_rms']):.2f} {math.degrees(guard['roll_to_ground_rms']):.2f}")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
