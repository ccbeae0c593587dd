"""The sav-offboard daemon: one asyncio loop flying the mission through the FCU.

Tasks on one event loop: the FCU link and the mocap input (reader callbacks), the
gripper link, the 100 Hz control loop, FCU bring-up beside it, the log writer and
systemd notification. The control loop is the only writer of commands; everything it
reads sits in "latest value" slots.

Per tick: a snapshot of the links (``daemon.inputs``) -> the flight core
(``core.flight``: observer, mission, controller) -> its FCU requests (background
commands with acks, never inside the tick), the gripper's pulse width and the setpoint
-> log and status. When ticks come and how the setpoint goes out is the driver's:
``RealTimeDriver`` (monotonic deadlines) or ``LockStepDriver`` (a simulator's steps).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass
from typing import Any, Protocol

from sav_offboard.config.daemon import DaemonConfig
from sav_offboard.control.types import AttitudeThrustCommand
from sav_offboard.core.flight import FlightCore
from sav_offboard.daemon.bringup import Pacing, bring_up, wait_heartbeat
from sav_offboard.daemon.gcpause import GcGuard
from sav_offboard.daemon.inputs import SnapshotReader
from sav_offboard.daemon.links import FlightLinks
from sav_offboard.daemon.lockstep import LockStepDriver
from sav_offboard.daemon.realtime import RealTimeDriver
from sav_offboard.daemon.requests import RequestSender
from sav_offboard.daemon.sched import Placement
from sav_offboard.daemon.sdnotify import Notifier
from sav_offboard.links.clock import LoopClock
from sav_offboard.logs.flightlog import DriverTimes

log = logging.getLogger(__name__)

_WATCHDOG_PERIOD_S = 0.25  # wall clock; the unit's WatchdogSec is 2 s


@dataclass(frozen=True)
class DaemonOptions:
    """How the daemon runs. fast: follow the FCU's time stamps (simulation in lock-step)
    instead of the monotonic clock; also send a TIMESYNC each tick, which a lock-step
    simulator takes as the step to advance. status: called with an operator line about
    five times a second. setup_timeout_s: how long bring-up waits for the FCU, s.
    scenario: the SITL scenario flown (None on a vehicle), for the flight's flight.json."""

    fast: bool = False
    status: Callable[[str], None] | None = None
    setup_timeout_s: float = 30.0
    scenario: str | None = None


class LoopDriver(Pacing, Protocol):
    """What the daemon needs of a driver (``RealTimeDriver``, ``LockStepDriver``)."""

    @property
    def clock(self) -> LoopClock:
        """The loop's clock."""
        ...

    @property
    def tick_started_ns(self) -> int:
        """When the current tick began, links read in it included, perf_counter_ns."""
        ...

    @property
    def read_on_arrival(self) -> bool:
        """Whether mocap and the gripper are read as data arrives (else in the tick)."""
        ...

    @property
    def placement(self) -> Placement | None:
        """The loop's CPUs and scheduling class once it runs (None: left as it was)."""
        ...

    @property
    def fcu_sleep(self) -> Callable[[float], Awaitable[None]]:
        """How FCU command retries wait."""
        ...

    def attach(self, links: FlightLinks) -> None:
        """The links the driver reads and sends on."""
        ...

    def background(self) -> list[Coroutine[Any, Any, None]]:
        """Tasks to run beside the control loop."""
        ...

    async def run(self, tick: Callable[[float, float, int], bool]) -> None:
        """Call ``tick(now_s, late_s, missed_ticks)`` at each tick until it returns True."""
        ...

    def send_step(self, now_s: float, command: AttitudeThrustCommand | None) -> None:
        """Send the tick's setpoint (None: none), and whatever the driver sends with it."""
        ...


