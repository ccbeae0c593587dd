"""The true vehicle and its surroundings, as frozen parameter sets.

These are what the simulated world *is*, not what the flight controller or the
daemon believe (those live in the scenario's ``fcu`` section and the daemon's own
config). The defaults are the paper's vehicle: 1.002 kg in total (732 g quadrotor
base + 270 g soft gripper), 385 mm motor-to-motor diagonal, 245 mm tall.

Frames: body FRD with its origin at the vehicle's own centre of gravity (without
payloads), world NED with its origin at the height of that point when the vehicle
stands level on the floor, so a landed vehicle reads ``z = 0``. The floor therefore
lies at ``z_ned = landing_height_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sitl.battery import BatteryParams
from sitl.wind import WindParams

#: Motor positions are PX4's quad_x order: 1 front-right, 2 rear-left, 3 front-left,
#: 4 rear-right. Unit directions (x forward, y right) of each arm.
QUAD_X_ARM_DIRECTIONS: tuple[tuple[float, float], ...] = (
    (math.sqrt(0.5), math.sqrt(0.5)),
    (-math.sqrt(0.5), -math.sqrt(0.5)),
    (math.sqrt(0.5), -math.sqrt(0.5)),
    (-math.sqrt(0.5), math.sqrt(0.5)),
)
#: Spin direction of each rotor seen from above: +1 counter-clockwise (motors 1, 2),
#: -1 clockwise (3, 4). A CCW rotor's drag torque yaws the body clockwise seen from
#: above, i.e. positive yaw in FRD.
QUAD_X_SPIN: tuple[float, ...] = (1.0, 1.0, -1.0, -1.0)


@dataclass(frozen=True)
class VehicleParams:
    """The true airframe, rotors and battery.

    Rotor model: thrust per rotor is linear in the lagged command (like PX4 SIH, so
    PX4's hover-thrust model ``a = g T / T_hover`` holds):
    ``T_i = u_i * max_thrust_per_rotor_n * rotor_thrust_scale[i] * (V / thrust_ref_voltage_v)
    ** thrust_voltage_exponent * ground_effect_gain``; drag torque ``Q_i = spin_i *
    torque_per_thrust_m * T_i``. The lag is first order with separate time constants
    for spinning up and down.
    """

    mass_kg: float = 1.002
    """Mass without payloads, kg (paper: 732 g base + 270 g gripper)."""
    inertia_kg_m2: tuple[float, float, float] = (0.0112, 0.0115, 0.0205)
    """Principal moments of inertia about the CoG along FRD axes, kg m^2."""
    cog_offset_frd_m: tuple[float, float, float] = (0.004, -0.003, 0.0)
    """Where the CoG sits relative to the rotors' geometric centre, m, FRD (a real
    airframe is never perfectly balanced)."""
    arm_length_m: float = 0.1925
    """Centre to motor axis, m (half of the 385 mm diagonal)."""
    rotor_z_frd_m: float = -0.03
    """Height of the rotor plane relative to the geometric centre, m, FRD (negative: above)."""
    rotor_radius_m: float = 0.1016
    """Propeller radius, m (8 in propellers); sets ground effect and induced power."""
    max_thrust_per_rotor_n: float = 5.055
    """Thrust of one rotor at command 1 and ``thrust_ref_voltage_v``, N. With 1.002 kg it
    puts the true hover command at 0.486 (the FCU is told 0.50)."""
    rotor_thrust_scale: tuple[float, float, float, float] = (1.0, 0.99, 1.01, 1.0)
    """Per-rotor thrust factor, PX4 motor order (no two propellers are equal)."""
    motor_tau_up_s: float = 0.030
    """Time constant of the rotor thrust when the command rises, s."""
    motor_tau_down_s: float = 0.045
    """Time constant of the rotor thrust when the command falls, s (props brake slower)."""
    torque_per_thrust_m: float = 0.016
    """Rotor drag torque over thrust, N m / N."""
    drag_frd_n_s_m: tuple[float, float, float] = (0.18, 0.18, 0.30)
    """Linear aerodynamic drag of the airframe per axis of FRD, N / (m/s), on the
    air-relative velocity."""
    angular_drag_n_m_s_rad: float = 0.0015
    """Rotational damping, N m / (rad/s), on each body rate."""
    thrust_ref_voltage_v: float = 16.4
    """Battery voltage at which ``max_thrust_per_rotor_n`` holds, V."""
    thrust_voltage_exponent: float = 1.5
    """Max thrust scales with (V / V_ref) to this power (2 for an ideal ESC-motor-prop,
    less in practice)."""
    propulsion_efficiency: float = 0.45
    """Induced (momentum theory) power over electrical power, 0..1; sets the current."""
    ground_effect: bool = True
    """Cheeseman-Bennett thrust gain near a surface below the rotors."""
    ground_effect_max_gain: float = 1.3
    """Clamp of the ground-effect gain (the formula diverges at a quarter rotor radius)."""
    landing_height_m: float = 0.13
    """Height of the CoG above the floor when the vehicle rests level on the deflated
    gripper's fingertips, m. The floor lies at ``z_ned = landing_height_m``."""
    landing_footprint_m: tuple[float, float] = (0.07, 0.05)
    """Half sizes (x, y) of the rectangle of the four contact points (fingertips), m."""
    battery: BatteryParams = field(default_factory=BatteryParams)

    def __post_init__(self) -> None:
        _require(self.mass_kg > 0, "mass_kg must be > 0")
        _require(all(i > 0 for i in self.inertia_kg_m2), "inertia_kg_m2 must be > 0")
        _require(self.arm_length_m > 0, "arm_length_m must be > 0")
        _require(self.rotor_radius_m > 0, "rotor_radius_m must be > 0")
        _require(self.max_thrust_per_rotor_n > 0, "max_thrust_per_rotor_n must be > 0")
        _require(all(s > 0 for s in self.rotor_thrust_scale), "rotor_thrust_scale must be > 0")
        _require(
            self.motor_tau_up_s > 0 and self.motor_tau_down_s > 0, "motor time constants > 0"
        )
        _require(0 < self.propulsion_efficiency <= 1, "propulsion_efficiency in (0, 1]")
        _require(self.ground_effect_max_gain >= 1, "ground_effect_max_gain must be >= 1")
        _require(self.landing_height_m > 0, "landing_height_m must be > 0")
        _require(self.thrust_ref_voltage_v > 0, "thrust_ref_voltage_v must be > 0")

    def rotor_positions_frd_m(self) -> tuple[tuple[float, float, float], ...]:
        """Rotor hub positions relative to the CoG (body origin), m, FRD; PX4 motor order."""
        cx, cy, cz = self.cog_offset_frd_m
        arm = self.arm_length_m
        return tuple(
            (arm * dx - cx, arm * dy - cy, self.rotor_z_frd_m - cz)
            for dx, dy in QUAD_X_ARM_DIRECTIONS
        )

    def contact_points_frd_m(self) -> tuple[tuple[float, float, float], ...]:
        """The four ground-contact points relative to the CoG, m, FRD."""
        fx, fy = self.landing_footprint_m
        h = self.landing_height_m
        return ((fx, fy, h), (-fx, fy, h), (-fx, -fy, h), (fx, -fy, h))


