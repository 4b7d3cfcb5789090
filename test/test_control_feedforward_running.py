"""The feedforward is judged on the loop as it runs: a design carrying the boom gyro's rate damping
runs with that damping closed around the plant, also when its feedback was designed without it, so
the design's feedforward check (design step) and its rough-field band choice, and the report's
feedforward figures, are computed on the plant with the damping inside (`running_plant`)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.control import design as design_module
from boom_slope.control.analyzer import Analyzer
from boom_slope.control.damping import DampingDesign, damping_gain
from boom_slope.control.damping_design import damped_plant, running_plant
from boom_slope.control.reference import lab_cable_plant
from boom_slope.control.requirements import DesignOptions


def test_running_plant_closes_an_active_damping_once():
    plant = lab_cable_plant()
    wn, zeta = plant.resonance()
    gain = damping_gain(plant.theta_u.dc_gain(), wn, zeta, 0.3)
    damping = DampingDesign(gain=gain, washout=0.1 * wn, loop_rate=plant.loop_rate, lowpass=4.0 * wn)
    assert running_plant(plant, None) is plant
    assert running_plant(plant, DampingDesign(0.0, 0.1 * wn, plant.loop_rate, 4.0 * wn)) is plant  # gain 0: off
    damped = running_plant(plant, damping)
    reference = damped_plant(plant, damping)
    assert damped.theta_u == reference.theta_u and damped.theta_phi == reference.theta_phi
    assert damped.damping_loop == (plant, damping)
    # a plant that has the damping inside already (a design made on it) is run as it is
    assert running_plant(damped, damping) is damped


def _field(plant) -> design_module.RoughField:
    """A rough field whose frame roll is not the ground under the boom: the tractor's roll on its
    tyres at 1.3 Hz and a bump at 0.3 Hz on the frame, a slower undulation under the boom."""
    t = np.arange(0.0, 90.0, plant.period)
    frame = 0.02 * np.sin(2 * math.pi * 0.3 * t) + 0.01 * np.sin(2 * math.pi * 1.3 * t)
    ground = 0.015 * np.sin(2 * math.pi * 0.05 * t + 0.4) + 0.5 * frame * (t > 30.0)
    return design_module.RoughField("synthetic", t, frame, ground)


@pytest.mark.timeout(900)
def test_the_feedforward_is_chosen_and_checked_with_the_rate_damping_closed(monkeypatch):
    plant = lab_cable_plant().with_loop(delay=0.025)
    field = _field(plant)
    seen = {"rough": [], "effect": []}
    rough, effect = design_module.rough_field_rms, design_module.feedforward_effect

    def record_rough(analyzer, design, ff, f):
        seen["rough"].append((analyzer.plant, design))
        return rough(analyzer, design, ff, f)

    def record_effect(analyzer, design):
        seen["effect"].append((analyzer.plant, design))
        return effect(analyzer, design)

    monkeypatch.setattr(design_module, "rough_field_rms", record_rough)
    monkeypatch.setattr(design_module, "feedforward_effect", record_effect)
    ds = design_module.design_all(plant, DesignOptions(rate_damping=True), kinds=("lqg",),
                                  measure_passive=False, rough_field=field)
    result = ds.results["lqg"]
    damping = result.design.damping
    assert damping is not None and damping.active, ds.damping_note
    assert result.design.plant is plant  # the feedback was designed on the plant alone
    assert seen["rough"], ds.feedforward_note
    for analyzed, design in seen["rough"] + seen["effect"]:
        # every feedforward figure is taken on the plant with this design's damping inside
        assert analyzed.damping_loop == (plant, design.damping)
    # and the note's first figure (the feedback alone on the field) is that loop's, computed here
    # independently; on the plant without the damping it would be another
    damped = Analyzer(damped_plant(plant, damping), ds.options)
    alone = math.degrees(rough(damped, result.design, None, field))
    without = math.degrees(rough(Analyzer(plant, ds.options), result.design, None, field))
    assert f"{alone:.3f}° with the feedback alone" in ds.feedforward_note
    assert f"{alone:.3f}" != f"{without:.3f}"

    # the design report's feedforward figures are that loop's too (the design given the feedforward
    # at its own cut-off, whether or not the check above kept it)
    from dataclasses import replace

    from boom_slope.control.feedforward_design import design_feedforward
    from boom_slope.control.report import report

    with_ff = replace(result.design, feedforward=design_feedforward(plant))
    entry = report(replace(ds, results={"lqg": replace(result, design=with_ff)}))["designs"]["lqg"]["feedforward"]
    assert entry["design_step"] == effect(damped, with_ff)["design_step"]
    assert entry["design_step"] != effect(Analyzer(plant, ds.options), with_ff)["design_step"]
