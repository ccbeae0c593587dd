"""The daemon's links, wired: FCU, mocap (forwarded to the FCU as vision), gripper, log.

Every link runs on the driver's clock (``clock``, s); only the tlog's stamps are wall
clock, as its format wants. The flight log records every MAVLink packet both ways.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import asdict
from typing import Any

from sav_offboard.config.daemon import DaemonConfig
from sav_offboard.config.links import MocapConfig, SigningConfig
from sav_offboard.errors import ConfigError
from sav_offboard.frames import quat_to_euler
from sav_offboard.links.fcu import FcuLink, Sample
from sav_offboard.links.gripper import GripperCommander, GripperLink
from sav_offboard.links.mocap import MocapInput, MocapPose
from sav_offboard.links.mocap_gate import GateLimits, MocapGate
from sav_offboard.links.mocap_inertial import InertialLimits, accel_ned_m_s2
from sav_offboard.links.signing import SAVE_PERIOD_S, Signing, SigningKeyError
from sav_offboard.logs.flightlog import FlightInfo, FlightLog

_LOG_DRAIN_S = 0.5


def _gate_limits(mocap: MocapConfig) -> GateLimits:
    """What the mocap gate lets through, from the config's ``mocap`` section."""
    return GateLimits(
        max_speed_m_s=mocap.max_speed_m_s, jump_margin_m=mocap.jump_margin_m,
        frozen_count=mocap.frozen_count, stamp_jump_s=mocap.stamp_jump_s,
        reject_lost_s=mocap.reject_lost_s,
        inertial=InertialLimits(gate_m=mocap.innovation_gate_m,
                                walk_m_s1_5=mocap.innovation_walk_m_s1_5),
    )  # fmt: skip


def signing_of(config: SigningConfig, where: str) -> Signing | None:
    """The signing a link's ``signing`` section asks for (None: unsigned). ConfigError
    naming ``where.key_file`` and the problem for a key file that cannot be used."""
    if config.key_file is None:
        return None
    try:
        return Signing.load(config.key_file, config.link_id, config.timestamp_file)
    except SigningKeyError as exc:
        raise ConfigError("key_file", str(exc), where) from exc


def forward_pose(fcu: FcuLink, pose: MocapPose) -> None:
    """Mocap to the FCU's EKF as external vision, at the mocap rate: PX4's EKF2 and
    ArduPilot's EKF3 (VISO_TYPE 1) fuse VISION_POSITION_ESTIMATE, not ATT_POS_MOCAP.
    Nothing while the link is closed or the autopilot not yet known."""
    if not fcu.connection.is_open or fcu.flavour is None:
        return
    roll, pitch, yaw = quat_to_euler(pose.q_ned_frd)
    fcu.send_vision_position(int(pose.t_local_s * 1e6), pose.p_ned, roll, pitch, yaw)


