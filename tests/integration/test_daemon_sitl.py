"""The real daemon flies the SITL: `sav-offboard --sitl` over UDP and a pty, lock-step.

Each flight is a subprocess running the product's own command line, as a user runs it;
the simulator is a second process the daemon talks to only over sockets and a pty. The
``fly`` fixture is in conftest.py.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from sav_offboard.logs.flightlog import read_controller_log


@pytest.mark.integration
def test_hover_takes_off_hovers_lands_and_disarms(
    tmp_path: Path, fly: Callable[..., dict[str, Any]]
) -> None:
    s = fly("hover")
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    assert s["states"] == [
        "PREFLIGHT", "ARMING", "TAKEOFF", "HOVER", "LAND", "TOUCHDOWN", "DISARM", "DONE",
    ]  # fmt: skip
    assert s["failsafes"] == []
    # PX4's land detector fired at idle before the daemon asked: one disarm, accepted
    landing = s["landing"]
    assert landing["disarm"] == {"sent": 1, "accepted": 1, "refused": 0, "unanswered": 0}
    assert landing["force_disarm"]["sent"] == 0 and landing["land_mode"]["sent"] == 0
    assert 0.0 < landing["touchdown_speed_m_s"] <= 0.2
    assert "touchdown at" in s["_output"] and "disarm asked 1, refused 0" in s["_output"]
    assert s["tracking_steps"] > 1500  # 20 s of hover at 100 Hz
    assert max(s["rmse_m"].values()) < 0.05
    assert s["deadline_misses"] == 0
    for key in ("scenario", "controller", "grasped", "rmse_m", "max_err_m", "solve_ms",
                "loop_jitter_ms", "sim_s", "wall_s", "failsafes", "link"):  # fmt: skip
        assert key in s
    assert s["link"]["fcu"]["received"] > 0 and s["link"]["fcu"]["bad_data"] == 0
    assert s["link"]["mocap"]["received"] > 0
    logs = list((tmp_path / "logs").glob("flight-*/mavlink.tlog"))
    assert logs and logs[0].stat().st_size > 0
    # Flown on mocap's attitude, and the FCU's tilt error (the SITL's EKF2 is 1-2 degrees
    # off, as a real one) measured and carried into the setpoints: without it the hover
    # sat 6-7 cm off to the side (the FCU held the vehicle tilted by its error)
    log = read_controller_log(logs[0].parent)
    hover = log["mission_state"] == "HOVER"
    assert set(log["att_source"][hover]) == {"mocap"}
    tilt_deg = np.degrees(np.hypot(log["fcu_tilt_x_rad"], log["fcu_tilt_y_rad"]))[hover]
    assert tilt_deg.min() > 0.8 and tilt_deg.max() < 2.5
    assert max(s["rmse_m"].values()) < 0.02


@pytest.mark.integration
def test_circle_257g_dompc_holds_altitude_where_nmpc_sags(
    fly: Callable[..., dict[str, Any]],
) -> None:
    """The paper's observer test: 257 g off-centre, unknown to the controller; the circle
    of radius 1.8 m at 2 m/s and 1 m. DOMPC holds altitude, the NMPC alone sags."""
    dompc = fly("circle-257g", "dompc")
    nmpc = fly("circle-257g", "nmpc")
    for s in (dompc, nmpc):
        assert s["_exit"] == 0, s["_output"]
        assert "TRAJECTORY" in s["states"] and s["failsafes"] == []
        assert s["tracking_steps"] > 2000  # three laps of 5.7 s and the ramps at 100 Hz
    assert dompc["rmse_m"]["z"] < 0.05
    assert dompc["rmse_m"]["z"] < 0.25 * nmpc["rmse_m"]["z"]
    assert nmpc["rmse_m"]["z"] > 0.3  # the unknown load really is there
    for axis in ("x", "y"):
        assert dompc["rmse_m"][axis] < nmpc["rmse_m"][axis]
    # the load stays compensated down to touchdown (the observer's estimate held)
    assert dompc["landing"]["touchdown_speed_m_s"] <= 0.2


@pytest.mark.integration
def test_circle_257g_on_a_draggy_airframe_tracks_with_what_sysid_identified(
    fly: Callable[..., dict[str, Any]], tmp_path: Path,
) -> None:
    """circle-257g on an airframe with PX4 SIH's linear drag (1.0 N/(m/s) per axis). The
    packaged config knows no drag: the observer's lagging, constant-held estimate of a
    disturbance that turns at 1.1 rad/s leaves the vehicle behind. ``sav-offboard sysid``
    on that flight's log writes the overlay (drag, hover thrust, time constants) with
    which DOMPC's NMPC predicts the drag turning with the velocity and the observer
    estimates only what is left (the load): the circle within 8 cm RMSE per axis."""
    default = fly("circle-257g-drag", "dompc")
    assert default["_exit"] == 0, default["_output"]
    overlay = tmp_path / "drag.yaml"
    sysid = subprocess.run(
        [sys.executable, "-m", "sav_offboard.cli", "sysid", default["log_dir"],
         "--overlay-out", str(overlay)], capture_output=True, text=True, timeout=120,
        check=False)  # fmt: skip
    assert sysid.returncode == 0, sysid.stdout + sysid.stderr
    drag_n_s_m = yaml.safe_load(overlay.read_text())["control"]["vehicle"]["drag_frd_n_s_m"]
    assert 0.6 < drag_n_s_m[0] < 1.0 and 0.6 < drag_n_s_m[1] < 1.0  # per 1.002 kg
    drag = fly("circle-257g-drag", "dompc", "--overlay", str(overlay))
    for s in (drag, default):
        assert s["_exit"] == 0, s["_output"]
        assert s["final_state"] == "DONE" and s["failsafes"] == []
        assert s["tracking_steps"] > 2000
    for axis in ("x", "y"):
        assert drag["rmse_m"][axis] <= 0.08
        assert default["rmse_m"][axis] > 2 * drag["rmse_m"][axis]  # the drag is there
    assert drag["rmse_m"]["z"] < 0.05
    assert drag["landing"]["touchdown_speed_m_s"] <= 0.2


@pytest.mark.integration
def test_more_than_the_vehicle_can_lift_is_landed_by_the_daemon(
    fly: Callable[..., dict[str, Any]],
) -> None:
    """thrust-limit: a heavier airframe than configured, a tired battery, wind, and 450 g
    hung under it at 0.5 m: more than full thrust lifts. The vehicle sinks to the floor at
    full thrust; the daemon sees it (THRUST_LIMIT), lands it and disarms: the FCU never
    disarms it on the floor, the controller never sits at zero thrust."""
    s = fly("thrust-limit", "dompc")
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    assert "THRUST_LIMIT" in s["failsafes"]
    assert not {"DISARMED_IN_FLIGHT", "LEFT_OFFBOARD", "FCU_LINK_LOST"} & set(s["failsafes"])
    assert s["states"][-4:] == ["LAND", "TOUCHDOWN", "DISARM", "DONE"]
    assert s["landing"]["disarm"] == {"sent": 1, "accepted": 1, "refused": 0, "unanswered": 0}
