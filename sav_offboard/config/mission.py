"""The mission's sections: what the mission state machine
(``sav_offboard.mission.machine``) flies, where, how fast, and its failsafe timing.

Positions and altitudes are absolute in the world NED frame the vehicle estimate uses
(mocap / FCU local frame): an ``*_altitude_m`` of a means z_ned = -a; ``*_ne_m`` is
(north, east) in m.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from sav_offboard.config.links import GripperPwmConfig
from sav_offboard.config.reference import ReferenceConfig
from sav_offboard.config.validate import Checks, Section

TRAJECTORY_SHAPES = ("circle",)


class MissionKind(enum.Enum):
    """Which flight the mission flies."""

    GRASP = "grasp"
    """Take off, fly to the object, descend, inflate and hold, lift, transport, release,
    return, land."""
    HOVER = "hover"
    """Take off, hover for ``hover.duration_s``, land."""
    TRAJECTORY = "trajectory"
    """Take off, fly to the trajectory's start, fly it (the circle), return, land."""


def _check_ne(c: Checks, key: str, ne_m: tuple[float, ...]) -> None:
    c.that(len(ne_m) == 2 and all(math.isfinite(x) for x in ne_m), key,
           "must be [north, east] in m, two finite numbers")


@dataclass(frozen=True)
class ToleranceConfig(Section):
    """When a move counts as arrived."""

    position_m: float = 0.15
    """Largest distance to the target, m."""
    speed_m_s: float = 0.2
    """Largest speed, m/s."""
    settle_timeout_s: float = 15.0
    """Time after a move's planned end to arrive before landing where it is, s."""

    def check(self, c: Checks) -> None:
        c.positive("position_m", "speed_m_s", "settle_timeout_s")


@dataclass(frozen=True)
class PreflightConfig(Section):
    """Checks before arming: FCU link, mocap, FCU estimator, gripper (grasp only)."""

    settle_s: float = 1.0
    """How long all checks must pass without a break before arming, s."""
    timeout_s: float = 120.0
    """Give up (the mission does not start) when the checks have not passed by then, s."""

    def check(self, c: Checks) -> None:
        c.non_negative("settle_s")
        c.positive("timeout_s")


@dataclass(frozen=True)
class ArmingConfig(Section):
    """Entering offboard and arming."""

    stream_lead_s: float = 0.5
    """Idle setpoints streamed before offboard is requested, s (PX4 needs a live stream)."""
    timeout_s: float = 15.0
    """Give up and disarm when not armed in offboard by then, s."""

    def check(self, c: Checks) -> None:
        c.non_negative("stream_lead_s")
        c.positive("timeout_s")


@dataclass(frozen=True)
class TakeoffConfig(Section):
    """The climb from the ground (observer output applied only clear of the ground)."""

    altitude_m: float = 1.0
    """Altitude to climb to above the NED origin, m (z = -altitude_m)."""
    speed_m_s: float = 0.3
    """The climb's top speed after lift-off, m/s (a minimum-jerk climb: its average
    speed is 8/15 of this)."""
    observer_height_m: float = 0.1
    """The observer's output is applied only above this height over the take-off point,
    m, in every state: below it ground contact and ground effect are not a payload (the
    vehicle is clear of its own landing gear and most of the ground effect), and a vehicle
    pushed onto the floor in flight does not teach the observer the floor's reaction."""
    liftoff_start: float = 0.6
    """The lift-off's thrust ramp starts at this fraction of the configured hover thrust
    (below any vehicle within 40 % of its configured weight)."""
    liftoff_rate_s: float = 0.15
    """... and rises by this fraction of the configured hover thrust per second."""
    liftoff_max: float = 1.6
    """... up to this fraction of it, where it holds."""
    liftoff_height_m: float = 0.02
    """Lift-off: the mocap height this far above the take-off point, m; the thrust then
    (less the ramp's rise since it passed the weight) is the hover thrust's estimate."""
    liftoff_timeout_s: float = 10.0
    """No lift-off this long after the ramp began: back to idle and disarm, s."""

    def check(self, c: Checks) -> None:
        c.positive("altitude_m", "speed_m_s", "liftoff_start", "liftoff_rate_s",
                   "liftoff_height_m", "liftoff_timeout_s")  # fmt: skip
        c.non_negative("observer_height_m")
        c.that(self.liftoff_max > self.liftoff_start, "liftoff_max",
               "must be above liftoff_start")  # fmt: skip


@dataclass(frozen=True)
class HoverConfig(Section):
    """Mission kind ``hover``: hover above the take-off point."""

    duration_s: float = 20.0
    """Hover time at the take-off altitude, s."""

    def check(self, c: Checks) -> None:
        c.positive("duration_s")


