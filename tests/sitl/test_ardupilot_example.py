"""``examples/hover_ardupilot.py``, a plain pymavlink script, flies ``sav-sitl
--autopilot ardupilot`` (both as processes, TCP between them) to 1 m and lands it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_hover_example_flies_guided_nogps_and_lands(tmp_path: Path) -> None:
    parm = tmp_path / "fast.parm"
    parm.write_text("ARMING_CHECK 0  # arm at 6 s instead of 23 s\n")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    sim = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--autopilot", "ardupilot", "--tcp-port", "0",
         "--onboard-port", "0", "--gcs-port", "0", "--no-gripper", "--speed", "6",
         "--defaults", str(parm), "--duration", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        assert sim.stdout is not None
        port = None
        for _ in range(10):
            line = sim.stdout.readline()
            if "serial0" in line:
                port = int(line.split(":")[-1].split(",")[0])
                break
        assert port is not None
        r = subprocess.run(
            [sys.executable, str(ROOT / "examples" / "hover_ardupilot.py"), "--url",
             f"tcp:127.0.0.1:{port}", "--hover-s", "2", "--timeout-s", "60"],
            capture_output=True, text=True, timeout=90, env=env)
    finally:
        sim.kill()
        sim.communicate(timeout=10)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 1.00 m" in r.stdout
    assert "landed and disarmed" in r.stdout
    assert "ArduPilot Ready" in r.stdout