class Daemon:
    """Flies ``config.mission`` through the FCU; ``await run()`` returns the summary."""

    def __init__(self, config: DaemonConfig, options: DaemonOptions | None = None) -> None:
        self.config = cfg = config
        self.options = options or DaemonOptions()
        period_s = cfg.control.dt_s
        self.driver: LoopDriver = (
            LockStepDriver(period_s) if self.options.fast
            else RealTimeDriver(period_s, cfg.control.cpu, cfg.control.fifo_priority)
        )
        self.links = FlightLinks(
            cfg, self.driver.clock.now, self.driver.fcu_sleep, self.driver.read_on_arrival,
            scenario=self.options.scenario,
        )
        self.driver.attach(self.links)
        links = self.links
        self.inputs = SnapshotReader(cfg, links.fcu, links.mocap, links.gripper,
                                     links.gripper_commander)  # fmt: skip
        self.core = FlightCore(cfg.control, cfg.mission, cfg.fcu.hover_thrust_norm)
        self.requests = RequestSender(links.fcu)
        self.notifier = Notifier()
        self._setup_done = False
        self._shutdown = False
        self._finished = False
        self._status_s = -math.inf
        self._watchdog_wall_s = -math.inf
        self._t0_s = 0.0
        self._log_s = math.nan
        self._tick_s = math.nan
        self.gc = GcGuard()

    # -- bring-up beside the loop ---------------------------------------------------------
    async def _setup(self) -> None:
        """Bring the FCU up; the mission waits in its preflight checks until then."""
        hover = await bring_up(
            self.links.fcu, self.config.fcu, 1.0 / self.config.control.dt_s, self.driver,
            self.options.setup_timeout_s,
        )  # fmt: skip
        if hover is not None:
            self.core.retune(hover)
        flavour = self.links.fcu.flavour
        assert flavour is not None
        log.info(
            "fcu: %s, hover thrust %.3f, controller %s",
            flavour.name, self.core.hover_thrust_norm, self.config.control.controller.value,
        )  # fmt: skip
        self._setup_done = True
        self.notifier.ready("links up")

    def _setup_finished(self, task: asyncio.Task[None]) -> None:
        if not task.cancelled() and task.exception() is not None:
            log.error("start-up failed: %s", task.exception())
            self._finished = True

    # -- the tick -------------------------------------------------------------------------
    def _tick(self, now_s: float, late_s: float, missed_ticks: int) -> bool:
        """One control tick at ``now_s`` (the loop's clock, s), timed; True when the
        flight is over. Between ticks, the collector's memory check."""
        finished = self._fly_tick(now_s, late_s, missed_ticks)
        self._tick_s = (time.perf_counter_ns() - self.driver.tick_started_ns) * 1e-9
        if self._setup_done and not self.gc.frozen:
            self.gc.freeze()  # start-up is over and a tick has run: the rest is flight
        self.gc.between_ticks()
        return finished

    def _fly_tick(self, now_s: float, late_s: float, missed_ticks: int) -> bool:
        clock = time.perf_counter_ns
        snap = self.inputs.read(
            now_s, setup_done=self._setup_done, shutdown_requested=self._shutdown,
            late_s=late_s, missed_ticks=missed_ticks,
        )  # fmt: skip
        read_ns = clock()
        out = self.core.step(now_s, snap)
        stepped_ns = clock()
        self.requests.send(out.requests)
        if out.gripper_pwm_us is not None:
            self.links.gripper_commander.want(out.gripper_pwm_us)
        self.driver.send_step(now_s, out.command)
        sent_ns = clock()
        flight_log = self.links.flight_log
        if flight_log is not None and out.record is not None:
            times = DriverTimes(
                inputs_s=(read_ns - self.driver.tick_started_ns) * 1e-9,
                send_s=(sent_ns - stepped_ns) * 1e-9, log_s=self._log_s, tick_s=self._tick_s,
            )  # fmt: skip
            flight_log.record_controller(out.record, times)
        self._log_s = (clock() - sent_ns) * 1e-9
        wall_s = time.monotonic()
        if wall_s - self._watchdog_wall_s >= _WATCHDOG_PERIOD_S:
            # From the loop itself, not a side task: a stalled loop gets restarted.
            self._watchdog_wall_s = wall_s
            self.notifier.watchdog()
        self._finished = self._finished or out.done
        if self._finished:
            return True
        if now_s - self._status_s >= (0.2 if self.options.status else 1.0):
            self._status_s = now_s
            self.notifier.status(out.status.text)
            if self.options.status is not None:
                self.options.status(out.status.line(now_s - self._t0_s))
        return False

    def request_shutdown(self) -> None:
        """SIGTERM: land and finish."""
        self._shutdown = True

    # -- run ------------------------------------------------------------------------------
    def open_listening_links(self) -> None:
        """Bind the links that listen (``udpin``) now, before their peers send: the FCU's
        and the mocap's. Call from the running loop; ``run()`` opens the rest."""
        self.links.open_listening()

    def close_links(self) -> None:
        """Close the FCU and mocap links and the log (when ``run()`` will not be called)."""
        self.links.close_listening()

    async def run(self) -> dict[str, Any]:
        """Fly the mission; returns the summary. Shutdown (land, close) is in ``finally``."""
        wall0_s = time.monotonic()
        links = self.links
        await links.open()
        tasks = [asyncio.create_task(links.write_log(), name="log"),
                 asyncio.create_task(links.keep_signing_time(), name="signing time")]
        tasks += [asyncio.create_task(c) for c in self.driver.background()]
        sim_t0_s = math.nan
        self.gc.install()
        try:
            await wait_heartbeat(links.fcu, self.options.setup_timeout_s)
            setup = asyncio.create_task(self._setup(), name="setup")
            tasks.append(setup)
            setup.add_done_callback(self._setup_finished)
            sim_t0_s = self._t0_s = self.driver.clock.now()
            await self.driver.run(self._tick)
            if setup.done() and setup.exception() is not None:
                raise setup.exception()  # type: ignore[misc]
        finally:
            self.notifier.stopping()
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await self.requests.close()
            await links.close()
            self.gc.close()
        flight_log = links.flight_log
        return self.core.stats.summary(
            controller=self.config.control.controller.value,
            grasped=self.core.grasped,
            sim_s=self.driver.clock.now() - sim_t0_s if math.isfinite(sim_t0_s) else math.nan,
            wall_s=time.monotonic() - wall0_s,
            final_state=self.core.final_state,
            log_dir=str(flight_log.directory) if flight_log is not None else None,
            link=links.counters(),
            gc=self.gc.summary(),
            loop=_placement(self.driver.placement),
            landing=self._landing_summary(),
            hover_thrust=self._hover_summary(),
        )

    def _hover_summary(self) -> dict[str, float | None]:
        """The hover thrust (normalised) configured, found at the newest lift-off and last
        learnt by the observer in flight (None: not measured)."""
        core = self.core

        def finite(x: float) -> float | None:
            return round(x, 4) if math.isfinite(x) else None

        return {"configured": core.hover_thrust_norm, "at_liftoff": finite(core.liftoff_hover_norm),
                "in_flight": finite(core.learnt_hover_norm)}  # fmt: skip

    def _landing_summary(self) -> dict[str, Any]:
        """The touchdown speed (mocap, m/s; None: no ground contact seen) and what became
        of the disarm requests (plain and forced) and of the hand-overs to the FCU's land
        mode."""
        speed = self.core.mission.touchdown_speed_m_s
        outcomes = self.requests.outcomes()
        none = {"sent": 0, "accepted": 0, "refused": 0, "unanswered": 0}
        return {
            "touchdown_speed_m_s": speed if math.isfinite(speed) else None,
            "disarm": outcomes.get("disarm", none),
            "force_disarm": outcomes.get("force disarm", none),
            "land_mode": outcomes.get("land", none),
        }


def _placement(placement: Placement | None) -> dict[str, Any] | None:
    """The summary's ``loop``: the CPUs the loop could run on and its SCHED_FIFO priority."""
    if placement is None:
        return None
    return {"cpus": list(placement.cpus), "fifo_priority": placement.fifo_priority}
