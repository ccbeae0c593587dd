"""Each tick's ``TelemetrySnapshot``, read from the links and judged fresh or not.

The only place that knows which link says what: the FCU's telemetry slots, the mocap's
newest pose and the gripper's status and commander. Freshness is judged on the loop's
clock, by when a sample was taken (its FCU stamp mapped to our clock) where it has one.
"""

from __future__ import annotations

import logging
import math

from sav_offboard.config.daemon import DaemonConfig
from sav_offboard.control.observer import Measurement
from sav_offboard.core.snapshot import AttitudeSource, TelemetrySnapshot
from sav_offboard.frames import FloatArray
from sav_offboard.links.fcu import FcuLink, Sample
from sav_offboard.links.gripper import GripperCommander, GripperLink
from sav_offboard.links.mavlink import mavlink
from sav_offboard.links.mocap import MocapInput, MocapPose

log = logging.getLogger(__name__)

_SOURCE_TEXT = {
    AttitudeSource.MOCAP: "from mocap",
    AttitudeSource.FCU: "from the FCU's estimate (mocap stale)",
    AttitudeSource.NONE: "none fresh",
}
"""What the log says when the attitude in use changes hands."""

FRESH_S = 0.5
"""A telemetry sample older than this is not used, s."""
LINK_SILENCE_S = 0.3
"""With 100 Hz streams, this long without any message is a lost link, s; shorter than
``FRESH_S`` so that a cut is reported as one, not as a lost estimate."""


