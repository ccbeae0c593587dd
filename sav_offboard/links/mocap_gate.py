"""The mocap gate: which poses are plausible enough to fly on, with time passed in.

A pose is judged against its sender's own stamp sequence and against the last pose the
gate accepted (``MocapGate.judge(sender, p_ned, q_ned_frd, t_source_s, t_local_s)``):

- malformed: a non-finite position or a quaternion that is not one (norm off by > 1 %);
- duplicate: not newer than the last accepted pose (the same sample sent as both
  ATT_POS_MOCAP and ODOMETRY, a reordered datagram); not a fault, counted apart;
- stamp: the sender's stamps going back or running ahead of our clock by more than
  ``stamp_jump_s`` since its previous sample on its timeline; such a sample does not
  move the timeline (a replayed old pose cannot make the next real one look wrong), and
  a new timeline (a restarted bridge, a clock stepped) is followed once
  ``TIMELINE_SAMPLES`` in a row keep to it with no sample on the old one between;
- frozen: the same values bit for bit with fresh stamps, ``frozen_count`` times in a row
  (a tracker stuck on its last solution; a live one always has some noise);
- jump: further from the last accepted pose than the vehicle can move since then at
  ``max_speed_m_s``, plus ``jump_margin_m`` for noise. The time since then is measured
  on our clock (a sender cannot stretch it), or by the stamps of the same sender when
  that is a little longer (samples read in a burst arrive at one time);
- innovation: further from where the FCU's IMU says the vehicle is than
  ``inertial.gate_m``, widened while no pose is accepted (``links.mocap_inertial``:
  PX4's EKF2_EV_GATE, done by the daemon so that what it rejects is not forwarded to the
  FCU either). Only while the IMU is fresh (``observe_imu``), and not for
  ``SETTLE_S`` after the prediction (re)starts, while its velocity settles. A slow drift,
  a jump (that the speed limit alone lets through once the last accepted pose is old
  enough) and a frozen pose of a moving vehicle are caught by it.

After ``reject_lost_s`` of rejections with none accepted, ``lost(now)`` is True: the
mocap counts as lost (the mocap-lost failsafe: hold, then land).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from sav_offboard.frames import FloatArray
from sav_offboard.links.mocap_inertial import InertialLimits, InertialPrediction

_BURST_S = 0.02
"""Samples read together arrive at one time (a lock-step driver reads at its ticks): up
to this much more of their stamps' spacing than our clock saw is believed, s."""

SETTLE_S = 3.0
"""After the IMU's prediction (re)starts at a pose, its innovation is not judged for this
long, s: its velocity starts at the last estimate and converges (3 time constants)."""

TIMELINE_SAMPLES = 5
"""Samples of a sender in a row on a new timeline of stamps after which it is followed."""

Sender = tuple[int, int]
"""A sender's MAVLink (system id, component id)."""


class Verdict(enum.Enum):
    """What the gate made of a pose; the values read as messages."""

    ACCEPTED = "accepted"
    DUPLICATE = "not newer than the last accepted pose"
    MALFORMED = "non-finite position or not a unit quaternion"
    STAMP = "time stamp going back or running ahead"
    FROZEN = "the same pose repeated with fresh stamps"
    JUMP = "jumped further than the vehicle can move"
    INNOVATION = "away from where the IMU says the vehicle is"


REJECTIONS = (Verdict.MALFORMED, Verdict.STAMP, Verdict.FROZEN, Verdict.JUMP,
              Verdict.INNOVATION)
"""The verdicts that reject a pose as implausible (a duplicate is not one)."""


@dataclass(frozen=True)
class GateLimits:
    """What the gate lets through."""

    max_speed_m_s: float = 10.0
    """The fastest the vehicle can move, m/s."""
    jump_margin_m: float = 0.05
    """Added to the motion allowed between two poses, for noise, m."""
    frozen_count: int = 25
    """Identical poses in a row from one sender after which they are frozen (0: never)."""
    stamp_jump_s: float = 0.5
    """A sender's stamps may run ahead of our clock by this much between two samples, s."""
    restart_s: float = 1.0
    """Stamps going back this far or more are a restarted bridge's clock, followed, s."""
    reject_lost_s: float = 0.3
    """Rejections for this long with none accepted: the mocap counts as lost, s."""
    inertial: InertialLimits = field(default_factory=InertialLimits)
    """The innovation gate against the IMU's prediction."""


