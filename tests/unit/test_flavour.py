"""PX4's mode encoding and bytewise parameter packing, as the daemon reads them."""

import struct

import pytest

from sav_offboard.fcu.flavour import MAV_AUTOPILOT_PX4, Px4Flavour, flavour_for


def test_px4_offboard_is_main_mode_6_in_bits_16_to_23() -> None:
    px4 = Px4Flavour()
    assert px4.is_offboard(6 << 16)
    assert not px4.is_offboard((4 << 16) | (3 << 24))  # AUTO.LOITER
    assert px4.mode_name((4 << 16) | (3 << 24)) == "AUTO.LOITER"
    assert px4.mode_name(3 << 16) == "POSCTL"
    cmd = px4.offboard_mode()
    assert (cmd.param1, cmd.param2, cmd.param3) == (1.0, 6.0, 0.0)


@pytest.mark.parametrize("value", [0, 1, 7, -3, 123456, 2**31 - 1])
def test_px4_int32_travels_as_its_bytes(value: int) -> None:
    px4 = Px4Flavour()
    wire = px4.encode_param(value, 6)
    assert struct.pack("<f", wire) == struct.pack("<i", value)
    assert px4.decode_param(wire, 6) == value


def test_px4_float_travels_as_a_float32() -> None:
    px4 = Px4Flavour()
    assert px4.encode_param(0.31, 9) == struct.unpack("<f", struct.pack("<f", 0.31))[0]
    assert px4.decode_param(0.5, 9) == 0.5


def test_unknown_autopilot_is_refused_by_name() -> None:
    assert flavour_for(MAV_AUTOPILOT_PX4).name == "px4"
    with pytest.raises(ValueError, match="autopilot 8"):
        flavour_for(8)
