"""Take-off and landing with the configured hover thrust 20 % off the truth, both ways.

The SITL's ``hover-heavy`` (true hover command 0.60) and ``hover-light`` (0.40) keep the
FCU's MPC_THR_HOVER / MOT_THST_HOVER, and so the daemon's hover thrust, at 0.50. Judged
by the simulator's truth (``sitl-result.json``'s ``vehicle``): the take-off's fastest
climb (a jump off the floor shows there) and the touchdown speed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

TAKEOFF_CLIMB_MAX_M_S = 0.35
TOUCHDOWN_MAX_M_S = 0.2


@pytest.mark.integration
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("scenario", ["hover-heavy", "hover-light"])
def test_take_off_and_landing_do_not_rely_on_the_configured_hover_thrust(
    fly: Callable[..., dict[str, Any]], tmp_path: Path, scenario: str, autopilot: str
) -> None:
    result = tmp_path / "sitl-result.json"
    env = {**os.environ, "SAV_SITL_RESULT_JSON": str(result)}
    s = fly(scenario, "dompc", "--autopilot", autopilot, "--seed", "1", env=env)
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE" and s["failsafes"] == [], s["_output"][-3000:]
    truth = json.loads(result.read_text())["vehicle"]
    # lifted, to the hover altitude, without a jump
    assert 0.95 < truth["max_height_m"] < 1.1
    assert 0.2 < truth["takeoff_max_climb_m_s"] <= TAKEOFF_CLIMB_MAX_M_S, truth
    # one landing, soft, and the daemon's own touchdown confirmed and disarmed at once
    assert len(truth["touchdown_speeds_m_s"]) == 1, truth["touchdown_speeds_m_s"]
    assert truth["touchdown_speeds_m_s"][0] <= TOUCHDOWN_MAX_M_S
    assert s["landing"]["disarm"]["sent"] == s["landing"]["disarm"]["accepted"] == 1
    assert s["landing"]["force_disarm"]["sent"] == 0
    # the hover thrust it found at lift-off agrees with what the observer learnt in
    # flight, and both are near the truth (the scenario's 0.60 / 0.40 are PX4's linear
    # thrust; ArduCopter's MOT_THST_EXPO curve, sitl/ardupilot/motors.py, moves its
    # command: 0.59 / 0.37 seen)
    true_hover = {"hover-heavy": 0.60, "hover-light": 0.40}[scenario]
    hover = s["hover_thrust"]
    assert hover["configured"] == 0.5
    assert abs(hover["at_liftoff"] - hover["in_flight"]) <= 0.03 * hover["in_flight"], hover
    assert abs(hover["in_flight"] - true_hover) <= 0.1 * true_hover, hover


@pytest.mark.integration
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_take_off_lifts_a_vehicle_330_g_heavier_than_configured_in_wind(
    fly: Callable[..., dict[str, Any]], tmp_path: Path, autopilot: str
) -> None:
    """Trusting the configured hover thrust it rose 6.5 cm at most and landed again
    (TARGET_NOT_REACHED) on both autopilots."""
    result = tmp_path / "sitl-result.json"
    env = {**os.environ, "SAV_SITL_RESULT_JSON": str(result)}
    s = fly("hover-330g-wind", "dompc", "--autopilot", autopilot, "--seed", "1", env=env)
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE" and s["failsafes"] == [], s["_output"][-3000:]
    assert "HOVER" in s["states"] and max(s["rmse_m"].values()) < 0.02
    truth = json.loads(result.read_text())["vehicle"]
    assert 0.95 < truth["max_height_m"] < 1.1
    assert truth["takeoff_max_climb_m_s"] <= TAKEOFF_CLIMB_MAX_M_S, truth
    assert len(truth["touchdown_speeds_m_s"]) == 1
    assert truth["touchdown_speeds_m_s"][0] <= TOUCHDOWN_MAX_M_S
    assert s["hover_thrust"]["at_liftoff"] > 0.6  # about 0.65