@dataclass
class _Track:
    """One sender's previous sample: its stamp, arrival and values."""

    t_source_s: float
    t_local_s: float
    values: bytes
    repeats: int = 0
    run: int = 1
    """Samples in a row on the timeline this one is on (for a new timeline's)."""

    def leads_to(self, t_source_s: float, t_local_s: float, stamp_jump_s: float) -> bool:
        """Is a sample stamped ``t_source_s`` arriving at ``t_local_s`` (s) on this one's
        timeline: newer, and not ahead of our clock by more than ``stamp_jump_s``?"""
        ds = t_source_s - self.t_source_s
        return 0.0 < ds <= t_local_s - self.t_local_s + stamp_jump_s


@dataclass
class _Accepted:
    p_ned: FloatArray
    t_source_s: float
    t_local_s: float
    sender: Sender


@dataclass
class MocapGate:
    """Judges poses (``judge``) and counts each verdict (``counts``)."""

    limits: GateLimits = field(default_factory=GateLimits)
    counts: dict[Verdict, int] = field(default_factory=lambda: dict.fromkeys(Verdict, 0))
    _tracks: dict[Sender, _Track] = field(default_factory=dict)
    _new_timelines: dict[Sender, _Track] = field(default_factory=dict)
    _last: _Accepted | None = None
    _rejecting_since_s: float | None = None
    _inertial: InertialPrediction | None = None
    _started_s: float = -math.inf
    _a_ned_m_s2: FloatArray | None = None
    _t_imu_s: float = -math.inf

    def __post_init__(self) -> None:
        self._inertial = InertialPrediction(self.limits.inertial)

    @property
    def max_innovation_m(self) -> float:
        """The largest innovation of an accepted pose against the IMU's prediction, m."""
        assert self._inertial is not None
        return self._inertial.max_innovation_m

    @property
    def rejected(self) -> int:
        """Poses rejected as implausible (every verdict but accepted and duplicate)."""
        return sum(self.counts[v] for v in REJECTIONS)

    def lost(self, now_s: float) -> bool:
        """True after ``reject_lost_s`` of rejections with none accepted (now_s: our
        clock, s)."""
        since = self._rejecting_since_s
        return since is not None and now_s - since >= self.limits.reject_lost_s

    def judge(
        self,
        sender: Sender,
        p_ned: FloatArray,
        q_ned_frd: FloatArray,
        t_source_s: float,
        t_local_s: float,
    ) -> Verdict:
        """The verdict on one pose, counted: p_ned (3,) m in NED, q_ned_frd (4,) w first,
        t_source_s the sender's stamp (s, its clock), t_local_s its arrival (s, ours)."""
        imu_fresh = self._propagate(t_local_s)
        verdict = self._verdict(sender, p_ned, q_ned_frd, t_source_s, t_local_s)
        self.counts[verdict] += 1
        if verdict is Verdict.ACCEPTED:
            self._last = _Accepted(p_ned, t_source_s, t_local_s, sender)
            self._take(p_ned, t_local_s, imu_fresh)
            self._rejecting_since_s = None
        elif verdict in REJECTIONS and self._rejecting_since_s is None:
            self._rejecting_since_s = t_local_s
        return verdict

    def observe_imu(self, t_s: float, a_ned_m_s2: FloatArray) -> None:
        """An IMU sample: the acceleration a_ned_m_s2 (3,) m/s^2 NED the FCU's IMU and
        attitude give (``mocap_inertial.accel_ned_m_s2``), arrived at t_s (s, our clock).
        The prediction runs on it until the next."""
        self._propagate(t_s)
        self._a_ned_m_s2 = np.asarray(a_ned_m_s2, dtype=float)
        self._t_imu_s = t_s

    def _propagate(self, t_s: float) -> bool:
        """The prediction advanced to t_s (s) on the newest IMU sample; False (and the
        prediction stopped) when there is none as fresh as ``imu_stale_s``."""
        pred = self._inertial
        assert pred is not None
        a = self._a_ned_m_s2
        if a is None or t_s - self._t_imu_s > pred.limits.imu_stale_s:
            pred.stop()
            return False
        pred.propagate(t_s, a)
        return True

    def _take(self, p_ned: FloatArray, t_s: float, imu_fresh: bool) -> None:
        """An accepted pose into the IMU's prediction: fused, or the prediction started
        at it (at first, with the IMU back: judged only after SETTLE_S; or moved onto it
        after a loss it could not bridge)."""
        pred = self._inertial
        assert pred is not None
        if not imu_fresh:
            return
        if not pred.ready:
            pred.start(p_ned, t_s)
            self._started_s = t_s
            return
        innovation_m = pred.innovation_m(p_ned)
        if t_s - self._started_s >= SETTLE_S:
            pred.max_innovation_m = max(pred.max_innovation_m, innovation_m)
        if innovation_m > pred.limits.gate_m and t_s - self._started_s >= SETTLE_S:
            # taken once the gate had widened: the prediction is moved onto it, its
            # velocity and bias kept
            pred.start(p_ned, t_s)
            return
        pred.fuse(p_ned, t_s)

    def _innovation_ok(self, p_ned: FloatArray, t_s: float) -> bool:
        """Is the pose where the IMU's prediction allows (or is there none to judge by)?"""
        pred = self._inertial
        assert pred is not None
        if pred.limits.gate_m <= 0.0 or not pred.ready or t_s - self._started_s < SETTLE_S:
            return True
        return pred.innovation_m(p_ned) <= pred.allowed_m(t_s)

    def _new_timeline(self, sender: Sender, sample: _Track) -> bool:
        """Has a new timeline of ``sender``'s stamps held for ``TIMELINE_SAMPLES`` in a
        row, ``sample`` the latest? Counts the run."""
        lim = self.limits
        before = self._new_timelines.get(sender)
        if before is not None and before.leads_to(
            sample.t_source_s, sample.t_local_s, lim.stamp_jump_s
        ):
            sample.run = before.run + 1
        if sample.run >= TIMELINE_SAMPLES:
            self._new_timelines.pop(sender, None)
            return True
        self._new_timelines[sender] = sample
        return False

    def _verdict(
        self,
        sender: Sender,
        p_ned: FloatArray,
        q_ned_frd: FloatArray,
        t_source_s: float,
        t_local_s: float,
    ) -> Verdict:
        lim = self.limits
        last = self._last
        if last is not None and 0.0 <= last.t_source_s - t_source_s < lim.restart_s:
            return Verdict.DUPLICATE
        q_norm = float(np.linalg.norm(q_ned_frd))
        finite = bool(np.all(np.isfinite(p_ned))) and math.isfinite(q_norm)
        if not (finite and abs(q_norm - 1.0) < 0.01 and math.isfinite(t_source_s)):
            return Verdict.MALFORMED
        values = p_ned.tobytes() + q_ned_frd.tobytes()
        track = self._tracks.get(sender)
        new = _Track(t_source_s, t_local_s, values)
        if track is not None and t_source_s == track.t_source_s and values == track.values:
            return Verdict.DUPLICATE  # the twin of a rejected one (both message types)
        if track is not None:
            if track.leads_to(t_source_s, t_local_s, lim.stamp_jump_s):
                self._new_timelines.pop(sender, None)
            elif not self._new_timeline(sender, new):
                return Verdict.STAMP
            new.repeats = track.repeats + 1 if values == track.values else 0
        self._tracks[sender] = new
        if lim.frozen_count > 0 and new.repeats >= lim.frozen_count:
            return Verdict.FROZEN
        if last is None:
            return Verdict.ACCEPTED
        dt_s = t_local_s - last.t_local_s
        if last.sender == sender:  # a burst read at once: believe its stamps, a little
            dt_s = max(dt_s, min(t_source_s - last.t_source_s, dt_s + _BURST_S))
        allowed_m = lim.jump_margin_m + lim.max_speed_m_s * max(dt_s, 0.0)
        if float(np.linalg.norm(p_ned - last.p_ned)) > allowed_m:
            return Verdict.JUMP
        if not self._innovation_ok(p_ned, t_local_s):
            return Verdict.INNOVATION
        return Verdict.ACCEPTED