class FlightLinks:
    """The links of one flight. clock: the loop's clock, s; fcu_sleep: how FCU command
    retries wait; read_on_arrival False: mocap and gripper are read by the driver only.
    scenario: the SITL scenario flown (None on a vehicle), named in flight.json."""

    def __init__(
        self,
        config: DaemonConfig,
        clock: Callable[[], float],
        fcu_sleep: Callable[[float], Awaitable[None]],
        read_on_arrival: bool,
        scenario: str | None = None,
    ) -> None:
        self.config = config
        self._scenario = scenario
        cfg = config
        self.flight_log: FlightLog | None = None
        self.fcu = FcuLink(
            cfg.fcu.pymavlink_url,
            source_system=cfg.fcu.sysid,
            source_component=cfg.fcu.compid,
            target_system=cfg.fcu.target_sysid,
            on_packet=self._log_packet,
            clock=clock,
            sleep=fcu_sleep,
            signing=signing_of(cfg.fcu.signing, "fcu.signing"),
        )
        self.mocap = MocapInput(
            cfg.mocap.pymavlink_url,
            clock=clock,
            on_pose=self._forward_pose if cfg.mocap.forward_to_fcu else None,
            read_on_arrival=read_on_arrival,
            gate=MocapGate(_gate_limits(cfg.mocap)),
            allow_senders=frozenset(cfg.mocap.allow_senders),
            allow_ids=frozenset(cfg.mocap.allow_ids),
            signing=signing_of(cfg.mocap.signing, "mocap.signing"),
        )
        self.fcu.on_imu = self._on_imu
        self.gripper = GripperLink(
            cfg.gripper.port,
            cfg.gripper.baud,
            cfg.gripper.timeout_s,
            clock=clock,
            read_on_arrival=read_on_arrival,
        )
        self.gripper_commander = GripperCommander(self.gripper)

    def _on_imu(self, imu: Sample) -> None:
        """Each HIGHRES_IMU to the mocap gate's prediction, with the FCU's attitude when
        that is as fresh as the gate's ``imu_stale_s``."""
        att = self.fcu.telemetry.attitude_q
        gate = self.mocap.gate
        if gate is None or att is None or \
                imu.t_local_s - att.t_local_s > gate.limits.inertial.imu_stale_s:
            return
        gate.observe_imu(imu.t_local_s, accel_ned_m_s2(imu.value, att.value))

    def _forward_pose(self, pose: MocapPose) -> None:
        forward_pose(self.fcu, pose)

    def _log_packet(self, packet: bytes, _sent: bool) -> None:
        if self.flight_log is not None:
            self.flight_log.record_mavlink(packet, time.time())

    def open_flight_log(self) -> None:
        """Create the flight's log directory (once; when the config enables logging), its
        flight.json naming the config's source and the scenario."""
        cfg = self.config
        if cfg.log.enabled and self.flight_log is None:
            info = FlightInfo(config_source=cfg.source or None, scenario=self._scenario)
            self.flight_log = FlightLog.create(cfg.log.dir, time.time(), info=info)

    def open_listening(self) -> None:
        """Bind the links that listen (``udpin``), and open the log (its tlog then holds
        the first packets too). Call from the running loop."""
        for link in (self.fcu, self.mocap):
            conn = link.connection
            if not conn.is_open and conn.url.startswith("udpin:"):
                link.open()
        self.open_flight_log()

    async def open(self) -> None:
        """Open the log and every link not open yet; start the gripper's."""
        self.open_flight_log()
        if not self.fcu.connection.is_open:
            self.fcu.open()
        if not self.mocap.connection.is_open:
            self.mocap.open()
        await self.gripper.start()

    async def write_log(self) -> None:
        """Write the queued log records every half second, off the loop (until cancelled)."""
        while True:
            await asyncio.sleep(_LOG_DRAIN_S)
            if self.flight_log is not None:
                await asyncio.to_thread(self.flight_log.drain)

    async def keep_signing_time(self) -> None:
        """Save the signed links' timestamps every ``SAVE_PERIOD_S`` (wall clock; until
        cancelled; closing saves them once more)."""
        while True:
            await asyncio.sleep(SAVE_PERIOD_S)
            self.fcu.connection.save_signing_time()
            self.mocap.connection.save_signing_time()

    async def close(self) -> None:
        """Close every link and the log (kept for its directory's name)."""
        await self.gripper_commander.close()
        await self.gripper.close()
        self.fcu.close()
        self.mocap.close()
        if self.flight_log is not None:
            self.flight_log.drain()
            self.flight_log.close()

    def close_listening(self) -> None:
        """Close the FCU and mocap links and the log (when no flight follows)."""
        self.fcu.close()
        self.mocap.close()
        if self.flight_log is not None:
            self.flight_log.close()
            self.flight_log = None

    def counters(self) -> dict[str, Any]:
        """What each link received, sent and dropped (the summary's ``link``): the MAVLink
        links' counters, and the gripper's lines by what they were."""
        return {
            "fcu": {**asdict(self.fcu.counters), "rejected": self.fcu.sanity.dropped},
            "mocap": self.mocap.counters(),
            "gripper": asdict(self.gripper.stats),
        }
