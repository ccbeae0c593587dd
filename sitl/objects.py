"""Objects to grasp, and what happens when the soft gripper closes on them.

The paper's objects (Table I and II): a shuttlecock tube with a 46 g load fixed to its
side (113 g, 238 mm x 66 mm diameter, H-base, 27/30 grasps), a spherical container with
118 g inside (161 g, 70 mm diameter, X-base, 30/30) and a plastic bottle holding 80 g of
water that sloshes (110 g, 210 x 60 x 60 mm, H-base, 20/30).

The grasp rule, evaluated once each time the finger pressure rises through
``close_threshold_kpa``:
1. the nearest free object to the palm (horizontally, within ``search_radius_m``);
2. the vehicle is not tilted more than ``max_tilt_rad``;
3. the shape fits the base: the H-base (cylindrical) holds cylinders and boxes lying
   along its long side and at least as long as it; the X-base (spherical) holds spheres
   and boxes whose footprint diagonal fits in its opening;
4. the fingertips reach below the object's mid-height but not below its base
   (depth window);
5. the horizontal offset of the object from the palm, normalised by the clearance
   between object and open fingertips (plus the fingers' compliance), r < 1;
6. the grasp holds with probability ``grip_quality * s``: s = 1 while the object lies
   inside the open fingertips' opening (the closing fingers meet it and centre it; the
   paper's failures came from the grip, not the reach), then falling linearly to 0 at
   r = 1 across the margin only the fingers' compliance covers (one draw from the
   generator per attempt: deterministic given the generator and the pose).
A held object is a payload of the plant at the pose it was grasped in. When the pressure
falls below ``release_threshold_kpa`` it drops onto the surface below it.

Sloshing: the water is a damped spring-mass in the bottle's two horizontal axes. The
plant already carries its mass rigidly at its rest position; the difference the motion
makes (``-m_w * relative acceleration``) is applied as an external force at that point.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sav_offboard.frames import FloatArray, quat_to_rotmat, wrap_pi
from sitl.plant import Plant
from sitl.vehicle import Terrain


class ObjectShape(enum.Enum):
    CYLINDER = "cylinder"
    """Lying along its x axis: size (length, diameter, diameter)."""
    SPHERE = "sphere"
    """Size (diameter, diameter, diameter)."""
    BOX = "box"
    """Lying with its longest side along x: size (length, width, height)."""


class GripperBase(enum.Enum):
    H = "H"
    """Cylindrical configuration: fingertips on a 150 x 90 mm rectangle, closing across."""
    X = "X"
    """Spherical configuration: fingertips on a 160 mm diagonal, closing radially."""


class GraspOutcome(enum.Enum):
    ATTACHED = "attached"
    FAILED = "failed"
    RELEASED = "released"


class GraspFailure(enum.Enum):
    """Why a closing gripper did not pick an object up; values read as messages."""

    NO_OBJECT = "no object under the gripper"
    TILTED = "vehicle tilted too far to grasp"
    WRONG_SHAPE = "object shape does not suit this gripper base"
    MISALIGNED = "object not aligned with the gripper's long side"
    TOO_HIGH = "fingertips do not reach below the object's middle"
    TOO_LOW = "fingertips below the object's base"
    OFF_CENTRE = "object outside the fingertips' opening"
    SLIPPED = "fingers closed but the object slipped out"


@dataclass(frozen=True)
class SloshParams:
    """Liquid in a container, as a damped spring-mass along the container's x and y.

    mass_kg: moving liquid mass (part of the object's mass), kg. frequency_hz: natural
    frequency per axis (x, y), Hz. damping_ratio: per axis. max_displacement_m: how far
    the liquid's CoG can move per axis before it meets the wall, m.
    """

    mass_kg: float
    frequency_hz: tuple[float, float]
    damping_ratio: float
    max_displacement_m: tuple[float, float]

    def __post_init__(self) -> None:
        if self.mass_kg <= 0 or min(self.frequency_hz) <= 0:
            raise ValueError("slosh mass_kg and frequency_hz must be > 0")
        if self.damping_ratio < 0 or min(self.max_displacement_m) <= 0:
            raise ValueError("slosh damping_ratio >= 0 and max_displacement_m > 0")


@dataclass(frozen=True)
class ObjectParams:
    """An object lying on the floor or a table.

    size_m: extents along the object's own (x, y, z), m (see ObjectShape).
    p_ne_m: (north, east) of its geometric centre, m; it rests on the highest surface
    under that point. yaw_rad: heading of its x axis, rad.
    com_offset_m: its CoG relative to the geometric centre, object axes, m.
    grip_quality: probability that a perfectly centred grasp holds, 0..1.
    """

    name: str
    shape: ObjectShape
    mass_kg: float
    size_m: tuple[float, float, float]
    p_ne_m: tuple[float, float]
    yaw_rad: float = 0.0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grip_quality: float = 1.0
    slosh: SloshParams | None = None

    def __post_init__(self) -> None:
        if self.mass_kg <= 0 or min(self.size_m) <= 0:
            raise ValueError(f"object {self.name!r}: mass_kg and size_m must be > 0")
        if not 0.0 <= self.grip_quality <= 1.0:
            raise ValueError(f"object {self.name!r}: grip_quality must be in [0, 1]")
        if self.slosh is not None and self.slosh.mass_kg >= self.mass_kg:
            raise ValueError(f"object {self.name!r}: slosh mass must be below the total")

    def inertia_kg_m2(self) -> tuple[float, float, float]:
        """Principal moments about its geometric centre along its own axes, kg m^2."""
        m = self.mass_kg
        a, b, c = self.size_m
        if self.shape is ObjectShape.SPHERE:
            i = 0.4 * m * (a / 2) ** 2  # a solid ball: the container is full
            return (i, i, i)
        if self.shape is ObjectShape.CYLINDER:
            r = b / 2
            ix = 0.5 * m * r * r
            it = m * (3 * r * r + a * a) / 12.0
            return (ix, it, it)
        return (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12)


@dataclass(frozen=True)
class GripperGeometry:
    """The gripper's shape and the thresholds of grasping."""

    base: GripperBase = GripperBase.H
    palm_offset_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.05)
    """Centre of the palm (the finger roots) relative to the vehicle's CoG, m, FRD."""
    finger_length_m: float = 0.09
    """Finger length, m (paper: 90 x 20 mm)."""
    finger_angle_rad: float = math.radians(25.0)
    """Finger inclination from the vertical when deflated, rad (paper: 25 degrees)."""
    h_tolerance_m: tuple[float, float] = (0.150, 0.090)
    """H-base opening between open fingertips, (along body x, across body y), m."""
    x_tolerance_m: float = 0.160
    """X-base opening (fingertip diagonal), m."""
    finger_width_m: float = 0.020
    """Finger width, m: how much of a finger must land on a long object."""
    compliance_m: float = 0.010
    """How far soft fingers push an object towards the centre while closing, m."""
    max_tilt_rad: float = math.radians(20.0)
    """Largest tilt of the vehicle at which a grasp can work, rad."""
    close_threshold_kpa: float = 45.0
    """Finger pressure at which the grip is firm enough to lift, kPa."""
    release_threshold_kpa: float = 15.0
    """Finger pressure below which a held object falls out, kPa."""
    search_radius_m: float = 0.3
    """Objects farther than this from the palm (horizontally) are not considered, m."""

    def __post_init__(self) -> None:
        if not self.release_threshold_kpa < self.close_threshold_kpa:
            raise ValueError("gripper release_threshold_kpa must be < close_threshold_kpa")
        if self.finger_length_m <= 0 or min(self.h_tolerance_m) <= 0 or self.x_tolerance_m <= 0:
            raise ValueError("gripper finger length and tolerances must be > 0")

    @property
    def reach_m(self) -> float:
        """Vertical distance from the palm down to the open fingertips, m."""
        return self.finger_length_m * math.cos(self.finger_angle_rad)

    def depth_window_m(self, obj: ObjectParams) -> tuple[float, float]:
        """Allowed depth of the fingertips below the object's top, (min, max), m."""
        h = obj.size_m[2]
        return 0.5 * h, min(self.reach_m + 0.01, h + 0.005)


