"""The hover thrust from the take-off's lift-off, and as a vertical disturbance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sav_offboard.core.hover import hover_disturbance_ned, hover_thrust_of, liftoff_hover_thrust
from sav_offboard.frames import GRAVITY_M_S2


def ramp_until_seen(hover: float, start: float, rate_s: float, height_m: float) -> float:
    """A point mass on a floor under a thrust ramp: the thrust when it is ``height_m`` up."""
    dt, t, z, v = 1e-4, 0.0, 0.0, 0.0
    while z < height_m:
        thrust = start + rate_s * t
        acc = GRAVITY_M_S2 * (thrust / hover - 1.0)
        if z <= 0.0 and acc < 0.0:
            acc, v = 0.0, 0.0  # the floor holds it
        v += acc * dt
        z = max(z + v * dt, 0.0)
        t += dt
    return start + rate_s * t


@pytest.mark.parametrize("hover", [0.40, 0.486, 0.60])
def test_the_lift_off_gives_the_hover_thrust_within_half_a_percent(hover: float) -> None:
    rate = 0.15 * 0.5  # the default ramp on a configured hover thrust of 0.5
    seen = ramp_until_seen(hover, 0.3, rate, 0.02)
    assert seen > hover + 0.02  # the ramp ran past the weight before it was seen
    assert liftoff_hover_thrust(seen, rate, 0.02) == pytest.approx(hover, rel=5e-3)


def test_a_disturbance_and_its_hover_thrust_are_each_others_inverse() -> None:
    d = hover_disturbance_ned(0.6, 0.5)
    assert d[0] == d[1] == 0.0 and d[2] == pytest.approx(0.2 * GRAVITY_M_S2)  # heavy: down
    assert hover_thrust_of(float(d[2]), 0.5) == pytest.approx(0.6)
    assert hover_disturbance_ned(0.4, 0.5)[2] < 0.0  # light: up
    assert math.isnan(hover_thrust_of(math.nan, 0.5))
    assert np.all(hover_disturbance_ned(0.5, 0.5) == 0.0)


def test_no_ramp_or_no_height_gives_the_thrust_as_it_is() -> None:
    assert liftoff_hover_thrust(0.55, 0.0, 0.02) == 0.55
    assert liftoff_hover_thrust(0.55, 0.1, 0.0) == 0.55