@dataclass(frozen=True)
class TrajectoryConfig(Section):
    """Mission kind ``trajectory``: the shape comes from ``reference`` (circle_*)."""

    shape: str = "circle"
    """Trajectory to fly: "circle" (the observer test, ``reference.circle_*``)."""

    def check(self, c: Checks) -> None:
        c.that(self.shape in TRAJECTORY_SHAPES, "shape",
               f"must be one of {', '.join(TRAJECTORY_SHAPES)}")


@dataclass(frozen=True)
class GraspConfig(Section):
    """Mission kind ``grasp`` (paper, section IV-A3)."""

    object_ne_m: tuple[float, float] = (1.5, 0.0)
    """Object position, north and east, m."""
    approach_altitude_m: float = 1.0
    """Altitude of the approach, straight above the object, m (z = -altitude)."""
    grasp_altitude_m: float = 0.415
    """Altitude of the vehicle's origin (its CoG) when grasping, m: the fingertips, about
    0.13 m below it when open, must reach below the object's mid-height."""
    descend_speed_m_s: float = 0.2
    """Average speed of the descent onto the object, m/s."""
    hold_s: float = 5.0
    """Hold at the grasp point after the inflate command is acknowledged, s (>= 5: the
    fingers need seconds to inflate)."""
    ack_timeout_s: float = 3.0
    """A gripper command not acknowledged by then has failed, s."""
    confirm_pressure_kpa: float | None = 45.0
    """Grasp confirmed when the gripper pressure reaches this, kPa (null: not checked)."""
    confirm_added_mass_m_s2: float | None = 0.5
    """After the lift, grasp confirmed when the observer's d_ned z (down) has risen by at
    least this since before the grasp, m/s^2 (null: not checked). A mass dm on a vehicle
    of mass m adds about g * dm / (m + dm): about 1 m/s^2 for 110-161 g. The gripper's
    pressure is high whether or not it holds something; the added mass is not."""
    confirm_window_s: float = 1.0
    """d_ned z is averaged over this long, s: hovering at the approach point before the
    descent (the baseline, clear of the surface's ground effect) and at the lift altitude."""
    confirm_timeout_s: float = 5.0
    """Wait this long past ``hold_s`` (pressure) or after reaching the lift altitude (added
    mass) for the confirmation, s."""
    lift_altitude_m: float = 1.0
    """Altitude to lift the object to before transport, m."""
    dropoff_ne_m: tuple[float, float] = (3.5, 0.0)
    """Drop-off point, north and east, m."""
    release_altitude_m: float = 1.0
    """Altitude at which the object is released, m."""
    release_hold_s: float = 3.0
    """Hold after the release command is acknowledged, s."""
    after_release: str = "return"
    """``return``: fly back (``mission.return_to``) and land there; ``land``: land at the
    drop-off point (experiment campaigns, where what follows the drop-off is not judged)."""

    def check(self, c: Checks) -> None:
        _check_ne(c, "object_ne_m", self.object_ne_m)
        c.that(self.after_release in ("return", "land"), "after_release",
               "must be return or land")
        _check_ne(c, "dropoff_ne_m", self.dropoff_ne_m)
        c.positive("approach_altitude_m", "grasp_altitude_m", "descend_speed_m_s",
                   "ack_timeout_s", "lift_altitude_m", "release_altitude_m")
        c.non_negative("confirm_timeout_s", "release_hold_s")
        c.that(math.isfinite(self.hold_s) and self.hold_s >= 5.0, "hold_s",
               "must be >= 5 s (the gripper needs seconds to inflate)")
        c.that(self.grasp_altitude_m < self.approach_altitude_m, "grasp_altitude_m",
               "must be below approach_altitude_m")
        if self.confirm_pressure_kpa is not None:
            c.positive("confirm_pressure_kpa")
        c.positive("confirm_window_s")
        if self.confirm_added_mass_m_s2 is not None:
            c.positive("confirm_added_mass_m_s2")
            c.that(self.confirm_timeout_s >= self.confirm_window_s, "confirm_timeout_s",
                   "must be >= confirm_window_s (the added mass is averaged over the window)")


@dataclass(frozen=True)
class ReturnConfig(Section):
    """Where the vehicle goes before landing (grasp and trajectory kinds)."""

    ne_m: tuple[float, float] | None = None
    """Landing point, north and east, m (null: the take-off point)."""
    altitude_m: float = 1.0
    """Altitude of the return flight, m."""

    def check(self, c: Checks) -> None:
        if self.ne_m is not None:
            _check_ne(c, "ne_m", self.ne_m)
        c.positive("altitude_m")