@dataclass(frozen=True)
class ObjectState:
    """Where an object is now. p_ned: its geometric centre (3,), m, NED (while held:
    where it was grasped; see GraspWorld.object_pose_ned for the moving pose)."""

    name: str
    p_ned: FloatArray
    yaw_rad: float
    held: bool
    surface: str


@dataclass(frozen=True)
class GraspEvent:
    """Something that happened to an object at ``t_s`` (s); ``probability`` is the
    success chance of an attempt (0 when the geometry ruled it out)."""

    t_s: float
    name: str
    outcome: GraspOutcome
    reason: GraspFailure | None = None
    probability: float = 0.0
    detail: str = field(default="", compare=False)


class _Slosh:
    """The liquid's displacement in the container's (x, y), integrated at <= 1 ms."""

    def __init__(self, p: SloshParams, point_frd_m: tuple[float, float, float],
                 yaw_rel_rad: float) -> None:
        self.p = p
        self.point = point_frd_m
        self.c, self.s = math.cos(yaw_rel_rad), math.sin(yaw_rel_rad)
        self.w = tuple(2 * math.pi * f for f in p.frequency_hz)
        self.x = [0.0, 0.0]
        self.xd = [0.0, 0.0]
        self.force_frd = (0.0, 0.0, 0.0)

    def advance(self, dt_s: float, f_frd: FloatArray, w_frd: FloatArray,
                dw_frd: FloatArray) -> tuple[float, float, float]:
        r = np.asarray(self.point)
        # Specific force at the liquid's rest point: f_O + dw x r + w x (w x r).
        f = f_frd + np.cross(dw_frd, r) + np.cross(w_frd, np.cross(w_frd, r))
        fl = (self.c * f[0] + self.s * f[1], -self.s * f[0] + self.c * f[1])
        n = max(1, math.ceil(dt_s / 0.001 - 1e-9))
        h = dt_s / n
        zeta = self.p.damping_ratio
        acc = [0.0, 0.0]
        for _ in range(n):
            for i in range(2):
                wn = self.w[i]
                acc[i] = -wn * wn * self.x[i] - 2 * zeta * wn * self.xd[i] - fl[i]
                # Semi-implicit Euler: stable for the stiff wall-free oscillator.
                self.xd[i] += h * acc[i]
                self.x[i] += h * self.xd[i]
                lim = self.p.max_displacement_m[i]
                if abs(self.x[i]) > lim:
                    self.x[i] = math.copysign(lim, self.x[i])
                    self.xd[i] = 0.0  # the liquid meets the wall and stops
        m = self.p.mass_kg
        fx, fy = -m * acc[0], -m * acc[1]
        self.force_frd = (self.c * fx - self.s * fy, self.s * fx + self.c * fy, 0.0)
        return self.force_frd


