"""The real daemon flies the SITL: `sav-offboard --sitl` over UDP and a pty, lock-step.

Each flight is a subprocess running the product's own command line, as a user runs it;
the simulator is a second process the daemon talks to only over sockets and a pty.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

TIMEOUT_S = 240


def fly(tmp_path: Path, scenario: str, controller: str = "dompc", *extra: str) -> dict[str, Any]:
    summary = tmp_path / f"{scenario}-{controller}.json"
    cmd = [
        sys.executable, "-m", "sav_offboard.cli", "--sitl", "--fast",
        "--scenario", scenario, "--controller", controller,
        "--summary-json", str(summary), "--log-dir", str(tmp_path / "logs"), *extra,
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert summary.exists(), f"no summary; exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    result: dict[str, Any] = json.loads(summary.read_text())
    result["_exit"] = proc.returncode
    result["_output"] = proc.stdout + proc.stderr
    return result


@pytest.mark.integration
def test_hover_takes_off_hovers_lands_and_disarms(tmp_path: Path) -> None:
    s = fly(tmp_path, "hover")
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    for state in ("PREFLIGHT", "ARMING", "TAKEOFF", "HOVER", "LAND", "DISARM", "DONE"):
        assert state in s["states"]
    assert s["failsafes"] == []
    assert s["tracking_steps"] > 1500  # 20 s of hover at 100 Hz
    assert max(s["rmse_m"].values()) < 0.05
    assert s["deadline_misses"] == 0
    for key in ("scenario", "controller", "grasped", "rmse_m", "max_err_m", "solve_ms",
                "loop_jitter_ms", "sim_s", "wall_s", "failsafes"):  # fmt: skip
        assert key in s
    logs = list((tmp_path / "logs").glob("flight-*/mavlink.tlog"))
    assert logs and logs[0].stat().st_size > 0