@dataclass(frozen=True)
class Surface:
    """A raised horizontal rectangle (a table): the vehicle can land on it, objects rest
    on it, and it reflects rotor downwash (ground effect).

    center_ne_m: (north, east) of its centre, m. size_m: full (north, east) extent, m.
    height_m: top above the floor, m.
    """

    name: str
    center_ne_m: tuple[float, float]
    size_m: tuple[float, float]
    height_m: float

    def __post_init__(self) -> None:
        _require(self.size_m[0] > 0 and self.size_m[1] > 0, "surface size_m must be > 0")
        _require(self.height_m > 0, "surface height_m must be > 0")

    def contains(self, north_m: float, east_m: float) -> bool:
        """True when the point (north, east) in m lies over the surface."""
        return (
            abs(north_m - self.center_ne_m[0]) <= 0.5 * self.size_m[0]
            and abs(east_m - self.center_ne_m[1]) <= 0.5 * self.size_m[1]
        )


@dataclass(frozen=True)
class GroundParams:
    """Stiff damped penalty contact at each contact point, with viscous friction bounded
    by Coulomb's limit (no sticking state: a resting vehicle with no sideways force
    does not move; a sideways force makes it creep at ``F / damping``)."""

    stiffness_n_m: float = 30000.0
    """Normal stiffness per contact point, N/m (static sink of a 1 kg vehicle: 0.08 mm)."""
    damping_n_s_m: float = 200.0
    """Normal damping per contact point, N/(m/s) (overdamped for 1 kg: no bounce)."""
    friction_coeff: float = 0.6
    """Coulomb friction coefficient (silicone fingertips on a floor)."""
    friction_damping_n_s_m: float = 100.0
    """Tangential viscous coefficient per point, N/(m/s), below the Coulomb limit."""

    def __post_init__(self) -> None:
        _require(self.stiffness_n_m > 0, "ground stiffness_n_m must be > 0")
        _require(self.damping_n_s_m >= 0, "ground damping_n_s_m must be >= 0")
        _require(self.friction_coeff >= 0, "ground friction_coeff must be >= 0")
        _require(self.friction_damping_n_s_m >= 0, "ground friction_damping_n_s_m >= 0")


