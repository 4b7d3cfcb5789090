"""The controller's relay of an outside run's commands (boom_slope.control.external), without ROS."""
from __future__ import annotations

import math

import pytest

from boom_slope.control.external import EXTERNAL_COMMAND_HORIZON, EXTERNAL_COMMAND_TIMEOUT, ExternalCommands
from boom_slope.control.runtime import ControllerSettings
from boom_slope.core.types import COMMAND_HOLD, COMMAND_POSITION


def test_outside_commands_play_by_their_stamps_and_a_new_plan_replaces_the_rest():
    """ExternalCommands (pure): a plan sent ahead plays as the clock reaches each stamp, carried on
    along its velocity in between; a later-sent command replaces those stamped at or after it; a
    plan run out leaves nothing to relay after EXTERNAL_COMMAND_TIMEOUT; far-future stamps are refused."""
    settings = ControllerSettings(position_min=-0.5, position_max=0.5, max_velocity=1.0)
    ext = ExternalCommands()
    P, H = COMMAND_POSITION, COMMAND_HOLD
    for k in range(10):  # sent at t = 0 for 0.5 .. 0.95 s: x = 0.1 t, v = 0.1
        assert ext.add(0.0, 0.5 + 0.05 * k, P, 0.1 * (0.5 + 0.05 * k), 0.1, 2.0)
    assert ext.at(0.49, settings) is None  # nothing due yet
    c = ext.at(0.52, settings)
    assert c.mode == COMMAND_POSITION and c.position == pytest.approx(0.052) and c.max_velocity == 1.0
    assert ext.at(0.8, settings).position == pytest.approx(0.08)
    # an abort decided at 0.85: a hold from there replaces the rest of the plan
    assert ext.add(0.6, 0.85, H, 0.085, 0.0, 0.2)
    assert ext.at(0.9, settings).mode == COMMAND_HOLD and [b[0] for b in ext.buffer] == [0.85]
    assert ext.at(0.85 + EXTERNAL_COMMAND_TIMEOUT + 0.01, settings) is None  # run out: the controller holds
    # clipped to the stroke, no velocity towards the stop; refused: far ahead, not finite, unknown mode
    assert ext.add(2.0, 2.0, P, 0.7, 0.3, 1.0)
    c = ext.at(2.01, settings)
    assert c.position == 0.5 and c.velocity == 0.0
    assert not ext.add(3.0, 3.0 + EXTERNAL_COMMAND_HORIZON + 0.1, P, 0.0, 0.0, 1.0)
    assert not ext.add(3.0, 3.0, P, math.nan, 0.0, 1.0)
    assert not ext.add(3.0, 3.0, 7, 0.0, 0.0, 1.0)
