"""One SITL flight: bind the daemon's ports, start the simulator, fly the daemon.

``fly_sitl(SitlFlight(...))`` is what ``sav-offboard --sitl`` does: it picks free ports,
builds the daemon's config (``missions.sitl_config``), opens the daemon's listening
links before the simulator sends to them, starts the simulator, runs the daemon to the
end of its mission and returns the daemon's summary. Ports are picked free and bound a
moment later: a flight started in parallel (an experiment campaign's) may take one in
between, and then the flight starts again on new ports.

``run_daemon`` is the one way a daemon is flown (on a vehicle too): it logs the start-up
line with this package's version and adds ``version`` to the summary; the daemon's own
flight log writes ``flight.json`` (version, start, config source, scenario).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import signal
import socket
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sav_offboard import package_version
from sav_offboard.config import parse_config
from sav_offboard.daemon.driver import Daemon, DaemonOptions
from sav_offboard.harness.missions import apply_overrides, deep_merge, read_overlay, sitl_config
from sav_offboard.harness.simulator import (
    FCU_LANDING_WAIT_S,
    GRIPPER_PTY,
    SITL_LOG,
    free_port,
    start_sitl,
    stop_sitl,
    wait_fcu_disarmed,
    wait_for_path,
)
from sav_offboard.links.mavlink import LinkError

log = logging.getLogger("sav_offboard")

PORT_ATTEMPTS = 3
"""Flights started on new ports when a port picked as free was taken, before giving up."""
SIM_START_TIMEOUT_S = 20.0
"""Wall-clock time the simulator has to open its links (create its gripper pty), s."""
DAEMON_CONFIG = "daemon-config.yaml"
"""The daemon's config, in the flight's working directory (beside the simulator's log)."""
ABORTED = "ABORTED"
"""The daemon's final state when it stopped commanding and left the vehicle to the FCU."""
GCS_PORT = 14550
"""Where a real-time flight's ground-station link goes: QGroundControl's default port."""


@dataclass(frozen=True)
class SitlFlight:
    """What to fly. scenario: a shipped scenario's name or a scenario file's path.
    controller: dompc | nmpc | pid (None: the packaged config's). mission: the shipped
    scenario whose mission to fly (None: the scenario's own). autopilot: px4 | ardupilot.
    seed: the simulator's seed (None: the scenario's). fast: lock-step, accelerated and
    deterministic. log_dir: the flight logs' directory (None: in the working directory).
    overlays: config overlay files (partial configs, e.g. what ``sav-offboard sysid``
    writes), laid over the SITL's config in order. overrides: ``KEY.PATH=VALUE`` config
    settings, applied last."""

    scenario: str
    controller: str | None = None
    mission: str | None = None
    autopilot: str = "px4"
    seed: int | None = None
    fast: bool = False
    log_dir: Path | None = None
    overlays: tuple[Path, ...] = ()
    overrides: tuple[str, ...] = ()


class PortTaken(RuntimeError):
    """A port picked as free was taken (by a parallel flight) before it was bound."""


async def run_daemon(daemon: Daemon) -> dict[str, Any]:
    """Run ``daemon`` to its end, SIGTERM and SIGINT asking it to shut down (landing
    first, as its mission decides); returns its summary with ``version`` added."""
    scenario = daemon.options.scenario
    version = package_version()
    log.info("sav-offboard %s: config %s, controller %s%s", version, daemon.config.source,
             daemon.config.control.controller.value,
             f", scenario {scenario}" if scenario is not None else "")  # fmt: skip
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, daemon.request_shutdown)
    return {"version": version, **await daemon.run()}


async def fly_sitl(
    flight: SitlFlight, status: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Start the SITL, fly the scenario's mission with the daemon, return the daemon's
    summary with ``scenario`` added. ``status`` receives the daemon's one-line status.

    A flight whose port was taken starts again on new ports, ``PORT_ATTEMPTS`` times."""
    for attempt in range(1, PORT_ATTEMPTS + 1):
        try:
            return await _fly_once(flight, status)
        except PortTaken as exc:
            log.warning("%s (attempt %d of %d)", exc, attempt, PORT_ATTEMPTS)
    raise RuntimeError(f"no free ports in {PORT_ATTEMPTS} attempts")


async def _fly_once(flight: SitlFlight, status: Callable[[str], None] | None) -> dict[str, Any]:
    workdir = Path(tempfile.mkdtemp(prefix="sav-sitl-"))
    ports = {name: free_port() for name in ("onboard", "mocap")}
    ports["tcp"] = free_port(socket.SOCK_STREAM)
    ports["gcs"] = GCS_PORT
    data = sitl_config(flight.scenario, flight.controller, workdir, ports, flight.mission,
                       flight.autopilot)  # fmt: skip
    if flight.log_dir is not None:
        data["log"]["dir"] = str(flight.log_dir)
    for path in flight.overlays:
        data = deep_merge(data, read_overlay(path))
    data = apply_overrides(data, flight.overrides)
    config = parse_config(data, f"<sitl {flight.scenario}>")
    # the daemon's config, as a file: a daemon started again on this simulator (as
    # systemd restarts one) runs with it (``sav-offboard --config``)
    (workdir / DAEMON_CONFIG).write_text(yaml.safe_dump(data, sort_keys=False))
    options = DaemonOptions(fast=flight.fast, status=status, scenario=flight.scenario,
                            setup_timeout_s=config.fcu.heartbeat_wait_s)  # fmt: skip
    daemon = Daemon(config, options)
    try:
        # bound before the simulator sends to them (a TCP link is opened by run())
        daemon.open_listening_links()
    except LinkError as exc:
        daemon.close_links()
        if isinstance(exc.__cause__, OSError) and exc.__cause__.errno == errno.EADDRINUSE:
            raise PortTaken(str(exc)) from exc
        raise
    proc = start_sitl(flight.scenario, workdir, ports, fast=flight.fast, seed=flight.seed,
                      autopilot=flight.autopilot,
                      signing_key=config.fcu.signing.key_file)  # fmt: skip
    try:
        try:
            await wait_for_path(workdir / GRIPPER_PTY, SIM_START_TIMEOUT_S, proc)
        except RuntimeError as exc:
            daemon.close_links()
            log_text = (workdir / SITL_LOG).read_text(errors="replace")
            if "Address already in use" in log_text:
                raise PortTaken(f"the simulator's port was taken: {exc}") from exc
            raise RuntimeError(f"{exc}\n{log_text}") from exc
        summary = await run_daemon(daemon)
        if summary.get("final_state") == ABORTED and flight.autopilot == "px4":
            # the daemon stopped commanding with the vehicle perhaps in the air: let the
            # simulator fly the FCU's failsafe to its end, as the vehicle would
            landed = await wait_fcu_disarmed(ports["onboard"])
            log.info("after the daemon: the FCU %s", "disarmed the vehicle" if landed
                     else f"had not disarmed in {FCU_LANDING_WAIT_S:.0f} s")
    finally:
        stop_sitl(proc)
    return {"scenario": flight.scenario, **summary}
