"""PX4's custom-mode encoding."""

from __future__ import annotations

import pytest

from sitl.px4.modes import NavState, decode_custom_mode, encode_custom_mode, nav_state_of


@pytest.mark.parametrize(
    ("nav", "main", "sub"),
    [
        (NavState.AUTO_LOITER, 4, 3),
        (NavState.AUTO_TAKEOFF, 4, 2),
        (NavState.AUTO_LAND, 4, 6),
        (NavState.AUTO_RTL, 4, 5),
        (NavState.OFFBOARD, 6, 0),
        (NavState.POSCTL, 3, 0),
        (NavState.ALTCTL, 2, 0),
        (NavState.STABILIZED, 7, 0),
    ],
)
def test_main_mode_in_bits_16_23_sub_mode_in_24_31(nav: NavState, main: int, sub: int) -> None:
    cm = encode_custom_mode(nav)
    assert (cm >> 16) & 0xFF == main
    assert (cm >> 24) & 0xFF == sub
    assert cm & 0xFFFF == 0
    assert decode_custom_mode(cm) is nav


def test_loiter_value_is_px4s() -> None:
    assert encode_custom_mode(NavState.AUTO_LOITER) == 0x03040000


def test_unknown_modes() -> None:
    assert nav_state_of(4, 0) is None
    assert nav_state_of(9, 0) is None
    assert nav_state_of(6, 5) is NavState.OFFBOARD  # sub mode ignored outside AUTO
