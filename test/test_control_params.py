"""The slope controller's parameters: the design file round-trips, and a value that is out of range or
would make the loop unstable is refused with the reason."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.control.analyzer import Analyzer
from boom_slope.control.paper_lead import paper_lead_design
from boom_slope.control.params import (
    SPECS,
    complete_values,
    design_parameters,
    filter_from_values,
    plant_from_values,
    read_param_file,
    validate_values,
    write_param_file,
)
from boom_slope.control.reference import lab_cable_plant
from boom_slope.control.requirements import DesignOptions
from boom_slope.control.runtime import SENSITIVITY_DB_PER_STEP, SENSITIVITY_NOMINAL
from boom_slope.params import ParameterError, check_values


@pytest.fixture(scope="module")
def design():
    lab = lab_cable_plant()
    wp, _ = lab.resonance()
    return paper_lead_design(lab, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp)


@pytest.fixture(scope="module")
def margins(design):
    return Analyzer(design.plant, DesignOptions()).analyse(design).margins


def test_design_file_round_trips(design, tmp_path):
    values = complete_values(design_parameters(design))
    path = tmp_path / "controller.yaml"
    write_param_file(path, values, header="a test design\nsecond line")
    text = path.read_text()
    assert text.startswith("# a test design\n# second line\n/**/slope_controller:")
    back = read_param_file(path)
    assert back == {k: v for k, v in values.items()}
    assert validate_values(back) is None
    filt = filter_from_values(back)
    assert filt.sos == design.increment_filter().sos
    plant = plant_from_values(back)
    assert plant.theta_u == design.plant.theta_u and plant.delay_samples == design.plant.delay_samples


def test_every_value_is_a_ros_parameter_type(design):
    values = complete_values(design_parameters(design))
    for name, value in values.items():
        assert isinstance(value, (bool, int, float, str, list)), name
        if isinstance(value, list):
            assert value and all(type(v) is type(value[0]) for v in value), name


def test_sensitivity_beyond_the_gain_margin_is_refused(design, margins):
    values = complete_values(design_parameters(design))
    # the sensitivity step that eats all of the gain margin
    unstable = SENSITIVITY_NOMINAL + math.ceil(margins.gain_margin_db / SENSITIVITY_DB_PER_STEP + 0.01)
    ok = SENSITIVITY_NOMINAL + math.floor((margins.gain_margin_db - values["min_gain_margin_db"] - 0.5)
                                          / SENSITIVITY_DB_PER_STEP)
    if unstable <= 10:
        reason = validate_values({**values, "sensitivity": float(unstable), "min_gain_margin_db": 0.0})
        assert reason is not None and "unstable" in reason and "sensitivity" in reason
    assert validate_values({**values, "sensitivity": float(min(ok, 10))}) is None
    # with the floor: refused before the loop goes unstable
    floor = margins.gain_margin_db - 1.0
    reason = validate_values({**values, "min_gain_margin_db": floor})
    assert reason is None
    reason = validate_values({**values, "min_gain_margin_db": floor, "sensitivity": 6.0})
    assert reason is not None and "gain margin" in reason


def test_a_filter_that_destabilises_the_plant_is_refused(design):
    values = complete_values(design_parameters(design))
    sos = np.array(values["design.increment_sos"]).reshape(-1, 6)
    sos[0, :3] *= 20.0  # 26 dB more gain
    reason = validate_values({**values, "design.increment_sos": [float(c) for c in sos.ravel()]})
    assert reason is not None and "unstable" in reason
    reason = validate_values({**values, "plant.delay": 1.5})  # the same design with 1.5 s of delay
    assert reason is not None and "gain margin" in reason


def test_malformed_values_are_refused_with_the_reason(design):
    values = complete_values(design_parameters(design))
    assert "multiple of 6" in validate_values({**values, "design.increment_sos": [1.0, 2.0, 3.0]})
    assert "not stable" in validate_values({**values, "design.increment_sos": [1.0, 0, 0, 1.0, -2.0, 1.0]})
    assert "position_min" in validate_values({**values, "limits.position_min": 0.0, "limits.position_max": 0.0})
    no_plant = {**values, "plant.theta_u_num": [0.0]}
    assert "plant" in validate_values(no_plant)
    with pytest.raises(ParameterError, match="above the maximum"):
        check_values(SPECS, {"sensitivity": 11.0})
    with pytest.raises(ParameterError, match="one of"):
        check_values(SPECS, {"mode_on_start": "FAST"})
    with pytest.raises(ParameterError, match="unknown parameter"):
        check_values(SPECS, {"gain": 2.0})


def test_no_design_is_a_valid_state():
    values = complete_values({})
    assert filter_from_values(values) is None and validate_values(values) is None


def test_mode_names_survive_ros_yaml():
    """OFF reaches a node as `false` (YAML 1.1); names in any case and the modes' numbers are taken."""
    from boom_slope.control.runtime import MODES_BY_NAME

    spec = next(s for s in SPECS if s.name == "mode_on_start")
    for given, expected in ((False, "OFF"), ("off", "OFF"), ("Auto", "AUTO"), ("manual", "MANUAL"),
                            (0, "OFF"), (3, "HOLD"), ("HOLD", "HOLD")):
        assert spec.coerce(given) == expected and spec.check(given) is None, given
    for bad in (True, 4, -1, 1.0, "FAST", ""):
        assert spec.check(bad) is not None, bad
    assert set(MODES_BY_NAME) <= set(spec.choices)
    assert "any case" in spec.full_description() and "0 for OFF" in spec.full_description()


def test_a_loop_refusal_states_the_sensitivities_the_design_holds():
    from boom_slope.control.paper_lead import paper_lead_design
    from boom_slope.control.params import (
        design_parameters,
        filter_from_values,
        plant_from_values,
        supported_sensitivities,
        validate_values,
    )
    from boom_slope.control.reference import lab_cable_plant

    lab = lab_cable_plant()
    wp, _ = lab.resonance()
    values = complete_values(design_parameters(paper_lead_design(lab, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp)))
    floors = (values["min_gain_margin_db"], values["min_phase_margin_deg"])
    span = supported_sensitivities(filter_from_values(values), plant_from_values(values), *floors)
    assert span is not None and span[0] <= 5.0 <= span[1]
    from boom_slope.control.params import loop_check
    from boom_slope.control.runtime import sensitivity_gain

    filt, plant = filter_from_values(values), plant_from_values(values)
    for s in (span[0], span[1]):  # the edges pass; a step beyond (inside 1..10) does not
        assert loop_check(filt, plant, sensitivity_gain(s), *floors) is None
    if span[1] < 10.0:
        assert loop_check(filt, plant, sensitivity_gain(min(10.0, span[1] + 0.11)), *floors) is not None
        values["sensitivity"] = 10.0
        assert "holds sensitivity" in validate_values(values)
    values["sensitivity"], values["plant.delay"] = 5.0, 1.9
    assert "holds no sensitivity at all" in validate_values(values)
