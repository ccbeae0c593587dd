"""The simulator as a process: its command line, its start, and the ports it is aimed at.

The simulator runs as ``python -m sitl`` in a process of its own and talks to the daemon
over UDP (or TCP) and a pty exactly as a vehicle does; the product never imports it.
"""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import time
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

SITL_LOG = "sitl.log"
"""The simulator's output, in the flight's working directory."""
GRIPPER_PTY = "gripper"
"""The simulator's gripper pty (a symlink it creates), in the flight's working directory."""


def free_port(kind: socket.SocketKind = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that was free a moment ago (UDP, or TCP for SOCK_STREAM).

    Someone else may bind it before the caller does: see ``flight.PortTaken``."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def shipped_param_file(autopilot: str) -> Path:
    """The SAV's parameter file for ``autopilot`` (px4 | ardupilot), as installed."""
    name = "sav-ardupilot.parm" if autopilot == "ardupilot" else "sav-px4.params"
    return Path(str(resources.files("sav_offboard").joinpath("firmware_params", name)))


def sitl_command(
    scenario: str,
    workdir: Path,
    ports: Mapping[str, int],
    fast: bool,
    seed: int | None,
    autopilot: str = "px4",
    signing_key: Path | None = None,
) -> list[str]:
    """The ``python -m sitl`` command line aimed at the daemon's ports (127.0.0.1):
    ``onboard`` and ``mocap`` (UDP, the daemon's), ``tcp`` (the simulator's ArduPilot
    port), ``gcs`` (a ground station's, real time only). ``fast``: lock-step with the
    daemon. The simulator's result file is ``workdir/sitl-result.json`` unless
    ``$SAV_SITL_RESULT_JSON`` names another. ``signing_key``: the vehicle starts with
    this signing key provisioned (the daemon's ``fcu.signing.key_file``)."""
    result_json = os.environ.get("SAV_SITL_RESULT_JSON", str(workdir / "sitl-result.json"))
    cmd = [
        sys.executable, "-m", "sitl", "--scenario", scenario,
        "--onboard-port", "0", "--gcs-port", "0",
        "--onboard-target", f"127.0.0.1:{ports['onboard']}",
        "--mocap-target", f"127.0.0.1:{ports['mocap']}",
        "--gripper-link", str(workdir / GRIPPER_PTY),
        "--duration", "86400",  # the daemon decides when the flight is over
        "-v",  # mode changes and status texts into sitl.log
        "--result-json", result_json,  # grasp events and object poses at exit
    ]  # fmt: skip
    if autopilot == "ardupilot":
        # a vehicle set up with the shipped parameters (as `sav-params upload` leaves it),
        # like ArduPilot SITL's --defaults
        cmd += ["--autopilot", "ardupilot", "--tcp-port", str(ports["tcp"]),
                "--defaults", str(shipped_param_file("ardupilot"))]  # fmt: skip
    if fast:
        # no ground station is told of an accelerated flight: its streams would go unread
        cmd.append("--lockstep")
    else:
        cmd += ["--gcs-target", f"127.0.0.1:{ports['gcs']}"]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    if signing_key is not None:
        cmd += ["--signing-key", str(signing_key)]
    return cmd


def start_sitl(
    scenario: str,
    workdir: Path,
    ports: Mapping[str, int],
    fast: bool,
    seed: int | None,
    autopilot: str = "px4",
    signing_key: Path | None = None,
) -> subprocess.Popen[bytes]:
    """Start ``sitl_command(...)`` with its output in ``workdir/sitl.log``; returns the
    process (stop it with ``stop_sitl``)."""
    cmd = sitl_command(scenario, workdir, ports, fast, seed, autopilot, signing_key)
    log_file = open(workdir / SITL_LOG, "wb")  # noqa: SIM115 - lives as long as the process
    return subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT)


def stop_sitl(proc: subprocess.Popen[bytes], timeout_s: float = 5.0) -> None:
    """Terminate the simulator; kill it if it has not exited after ``timeout_s`` (s)."""
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()


async def wait_for_path(path: Path, timeout_s: float, proc: subprocess.Popen[bytes]) -> None:
    """Wait until the simulator ``proc`` has created ``path`` (its gripper pty: then its
    sockets are open). RuntimeError if it exits first or ``timeout_s`` (s) passes."""
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if proc.poll() is not None:
            raise RuntimeError(f"the simulator exited with code {proc.returncode}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the simulator did not create {path} in {timeout_s:.0f} s")
        await asyncio.sleep(0.05)


FCU_LANDING_WAIT_S = 60.0
"""Wall-clock time a vehicle the daemon left armed has to be landed and disarmed by its
flight controller's failsafe before the simulator is stopped, s."""


def _watch_disarm(port: int, timeout_s: float) -> bool:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=min(left, 1.0))
            if hb is None or hb.get_srcComponent() != 1:
                continue
            if not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                return True
        return False
    finally:
        conn.close()


async def wait_fcu_disarmed(port: int, timeout_s: float = FCU_LANDING_WAIT_S) -> bool:
    """Listen where the simulator sends the companion's MAVLink (UDP ``port`` on
    127.0.0.1, the daemon's, once the daemon has let it go) until the flight controller's
    heartbeat says disarmed: a daemon that stopped with the vehicle in the air leaves it to
    the FCU's failsafe, and the simulator's truth must see how that ends. Whether it
    disarmed within ``timeout_s`` (wall, s). A lock-step simulator whose client went quiet
    runs on in real time (``sitl.sim``)."""
    return await asyncio.to_thread(_watch_disarm, port, timeout_s)
