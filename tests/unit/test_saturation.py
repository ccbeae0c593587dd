"""Thrust saturation: the vertical part first, the tilt gives way (PX4's priority)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sav_offboard.control.saturation import prioritise_vertical, thrust_acc_max

G = 9.80665


def up_of(roll: float, pitch: float, thrust: float) -> float:
    return thrust * math.cos(roll) * math.cos(pitch)


def heading_of(roll: float, pitch: float) -> float:
    """Direction of the thrust's horizontal part in the yaw frame, rad."""
    return math.atan2(-math.sin(roll), math.cos(roll) * math.sin(pitch))


def test_full_collective_is_g_over_hover() -> None:
    assert thrust_acc_max(0.5, G) == pytest.approx(2 * G)
    assert thrust_acc_max(0.31, G) == pytest.approx(G / 0.31)


def test_a_command_that_fits_is_unchanged() -> None:
    assert prioritise_vertical(0.2, -0.1, 12.0, 15.0) == (0.2, -0.1, 12.0)


@given(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7), st.floats(15.01, 40.0))
def test_beyond_the_maximum_the_height_is_kept_and_the_tilt_gives_way(
        roll: float, pitch: float, thrust: float) -> None:
    t_max = 15.0
    r, p, t = prioritise_vertical(roll, pitch, thrust, t_max)
    assert t == t_max
    wanted_up = up_of(roll, pitch, thrust)
    assert up_of(r, p, t) == pytest.approx(min(wanted_up, t_max), abs=1e-9)
    assert math.hypot(r, p) <= math.hypot(roll, pitch) + 1e-9 or wanted_up >= t_max
    if wanted_up < t_max and abs(roll) + abs(pitch) > 1e-3 and (r, p) != (0.0, 0.0):
        assert heading_of(r, p) == pytest.approx(heading_of(roll, pitch), abs=1e-6)


def test_more_than_full_thrust_straight_up_levels_the_vehicle() -> None:
    assert prioritise_vertical(0.5, 0.3, 40.0, 15.0) == (0.0, 0.0, 15.0)
