"""Motion capture in: the newest pose from a mocap bridge over MAVLink.

A bridge (VRPN / NatNet to MAVLink, or the SITL's mocap source) sends ATT_POS_MOCAP or
ODOMETRY. This keeps the newest pose in a "latest value" slot; staleness is judged by the
caller's clock (``age_s(now)``), so the same code serves real time and simulated time.

With a ``MocapGate`` (``links.mocap_gate``) each pose is judged plausible before it is
taken, and the mocap counts as lost after a while of rejections; with an allow-list of
sender addresses and MAVLink ids everyone else is dropped and counted (``foreign``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sav_offboard.frames import FloatArray
from sav_offboard.links.mavlink import MavConnection
from sav_offboard.links.mocap_gate import REJECTIONS, MocapGate, Sender, Verdict
from sav_offboard.links.signing import Signing

# ODOMETRY frames a pose in a local NED world can come in (MAV_FRAME values).
_NED_FRAMES = frozenset({1, 20})  # MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD
_RESTART_S = 1.0
"""A stamp this far or more behind the latest is a restarted bridge's clock, not a
repeated sample: it is taken."""


@dataclass(frozen=True)
class MocapPose:
    """One mocap sample: p_ned (3,) m, q_ned_frd (4,) w first, the bridge's time stamp
    t_source_s (s) and its arrival time t_local_s on the daemon's clock (s)."""

    p_ned: FloatArray
    q_ned_frd: FloatArray
    t_source_s: float
    t_local_s: float


class MocapInput:
    """The mocap link: ``latest`` pose, ``age_s(now)``, and counts of rejected samples."""

    def __init__(
        self,
        url: str,
        clock: Callable[[], float],
        on_pose: Callable[[MocapPose], None] | None = None,
        read_on_arrival: bool = True,
        gate: MocapGate | None = None,
        allow_senders: frozenset[str] = frozenset(),
        allow_ids: frozenset[Sender] = frozenset(),
        signing: Signing | None = None,
    ) -> None:
        """url: pymavlink connection string; clock: the daemon's clock, s; on_pose: called
        with each accepted pose (the daemon forwards it to the FCU as vision);
        read_on_arrival False: read only by ``connection.read_available()``. gate: judges
        each pose (None: only malformed and repeated ones are dropped); allow_senders: the
        IP addresses taken (empty: any); allow_ids: the (system, component) ids taken
        (empty: any); signing: take signed poses only (a bridge that signs)."""
        self.latest: MocapPose | None = None
        self.rejected = 0
        self.duplicates = 0
        """Samples whose stamp was not newer than the latest: a bridge sending one pose as
        both ATT_POS_MOCAP and ODOMETRY, or reordered datagrams."""
        self.gate = gate
        self._allow_senders = allow_senders
        self._allow_ids = allow_ids
        self._clock = clock
        self._on_pose = on_pose
        self.connection = MavConnection(url, self._handle, read_on_arrival=read_on_arrival,
                                        signing=signing)

    def open(self) -> None:
        self.connection.open()

    def close(self) -> None:
        self.connection.close()

    def age_s(self, now_s: float) -> float:
        """Seconds since the newest pose arrived (inf before the first)."""
        if self.latest is None or (self.gate is not None and self.gate.lost(now_s)):
            return math.inf
        return now_s - self.latest.t_local_s

    def counters(self) -> dict[str, int]:
        """The summary's ``link.mocap``: the connection's counters, the poses rejected as
        implausible (``rejected``, and by reason), the ``duplicates``."""
        out = {**asdict(self.connection.counters), "rejected": self.rejected,
               "duplicates": self.duplicates}  # fmt: skip
        if self.gate is not None:
            for verdict in REJECTIONS:
                out[f"rejected_{verdict.name.lower()}"] = self.gate.counts[verdict]
            out["innovation_max_mm"] = round(self.gate.max_innovation_m * 1e3)
        return out

    def _allowed(self, msg: Any) -> bool:
        """Is the message's sender on the allow-lists?"""
        if self._allow_ids and (msg.get_srcSystem(), msg.get_srcComponent()) not in self._allow_ids:
            return False
        if self._allow_senders:
            sender = self.connection.last_sender
            return sender is not None and sender[0] in self._allow_senders
        return True

    def _handle(self, msg: Any) -> None:
        mtype = msg.get_type()
        pose_message = mtype == "ATT_POS_MOCAP" or (
            mtype == "ODOMETRY" and msg.frame_id in _NED_FRAMES
        )
        if not pose_message:
            return
        if not self._allowed(msg):
            self.connection.counters.foreign += 1
            return
        t_source_s = msg.time_usec * 1e-6
        if self.gate is not None:
            self._judge(msg, t_source_s)
            return
        if self.latest is not None and 0.0 <= self.latest.t_source_s - t_source_s < _RESTART_S:
            self.duplicates += 1  # seen already, or older than what was forwarded
            return
        p_ned = np.array((msg.x, msg.y, msg.z), dtype=np.float64)
        q = np.array(msg.q, dtype=np.float64)
        q_norm = float(np.linalg.norm(q))
        if not (np.all(np.isfinite(p_ned)) and math.isfinite(q_norm) and abs(q_norm - 1) < 0.01):
            self.rejected += 1
            return
        self.latest = MocapPose(p_ned, q / q_norm, t_source_s, self._clock())
        if self._on_pose is not None:
            self._on_pose(self.latest)

    def _judge(self, msg: Any, t_source_s: float) -> None:
        """Take the pose if the gate finds it plausible."""
        assert self.gate is not None
        p_ned = np.array((msg.x, msg.y, msg.z), dtype=np.float64)
        q = np.array(msg.q, dtype=np.float64)
        now_s = self._clock()
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        verdict = self.gate.judge(sender, p_ned, q, t_source_s, now_s)
        if verdict is Verdict.DUPLICATE:
            self.duplicates += 1
        elif verdict is not Verdict.ACCEPTED:
            self.rejected += 1
        else:
            self.latest = MocapPose(p_ned, q / float(np.linalg.norm(q)), t_source_s, now_s)
            if self._on_pose is not None:
                self._on_pose(self.latest)