class SnapshotReader:
    """Builds the snapshot of a tick; remembers what the previous tick saw (which samples
    are new, since when the vehicle is armed)."""

    def __init__(
        self,
        config: DaemonConfig,
        fcu: FcuLink,
        mocap: MocapInput,
        gripper: GripperLink,
        commander: GripperCommander,
    ) -> None:
        self._config = config
        self._fcu = fcu
        self._mocap = mocap
        self._gripper = gripper
        self._commander = commander
        self._last_stamps: dict[str, float] = {}
        self._armed_since_s = math.inf
        self._q_source = AttitudeSource.NONE

    def read(
        self,
        now_s: float,
        *,
        setup_done: bool,
        shutdown_requested: bool,
        late_s: float = 0.0,
        missed_ticks: int = 0,
    ) -> TelemetrySnapshot:
        """The snapshot at ``now_s`` (s, the loop's clock). setup_done: bring-up finished
        (the FCU counts as connected only then); late_s, missed_ticks: the loop's timing."""
        self._commander.poll()
        cfg = self._config
        fcu, tel = self._fcu, self._fcu.telemetry
        # The link is up while heartbeats come; a link that delivers nothing at all for
        # as long as the streams may pause is down too (a cut, not an estimator fault).
        hb_ok = (
            tel.heartbeat is not None
            and now_s - tel.heartbeat.t_local_s < cfg.fcu.heartbeat_timeout_s
            and now_s - fcu.last_message_t_s <= LINK_SILENCE_S
        )
        lpos = tel.local_position if self._fresh(tel.local_position, now_s) else None
        att = tel.attitude_q if self._fresh(tel.attitude_q, now_s) else None
        pose = self._mocap.latest
        mocap_age_s = self._mocap.age_s(now_s)
        p_ned: FloatArray | None = None
        if mocap_age_s <= cfg.mocap.stale_s and pose is not None:
            p_ned = pose.p_ned
        elif lpos is not None:
            p_ned = lpos.value[:3]
        v_ned = lpos.value[3:] if lpos is not None else None
        q, q_source = self._attitude(att, pose, mocap_age_s)
        imu = tel.imu_a_frd
        z = Measurement(
            p_ned=pose.p_ned if self._new("mocap", pose) and pose is not None else None,
            v_ned=v_ned if self._new("lpos", tel.local_position) else None,
            a_frd=imu.value if self._new("imu", imu) and imu is not None else None,
        )
        status = self._gripper.latest_status()
        flavour = fcu.flavour
        custom_mode = tel.custom_mode
        if not tel.armed:
            self._armed_since_s = math.inf
        elif self._armed_since_s == math.inf:
            self._armed_since_s = now_s
        spool_up_s = flavour.spool_up_s if flavour is not None else 0.0
        landed = None
        if tel.landed_state is not None:
            landed = tel.landed_state.value == mavlink.MAV_LANDED_STATE_ON_GROUND
        return TelemetrySnapshot(
            p_ned=p_ned,
            v_ned=v_ned,
            q_ned_frd=q,
            measurement=z,
            fcu_connected=hb_ok and setup_done,
            armed=tel.armed,
            in_offboard=bool(
                flavour is not None and custom_mode is not None and flavour.is_offboard(custom_mode)
            ),
            fcu_prearm_ok=tel.prearm_ok,
            landed=landed,
            spooling=tel.armed and now_s - self._armed_since_s < spool_up_s,
            # the FCU's attitude, and a position: its own or mocap's (then the observer
            # gives the velocity): a vehicle mocap sees flies on without the FCU's estimate
            estimator_ok=att is not None and p_ned is not None,
            mocap_age_s=mocap_age_s,
            gripper_ok=status is not None and status.age_s <= cfg.gripper.status_stale_s,
            gripper_pressure_kpa=status.pressure_kpa if status is not None else math.nan,
            gripper_applied_us=self._commander.applied_us,
            gripper_failed_us=self._commander.failed_us,
            shutdown_requested=shutdown_requested,
            idle_thrust_norm=flavour.idle_thrust_norm if flavour is not None else None,
            fcu_land_mode_on_ground=flavour is not None and flavour.land_mode_on_ground,
            late_s=late_s,
            missed_ticks=missed_ticks,
            q_source=q_source,
            q_fcu_ned_frd=att.value if att is not None else None,
        )

    def _attitude(
        self, att: Sample | None, pose: MocapPose | None, mocap_age_s: float
    ) -> tuple[FloatArray | None, AttitudeSource]:
        """The attitude in use, q_ned_frd (4,) w first, and whose it is: mocap's while it
        is fresh, else the FCU's (fresh), else mocap's last one (the old fallback: better
        than none while the FCU's is missing too), else none. An EKF's tilt can be
        degrees off the truth (PX4's EKF2 on SIH: about 2 degrees of roll with vision
        fused), mocap's is the truth to a fraction of a degree; both quaternions rotate FRD
        into NED. Mocap's is one bridge latency old (about 10 ms), no older than the FCU's
        ATTITUDE_QUATERNION at its 50 Hz."""
        if pose is not None and mocap_age_s <= self._config.mocap.stale_s:
            q, source = pose.q_ned_frd, AttitudeSource.MOCAP
        elif att is not None:
            q, source = att.value, AttitudeSource.FCU
        elif pose is not None:
            q, source = pose.q_ned_frd, AttitudeSource.MOCAP
        else:
            q, source = None, AttitudeSource.NONE
        if source is not self._q_source:
            log.info("attitude: %s", _SOURCE_TEXT[source])
            self._q_source = source
        return q, source

    def _fresh(self, sample: Sample | None, now_s: float) -> bool:
        """Is the sample recent? Judged by when it was taken (its FCU stamp on our clock),
        else by when it arrived."""
        if sample is None:
            return False
        taken_s = self._fcu.fcu_to_local(sample.t_fcu_s)
        if not math.isfinite(taken_s):
            taken_s = sample.t_local_s
        return now_s - taken_s <= FRESH_S

    def _new(self, name: str, sample: Sample | MocapPose | None) -> bool:
        """True once per sample: has it arrived since the last tick? Told by the source's
        own time stamp (not by when it was read, which depends on reading order)."""
        if sample is None:
            return False
        stamp = sample.t_source_s if isinstance(sample, MocapPose) else sample.t_fcu_s
        if self._last_stamps.get(name) == stamp:
            return False
        self._last_stamps[name] = stamp
        return True
