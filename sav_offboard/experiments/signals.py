"""Fault trials that signal the daemon's process: SIGTERM (a stop asked for, as
``systemctl stop`` asks), and SIGKILL followed by a new daemon on the same simulator, as
systemd's ``Restart=`` starts one.

The flight is the usual ``sav-offboard --sitl --fast`` (its daemon runs in that process,
the simulator in a child of it), watched as systemd watches the service: over
``NOTIFY_SOCKET``, whose STATUS is the mission state's text. When the state of the
trial's phase shows (``PHASE_STATES``), and a seeded wall-clock delay after it, the
process gets its signal. A lock-step flight runs as fast as the machine lets it, so the
sim time of the signal is not the same on every run: these trials are seeded but not
repeatable to the step, unlike the others.

After SIGKILL the simulator lives on (its client gone, a lock-step simulator runs in real
time, and the FCU's offboard-loss failsafe acts); the new daemon starts at once with the
killed one's config (``harness.flight.DAEMON_CONFIG``), as systemd with a short
``RestartSec``. It must find the vehicle armed and leave it to the FCU (FOUND_ARMED, exit
5): its summary is the trial's, its states tell whether it ever armed or took off. Then
the simulator is stopped, which writes its truth.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

PHASE_STATES = {"takeoff": "taking off", "tracking": "flying to the object",
                "grasp-hold": "grasping", "transport": "transporting the object",
                "landing": "landing"}  # fmt: skip
"""The mission state (its status text) that starts each phase of the grasp."""
SIGNALS = {"daemon-sigterm": signal.SIGTERM, "daemon-sigkill": signal.SIGKILL}
MAX_DELAY_S = 0.5
"""The signal comes up to this long (wall, seeded) after the phase's state shows, s."""
RESTART_CONFIG = "restart-config.yaml"
RESTART_SUMMARY = "summary.json"
RESTART_LOGS = "logs-restart"


def _notify_socket(tdir: Path) -> tuple[socket.socket, str]:
    """A datagram socket in the abstract namespace for the flight's sd_notify."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    name = f"@sav-trial-{os.getpid()}-{abs(hash(str(tdir))) % 10**9}"
    sock.bind(b"\0" + name[1:].encode())
    sock.settimeout(0.2)
    return sock, name


def _statuses(data: bytes) -> list[str]:
    return [line[7:] for line in data.decode(errors="replace").splitlines()
            if line.startswith("STATUS=")]  # fmt: skip


def _end_group(proc: subprocess.Popen[bytes], wait_s: float = 10.0) -> None:
    """Stop what is left of the flight's process group (the simulator writes its truth
    when terminated); killed if still there after ``wait_s`` (s)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=wait_s)
    deadline = time.monotonic() + wait_s
    try:
        while time.monotonic() < deadline:
            os.killpg(proc.pid, 0)  # ProcessLookupError once the group is gone
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _restart_command(tdir: Path) -> list[str]:
    """The new daemon's command line: the killed one's config, its logs apart."""
    configs = sorted(tdir.glob("sav-sitl-*/daemon-config.yaml"))
    if len(configs) != 1:
        raise RuntimeError(f"expected the killed daemon's config, found {len(configs)}")
    data = yaml.safe_load(configs[0].read_text())
    data["log"]["dir"] = str(tdir / RESTART_LOGS)
    (tdir / RESTART_CONFIG).write_text(yaml.safe_dump(data, sort_keys=False))
    return [sys.executable, "-m", "sav_offboard.cli", "--config", str(tdir / RESTART_CONFIG),
            "--fast", "--summary-json", str(tdir / RESTART_SUMMARY)]  # fmt: skip


def fly_signalled(cmd: list[str], env: dict[str, str], tdir: Path, params: dict[str, Any],
                  delay_s: float, timeout_s: float) -> dict[str, Any]:
    """Fly ``cmd`` (output in ``tdir/output.txt``), signal it in the phase of
    ``params``, restart after SIGKILL; returns what was done: signalled (bool), the
    status seen then, the exit codes (flight, restart)."""
    sig = SIGNALS[params["fault"]]
    state = PHASE_STATES[params["phase"]]
    sock, name = _notify_socket(tdir)
    done: dict[str, Any] = {"signal": sig.name, "signalled": False, "status": None,
                            "exit_code": None, "restart_exit_code": None}  # fmt: skip
    deadline = time.monotonic() + timeout_s
    with open(tdir / "output.txt", "wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                env={**env, "NOTIFY_SOCKET": name},
                                start_new_session=True)  # fmt: skip
        try:
            # read the notifications to the end, as systemd does (a reader that stops
            # leaves the daemon's datagrams nowhere to go)
            while proc.poll() is None:
                if time.monotonic() > deadline:
                    raise subprocess.TimeoutExpired(cmd, timeout_s)
                try:
                    texts = _statuses(sock.recv(4096))
                except TimeoutError:
                    continue
                if not done["signalled"] and any(t.startswith(state) for t in texts):
                    time.sleep(delay_s)
                    done["status"] = texts[-1]
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(proc.pid, sig)
                    done["signalled"] = True
            done["exit_code"] = proc.wait()
            if sig is signal.SIGKILL and done["signalled"]:
                restart = subprocess.run(_restart_command(tdir), stdout=out,
                                         stderr=subprocess.STDOUT, env=env,
                                         timeout=max(1.0, deadline - time.monotonic()),
                                         check=False)  # fmt: skip
                done["restart_exit_code"] = restart.returncode
        finally:
            sock.close()
            _end_group(proc)  # the simulator (after SIGKILL, an orphan of the group)
    return done
