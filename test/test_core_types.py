"""The shared vocabulary (boom_slope.core.types): one definition of each type, the messages' own
constants and fields, and keyword-only construction."""
from __future__ import annotations

import dataclasses
import math

import pytest
from boom_slope_msgs.msg import ActuatorCommand as ActuatorCommandMsg
from boom_slope_msgs.msg import BoomRoll
from boom_slope_msgs.msg import ControllerStatus as ControllerStatusMsg

from boom_slope.core import types


def test_every_area_uses_the_one_definition():
    import boom_slope.commission.core as commission
    import boom_slope.control.runtime as runtime
    import boom_slope.control.tip_guard as tip_guard
    import boom_slope.estimation as estimation
    import boom_slope.estimation.roll as roll
    import boom_slope.sim.parts as parts

    assert runtime.RollEstimate is roll.RollEstimate is estimation.RollEstimate is types.RollEstimate
    assert runtime.ActuatorCommand is parts.ActuatorCommand is commission.Command is types.ActuatorCommand
    assert runtime.ControllerStatus is types.ControllerStatus
    assert roll.STATUS_NAMES is types.STATUS_NAMES and runtime.MODE_NAMES is types.MODE_NAMES
    assert tip_guard.GUARD_NAMES is types.GUARD_NAMES


def _message_fields(msg_type) -> set[str]:
    return set(msg_type.get_fields_and_field_types())


@pytest.mark.parametrize("value_type, msg_type", [
    (types.RollEstimate, BoomRoll),
    (types.ActuatorCommand, ActuatorCommandMsg),
    (types.ControllerStatus, ControllerStatusMsg),
])
def test_the_types_mirror_their_messages(value_type, msg_type):
    """Field for field, with the header's stamp as `stamp` (seconds)."""
    names = {f.name for f in dataclasses.fields(value_type)}
    assert names == (_message_fields(msg_type) - {"header"}) | {"stamp"}


def test_the_constants_are_the_messages():
    for name in ("STATUS_OK", "STATUS_COASTING", "STATUS_STALE", "STATUS_NO_DATA"):
        assert getattr(types, name) == getattr(BoomRoll, name), name
    for name in ("MODE_OFF", "MODE_AUTO", "MODE_MANUAL", "MODE_HOLD"):
        assert getattr(types, name) == getattr(ControllerStatusMsg, name), name
    for ours, theirs in (("COMMAND_POSITION", "MODE_POSITION"), ("COMMAND_HOLD", "MODE_HOLD")):
        assert getattr(types, ours) == getattr(ActuatorCommandMsg, theirs), ours
    for name in ("NONE", "LIFT_LEFT", "LIFT_RIGHT", "BOTH_LOW"):
        assert getattr(types, f"GUARD_{name}") == getattr(ControllerStatusMsg, f"TIP_GUARD_{name}"), name
    assert len(types.MODE_NAMES) == 4 and types.MODES_BY_NAME["AUTO"] == types.MODE_AUTO
    assert len(set(types.STATUS_NAMES.values())) == len(types.STATUS_NAMES) == 4


@pytest.mark.parametrize("value_type, args", [
    (types.RollEstimate, (0.0, 0.01, True)),
    (types.ActuatorCommand, (0.0, types.COMMAND_HOLD, 0.1, 0.0, 1.0)),
])
def test_a_positional_construction_is_refused(value_type, args):
    """The two RollEstimates of old had different positional orders: a positional call is an error."""
    with pytest.raises(TypeError):
        value_type(*args)


def test_what_a_consumer_does_not_give_reads_unknown():
    e = types.RollEstimate(stamp=1.0, roll_to_ground=0.02)
    assert e.valid and e.status == types.STATUS_OK and e.sensor_ids == ()
    assert math.isnan(e.frame_roll) and math.isnan(e.tip_height_left) and math.isnan(e.boom_roll)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.stamp = 2.0  # type: ignore[misc]
