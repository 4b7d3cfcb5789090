"""Validated parameters (boom_slope.params + nodes.runtime.ValidatedParameters) seen through the
`boom-slope param` command: a refused value says why and changes nothing, an accepted one is
applied, an integer is taken where a float is declared, cross-parameter checks run."""
from __future__ import annotations

import subprocess

import pytest
from rosgraph_harness import BIN

from boom_slope.params import ParameterError, ParamSpec, check_values

SPECS = [
    ParamSpec("gain", 1.0, "loop gain", unit="rad/rad", minimum=0.0, maximum=10.0),
    ParamSpec("deadband", 0.01, "deadband", unit="rad", minimum=0.0, maximum=0.2),
    ParamSpec("mode_name", "auto", "mode", choices=("auto", "manual")),
]


def test_spec_checks_name_the_problem():
    assert SPECS[0].check(11.0) == "11.0 is above the maximum 10.0 rad/rad (allowed range [0.0, 10.0] rad/rad)"
    assert SPECS[0].check(float("nan")).startswith("must be finite")
    assert SPECS[0].check("x").startswith("expected float")
    assert SPECS[0].check(3) is None  # an int is taken for a float
    assert "not one of" in SPECS[2].check("off")
    with pytest.raises(ParameterError, match="parameter 'nope': unknown parameter"):
        check_values(SPECS, {"nope": 1})
    assert check_values(SPECS, {"gain": 2}) == {"gain": 2.0}
    # an array of floats takes integers (`-p mount:=[0, 1]`); one of integers keeps them, no bool is a number
    floats, ints = ParamSpec("mount", [0.0, 0.0], "m"), ParamSpec("counts", [410, 3685], "counts")
    assert floats.coerce([0, 1]) == [0.0, 1.0] and all(type(v) is float for v in floats.coerce((0, 1)))
    assert ints.coerce([1, 2]) == [1, 2] and all(type(v) is int for v in ints.coerce([1, 2]))
    assert floats.coerce([True, 1]) == [True, 1]


@pytest.fixture
def validated_node(probe):
    from rclpy.node import Node

    from boom_slope.nodes.runtime import ValidatedParameters

    applied = []
    node = Node("param_target", namespace="/boom", context=probe.context)

    def validate(values):
        if values["gain"] * values["deadband"] > 0.5:
            return f"gain {values['gain']} with deadband {values['deadband']} would be unstable"
        return None

    params = ValidatedParameters(node, SPECS, validate=validate, apply=applied.append)
    probe.executor.add_node(node)
    yield node, params, applied
    probe.executor.remove_node(node)
    node.destroy_node()


def cli(*args):
    return subprocess.run([str(BIN / "boom-slope"), "param", *args], capture_output=True, text=True, timeout=60)


def test_param_command_against_validated_parameters(validated_node):
    _node, params, applied = validated_node
    out = cli("get", "param_target", "gain")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1.0"

    out = cli("set", "param_target", "gain", "7")  # an int for a float parameter
    assert out.returncode == 0, out.stderr
    assert params["gain"] == 7.0 and applied[-1]["gain"] == 7.0

    n_applied = len(applied)
    out = cli("set", "param_target", "gain", "12.5")
    # rclpy's own range check (from the descriptor we declared) or ours: either names it and the limit
    assert out.returncode == 1 and "gain" in out.stderr and "10.0" in out.stderr
    out = cli("set", "param_target", "deadband", "0.1")  # 7 * 0.1 > 0.5: the cross check refuses
    assert out.returncode == 1 and "would be unstable" in out.stderr
    assert params["gain"] == 7.0 and params["deadband"] == 0.01 and len(applied) == n_applied

    out = cli("dump", "/boom/param_target")
    assert out.returncode == 0, out.stderr
    import yaml

    dumped = yaml.safe_load(out.stdout)["/boom/param_target"]["ros__parameters"]
    assert dumped["gain"] == 7.0 and dumped["mode_name"] == "auto"

    out = cli("list", "param_target")
    assert "gain: loop gain [rad/rad]" in out.stdout


def test_param_command_names_unknown_nodes_and_parameters(validated_node):
    out = cli("get", "param_target", "nope")
    assert out.returncode == 2 and "has no parameter 'nope'" in out.stderr and "gain" in out.stderr
    out = cli("get", "no_such_node", "gain", "--timeout", "3")
    assert out.returncode == 2 and "node /boom/no_such_node not found" in out.stderr
    assert "/boom/param_target" in out.stderr