@dataclass(frozen=True)
class LandConfig(Section):
    """The descent to the ground (observer output not applied), ground contact, the thrust
    brought down to idle so that the FCU's own land detector fires, and touchdown."""

    speed_m_s: float = 0.3
    """Descent speed, m/s."""
    final_height_m: float = 0.25
    """The last this much of the descent is flown at ``final_speed_m_s``, m."""
    final_speed_m_s: float = 0.15
    """Descent speed near the ground, m/s: the touchdown speed."""
    sink_m: float = 0.2
    """The reference ends this far below the take-off height, m, so thrust drops on contact."""
    touchdown_height_m: float = 0.1
    """On the ground: within this of the take-off height (mocap), m ..."""
    touchdown_speed_m_s: float = 0.05
    """... and slower than this vertically (mocap height over 0.1 s), m/s."""
    contact_s: float = 0.2
    """On the ground this long (through a hysteresis that one noisy sample cannot break)
    is ground contact: the thrust then ramps down to idle, s."""
    ramp_s: float = 1.0
    """Time of the ramp from the controller's thrust to idle, s."""
    touchdown_s: float = 1.0
    """Touchdown is confirmed once the ramp is done, mocap has seen the vehicle on the
    ground this long and the FCU reports it landed, s; then it is disarmed."""
    timeout_s: float = 10.0
    """Time after the descent's planned end to make ground contact, and after the ramp
    for the FCU to report landed, before handing the landing to the FCU, s."""

    def check(self, c: Checks) -> None:
        c.positive("speed_m_s", "final_speed_m_s", "touchdown_height_m",
                   "touchdown_speed_m_s", "timeout_s")
        c.non_negative("final_height_m", "sink_m", "contact_s", "ramp_s", "touchdown_s")


@dataclass(frozen=True)
class DisarmConfig(Section):
    """Disarming after touchdown."""

    timeout_s: float = 3.0
    """A disarm still refused after this is forced, s. It is asked for only once the FCU
    reports landed, so a refusal means its state changed in between."""

    def check(self, c: Checks) -> None:
        c.positive("timeout_s")


@dataclass(frozen=True)
class FailsafeConfig(Section):
    """Failsafe timing."""

    mocap_stale_s: float = 0.5
    """Mocap older than this is lost, s (set from ``mocap.stale_s`` in the daemon's file)."""
    mocap_hold_s: float = 2.0
    """Hold on the FCU's estimate this long for mocap to come back, then land, s."""
    mocap_recover_s: float = 0.5
    """Mocap must be fresh this long to count as back, s."""
    solver_fail_max_s: float = 0.5
    """A controller failing this long without a break hands the landing to the FCU, s."""
    thrust_limit_s: float = 2.0
    """At full thrust this long without a break, below the reference: more than the
    vehicle can lift; land, s."""

    def check(self, c: Checks) -> None:
        c.positive("mocap_stale_s", "mocap_hold_s", "solver_fail_max_s", "thrust_limit_s")
        c.non_negative("mocap_recover_s")


@dataclass(frozen=True)
class MissionConfig(Section):
    """The whole mission. ``reference`` supplies the transit speed, heading and circle."""

    kind: MissionKind = MissionKind.HOVER
    """grasp | hover | trajectory (hover, the gentlest, unless the file says otherwise)."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """Transit speed (m/s), heading (deg) and the circle of the trajectory kind."""
    tolerance: ToleranceConfig = field(default_factory=ToleranceConfig)
    """When a move counts as arrived (m, m/s, s)."""
    preflight: PreflightConfig = field(default_factory=PreflightConfig)
    """Checks before arming (s)."""
    arming: ArmingConfig = field(default_factory=ArmingConfig)
    """Entering offboard and arming (s)."""
    takeoff: TakeoffConfig = field(default_factory=TakeoffConfig)
    """The climb (m, m/s)."""
    hover: HoverConfig = field(default_factory=HoverConfig)
    """Kind ``hover`` (s)."""
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    """Kind ``trajectory``."""
    grasp: GraspConfig = field(default_factory=GraspConfig)
    """Kind ``grasp`` (m, m/s, s, kPa, m/s^2)."""
    return_to: ReturnConfig = field(default_factory=ReturnConfig)
    """Where to land (m)."""
    land: LandConfig = field(default_factory=LandConfig)
    """The descent and touchdown (m, m/s, s)."""
    disarm: DisarmConfig = field(default_factory=DisarmConfig)
    """Disarming after touchdown (s)."""
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    """Failsafe timing (s)."""
    gripper_pwm: GripperPwmConfig = field(default_factory=GripperPwmConfig)
    """Pulse widths the mission commands, us (``gripper.pwm`` in the daemon's file)."""
