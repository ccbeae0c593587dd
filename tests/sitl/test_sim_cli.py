"""``sav-sitl`` as a process: it prints its ports, serves MAVLink, stops cleanly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from tests.sitl.helpers import client, client_port


def _start(*args: str) -> tuple[subprocess.Popen[str], object]:
    conn = client()
    cmd = [sys.executable, "-m", "sitl", "--onboard-port", "0", "--gcs-port", "0",
           "--onboard-target", f"127.0.0.1:{client_port(conn)}", "--no-gripper", *args]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    return proc, conn


def test_cli_prints_ports_serves_and_stops_after_duration() -> None:
    proc, conn = _start("--duration", "2", "--speed", "4")
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        assert hb is not None and hb.autopilot == 12
        out, err = proc.communicate(timeout=30)
    finally:
        conn.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "onboard link" in out and "mocap" in out
    assert "stopped at t=2.000 s" in out
    assert "Traceback" not in err


def test_cli_ctrl_c_exits_cleanly() -> None:
    proc, conn = _start()
    try:
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20) is not None
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        conn.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    assert "Traceback" not in err
    assert "stopped at" in out


def test_cli_rejects_a_bad_scenario() -> None:
    r = subprocess.run([sys.executable, "-m", "sitl", "--scenario", "no-such-thing"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert "no-such-thing" in r.stderr and "Traceback" not in r.stderr