@dataclass
class _Object:
    params: ObjectParams
    p_ned: FloatArray
    yaw_rad: float
    surface: str
    held: bool = False
    offset_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rel_rad: float = 0.0
    slosh: _Slosh | None = None


class GraspWorld:
    """The objects, the gripper geometry, and the grasp/release rule.

    Call ``step(plant, pressure_kpa, t_s)`` after every plant step with the gripper's
    true pressure.
    """

    def __init__(
        self,
        objects: Sequence[ObjectParams],
        geometry: GripperGeometry,
        terrain: Terrain,
        rng: np.random.Generator,
    ) -> None:
        names = [o.name for o in objects]
        if len(set(names)) != len(names):
            raise ValueError(f"object names must be unique: {names}")
        self._geo = geometry
        self._terrain = terrain
        self._rng = rng
        self._objects: dict[str, _Object] = {}
        for o in objects:
            n, e = o.p_ne_m
            z = terrain.z_ned_at(n, e) - 0.5 * o.size_m[2]
            self._objects[o.name] = _Object(
                o, np.array([n, e, z]), o.yaw_rad, terrain.surface_name_at(n, e)
            )
        self._closed = False
        self._t_last: float | None = None

    @property
    def geometry(self) -> GripperGeometry:
        return self._geo

    @property
    def objects(self) -> tuple[ObjectState, ...]:
        """Every object now."""
        return tuple(
            ObjectState(o.params.name, o.p_ned.copy(), o.yaw_rad, o.held, o.surface)
            for o in self._objects.values()
        )

    @property
    def held(self) -> tuple[str, ...]:
        """Names of the objects in the gripper."""
        return tuple(n for n, o in self._objects.items() if o.held)

    def object_pose_ned(self, name: str, plant: Plant) -> FloatArray:
        """Geometric centre (3,), m, NED, of object ``name`` now (moving with the
        vehicle while held)."""
        o = self._objects[name]
        if not o.held:
            return o.p_ned.copy()
        st = plant.state
        rot = quat_to_rotmat(st.q_ned_frd)
        com_off = _yaw_rot(o.yaw_rel_rad) @ np.asarray(o.params.com_offset_m)
        return np.asarray(st.p_ned + rot @ (np.asarray(o.offset_frd_m) - com_off))

    def grasp_point_ned(self, name: str, yaw_rad: float | None = None) -> FloatArray:
        """The body-origin position (3,), m, NED, that puts object ``name`` centred under
        a level palm with the fingertips in the middle of the depth window. ``yaw_rad``
        defaults to the object's heading (the H-base's long side along it)."""
        o = self._objects[name]
        lo, hi = self._geo.depth_window_m(o.params)
        depth = 0.5 * (lo + hi)
        top_z = o.p_ned[2] - 0.5 * o.params.size_m[2]
        tip_z = top_z + depth
        palm = np.asarray(self._geo.palm_offset_frd_m)
        yaw = o.yaw_rad if yaw_rad is None else yaw_rad
        palm_ned = _yaw_rot(yaw) @ palm
        z = tip_z - self._geo.reach_m - palm[2]
        return np.array([o.p_ned[0] - palm_ned[0], o.p_ned[1] - palm_ned[1], z])

    def step(self, plant: Plant, pressure_kpa: float, t_s: float) -> list[GraspEvent]:
        """Apply the grasp rule for the gripper's pressure now (kPa) at time ``t_s`` (s)."""
        events: list[GraspEvent] = []
        dt = 0.0 if self._t_last is None else max(0.0, t_s - self._t_last)
        self._t_last = t_s
        geo = self._geo
        if not self._closed and pressure_kpa >= geo.close_threshold_kpa:
            self._closed = True
            events.append(self._attempt(plant, t_s))
        elif self._closed and pressure_kpa < geo.release_threshold_kpa:
            self._closed = False
            events.extend(self._release(plant, t_s))
        if dt > 0.0:
            self._advance_slosh(plant, dt)
        return events

    # ------------------------------------------------------------------ internals

    def _attempt(self, plant: Plant, t_s: float) -> GraspEvent:
        geo = self._geo
        st = plant.state
        rot = quat_to_rotmat(st.q_ned_frd)
        palm = st.p_ned + rot @ np.asarray(geo.palm_offset_frd_m)
        free = [o for o in self._objects.values() if not o.held]
        if not free:
            return GraspEvent(t_s, "", GraspOutcome.FAILED, GraspFailure.NO_OBJECT)
        obj = min(free, key=lambda o: float(np.hypot(*(o.p_ned[:2] - palm[:2]))))
        p = obj.params
        dist = float(np.hypot(*(obj.p_ned[:2] - palm[:2])))
        if dist > geo.search_radius_m:
            return GraspEvent(t_s, "", GraspOutcome.FAILED, GraspFailure.NO_OBJECT,
                              detail=f"nearest {p.name} at {dist:.3f} m")

        def fail(reason: GraspFailure, detail: str = "") -> GraspEvent:
            return GraspEvent(t_s, p.name, GraspOutcome.FAILED, reason, detail=detail)

        tilt = math.acos(max(-1.0, min(1.0, float(rot[2, 2]))))
        if tilt > geo.max_tilt_rad:
            return fail(GraspFailure.TILTED, f"tilt {math.degrees(tilt):.1f} deg")
        yaw_v = math.atan2(rot[1, 0], rot[0, 0])
        yaw_rel = wrap_pi(obj.yaw_rad - yaw_v)
        # Offset of the object's centre from the palm, in the gripper's (x, y).
        d_ned = obj.p_ned[:2] - palm[:2]
        ex = math.cos(yaw_v) * d_ned[0] + math.sin(yaw_v) * d_ned[1]
        ey = -math.sin(yaw_v) * d_ned[0] + math.cos(yaw_v) * d_ned[1]

        lo, hi = geo.depth_window_m(p)
        tip_z = palm[2] + geo.reach_m * float(rot[2, 2])
        depth = tip_z - (obj.p_ned[2] - 0.5 * p.size_m[2])
        length, width, _h = p.size_m
        if geo.base is GripperBase.H:
            if p.shape is ObjectShape.SPHERE or length < geo.h_tolerance_m[0]:
                return fail(GraspFailure.WRONG_SHAPE, f"{p.shape.value} {length:.3f} m long")
            # A lying object is symmetric end to end: compare headings modulo pi.
            mis = abs(wrap_pi(2.0 * yaw_rel)) / 2.0
            if mis > math.radians(20.0):
                return fail(GraspFailure.MISALIGNED, f"{math.degrees(mis):.1f} deg")
            across = abs(length * math.sin(mis)) + abs(width * math.cos(mis))
            ey_open = 0.5 * (geo.h_tolerance_m[1] - across)
            ex_open = 0.5 * (length - geo.h_tolerance_m[0]) + 0.5 * geo.finger_width_m
            ey_max = ey_open + geo.compliance_m
            ex_max = ex_open + geo.compliance_m
            if ey_max <= 0.0:
                return fail(GraspFailure.WRONG_SHAPE, f"{across:.3f} m too wide")
            r = math.hypot(ex / ex_max, ey / ey_max)
            r_open = math.hypot(ex / ex_open, ey / ey_open) if ey_open > 0.0 else math.inf
        else:
            if p.shape is ObjectShape.CYLINDER:
                return fail(GraspFailure.WRONG_SHAPE, "cylinder on the X-base")
            extent = length if p.shape is ObjectShape.SPHERE else math.hypot(length, width)
            r_open_m = 0.5 * (geo.x_tolerance_m - extent)
            r_max = r_open_m + geo.compliance_m
            if r_max <= 0.0:
                return fail(GraspFailure.WRONG_SHAPE, f"{extent:.3f} m too wide")
            r = math.hypot(ex, ey) / r_max
            r_open = math.hypot(ex, ey) / r_open_m if r_open_m > 0.0 else math.inf
        if depth < lo:
            return fail(GraspFailure.TOO_HIGH, f"depth {depth * 1000:.0f} mm < {lo * 1000:.0f}")
        if depth > hi:
            return fail(GraspFailure.TOO_LOW, f"depth {depth * 1000:.0f} mm > {hi * 1000:.0f}")
        if r >= 1.0:
            return fail(GraspFailure.OFF_CENTRE, f"offset ({ex:.3f}, {ey:.3f}) m, r {r:.2f}")
        prob = p.grip_quality * _centring_share(r, r_open)
        if float(self._rng.random()) >= prob:
            return GraspEvent(t_s, p.name, GraspOutcome.FAILED, GraspFailure.SLIPPED, prob,
                              detail=f"r {r:.2f}")

        # Held where it is: its CoG relative to the body origin, in body axes.
        yaw_m = _yaw_rot(obj.yaw_rad)
        com_ned = obj.p_ned + yaw_m @ np.asarray(p.com_offset_m)
        off = rot.T @ (com_ned - st.p_ned)
        offset = (float(off[0]), float(off[1]), float(off[2]))
        rel = _yaw_rot(yaw_rel)
        inertia = np.diag(p.inertia_kg_m2())
        inertia_frd = rel @ inertia @ rel.T
        plant.attach_payload(p.name, p.mass_kg, offset,
                             (float(inertia_frd[0, 0]), float(inertia_frd[1, 1]),
                              float(inertia_frd[2, 2])))
        obj.held = True
        obj.offset_frd_m = offset
        obj.yaw_rel_rad = yaw_rel
        obj.surface = "gripper"
        if p.slosh is not None:
            obj.slosh = _Slosh(p.slosh, offset, yaw_rel)
        return GraspEvent(t_s, p.name, GraspOutcome.ATTACHED, None, prob, detail=f"r {r:.2f}")

    def _release(self, plant: Plant, t_s: float) -> list[GraspEvent]:
        events = []
        for o in self._objects.values():
            if not o.held:
                continue
            centre = self.object_pose_ned(o.params.name, plant)
            plant.detach_payload(o.params.name)
            plant.clear_external_wrench(_slosh_key(o.params.name))
            st = plant.state
            rot = quat_to_rotmat(st.q_ned_frd)
            yaw_v = math.atan2(rot[1, 0], rot[0, 0])
            n, e = float(centre[0]), float(centre[1])
            z = self._terrain.z_ned_at(n, e) - 0.5 * o.params.size_m[2]
            o.p_ned = np.array([n, e, z])
            o.yaw_rad = wrap_pi(yaw_v + o.yaw_rel_rad)
            o.held = False
            o.slosh = None
            o.surface = self._terrain.surface_name_at(n, e)
            events.append(GraspEvent(t_s, o.params.name, GraspOutcome.RELEASED,
                                     detail=f"onto {o.surface}"))
        return events

    def _advance_slosh(self, plant: Plant, dt_s: float) -> None:
        sloshing = [o for o in self._objects.values() if o.held and o.slosh is not None]
        if not sloshing:
            return
        f = plant.specific_force_frd
        st = plant.state
        dw = plant.angular_accel_frd
        for o in sloshing:
            assert o.slosh is not None
            force = o.slosh.advance(dt_s, f, st.w_frd, dw)
            plant.set_external_wrench(_slosh_key(o.params.name), force, o.slosh.point)

    def slosh_displacement_m(self, name: str) -> tuple[float, float]:
        """The liquid's displacement in object ``name``'s (x, y), m (zeros if none)."""
        o = self._objects[name]
        if o.slosh is None:
            return (0.0, 0.0)
        return (o.slosh.x[0], o.slosh.x[1])


def _centring_share(r: float, r_open: float) -> float:
    """Share of grasps the position allows at normalised offset ``r`` (< 1, compliance
    included) when ``r_open`` is the same offset normalised by the opening alone: all
    while the object is inside the opening, then linearly down to none at r = 1."""
    if r_open <= 1.0:
        return 1.0
    r_edge = r / r_open  # where this direction of offset leaves the opening (0 if none)
    return max(0.0, (1.0 - r) / (1.0 - r_edge))


def _slosh_key(name: str) -> str:
    return f"slosh:{name}"


def _yaw_rot(yaw_rad: float) -> FloatArray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