@dataclass(frozen=True)
class EnvironmentParams:
    """The world around the vehicle."""

    gravity_m_s2: float = 9.80665
    """Gravity, m/s^2 (acts along +z NED)."""
    air_density_kg_m3: float = 1.225
    """Air density, kg/m^3 (induced power, hence battery current)."""
    wind: WindParams = field(default_factory=WindParams)
    ground: GroundParams = field(default_factory=GroundParams)
    surfaces: tuple[Surface, ...] = ()
    """Raised surfaces (tables) above the floor."""
    integration_step_s: float = 0.001
    """Largest internal RK4 step of the plant, s."""

    def __post_init__(self) -> None:
        _require(self.gravity_m_s2 > 0, "gravity_m_s2 must be > 0")
        _require(self.air_density_kg_m3 > 0, "air_density_kg_m3 must be > 0")
        _require(0 < self.integration_step_s <= 0.001, "integration_step_s in (0, 0.001]")


class Terrain:
    """Heights of the floor and the surfaces on it, in NED.

    The floor is at ``z_ned = vehicle.landing_height_m`` so that the vehicle's CoG is at
    ``z = 0`` when it rests level on the floor.
    """

    def __init__(self, vehicle: VehicleParams, env: EnvironmentParams) -> None:
        self.floor_z_ned_m = vehicle.landing_height_m
        self._surfaces = tuple(sorted(env.surfaces, key=lambda s: -s.height_m))

    @property
    def surfaces(self) -> tuple[Surface, ...]:
        """The raised surfaces, highest first."""
        return self._surfaces

    def z_ned_at(self, north_m: float, east_m: float) -> float:
        """NED z (m) of the highest surface under (north, east), else of the floor."""
        for s in self._surfaces:
            if s.contains(north_m, east_m):
                return self.floor_z_ned_m - s.height_m
        return self.floor_z_ned_m

    def surface_name_at(self, north_m: float, east_m: float) -> str:
        """Name of the highest surface under (north, east), ``"floor"`` if none."""
        for s in self._surfaces:
            if s.contains(north_m, east_m):
                return s.name
        return "floor"


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)
