"""The control sections: the controller choice and rate (``control``), and the core the
controller runs on: ``vehicle``, ``observer``, ``pid``, ``nmpc`` (and the ``reference``).

Every default is the paper's (or the authors' flight code's) value. Angles are degrees
here (``*_deg``) and radians through the ``*_rad`` properties.

The hover thrust is one value, set once and copied into the observer, PID and NMPC
sections (``build_core``): in the daemon's file as ``fcu.hover_thrust``, in a core
mapping of its own (``CoreConfig.from_dict``) as ``vehicle.hover_thrust_norm``. A
``CoreConfig`` whose sections disagree cannot be built; ``with_hover_thrust`` changes it
everywhere at once.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Self

import numpy as np

from sav_offboard.config.reference import ReferenceConfig
from sav_offboard.config.validate import (
    Checks,
    ConfigErrors,
    Section,
    SetOnce,
    as_mapping,
    build,
    join,
)
from sav_offboard.errors import ConfigError
from sav_offboard.frames import GRAVITY_M_S2, FloatArray

HOVER_THRUST_NORM_DEFAULT = 0.31
"""Hover thrust belief of the authors' vehicle (normalised, 0..1). The FCU's own
MPC_THR_HOVER may differ (PX4's default is 0.5); the configuration decides."""

NMPC_BACKENDS = ("acados", "casadi")


def _check_hover(c: Checks, hover_thrust_norm: float) -> None:
    c.that(0.05 <= hover_thrust_norm <= 0.95, "hover_thrust_norm", "must be in [0.05, 0.95]")


def _check_dt(c: Checks, dt_s: float) -> None:
    c.that(0 < dt_s < 1, "dt_s", "must be in (0, 1) s")


def _check_thrust_acc(c: Checks, min_m_s2: float, max_m_s2: float) -> None:
    c.non_negative("thrust_acc_min_m_s2")
    c.that(math.isfinite(max_m_s2) and max_m_s2 > max(min_m_s2, GRAVITY_M_S2),
           "thrust_acc_max_m_s2", "must exceed thrust_acc_min_m_s2 and g")


def _check_drag(c: Checks, name: str, drag: tuple[float, ...]) -> None:
    c.that(len(drag) == 3 and all(math.isfinite(k) and k >= 0 for k in drag), name,
           "must be 3 numbers >= 0 (FRD x, y, z)")


def _check_tilt(c: Checks, tilt_max_deg: float) -> None:
    c.that(0 < tilt_max_deg < 90, "tilt_max_deg", "must be in (0, 90) deg")


@dataclass(frozen=True)
class VehicleConfig(Section):
    """What the controllers and the observer believe about the vehicle."""

    SECTION: ClassVar[str] = "vehicle"

    mass_kg: float = 1.002
    """Take-off mass with the gripper, kg (the models are mass-normalised: it only turns
    ``drag_frd_n_s_m`` into an acceleration)."""
    drag_frd_n_s_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Identified linear airframe drag per body FRD axis, N/(m/s): the force -K v_frd on
    the body-frame velocity. Zeros: none (the paper's model). Otherwise the NMPC predicts
    with it and the observer estimates the disturbance beyond it, both with
    ``drag_frd_n_s_m / mass_kg`` (1/s)."""
    hover_thrust_norm: float = HOVER_THRUST_NORM_DEFAULT
    """Normalised thrust (0..1) that holds the unloaded vehicle at hover."""
    hover_thrust_source: str = "config"
    """"config": use ``hover_thrust_norm``; "fcu": read the FCU's hover-thrust parameter
    (MPC_THR_HOVER / MOT_THST_HOVER) at start-up and fall back to ``hover_thrust_norm``."""

    def check(self, c: Checks) -> None:
        c.positive("mass_kg")
        _check_drag(c, "drag_frd_n_s_m", self.drag_frd_n_s_m)
        _check_hover(c, self.hover_thrust_norm)
        c.that(self.hover_thrust_source in ("config", "fcu"), "hover_thrust_source",
               'must be "config" or "fcu"')

    @property
    def drag_1_s(self) -> tuple[float, float, float]:
        """Mass-normalised linear drag per FRD axis, 1/s: drag_frd_n_s_m / mass_kg."""
        kx, ky, kz = self.drag_frd_n_s_m
        m = self.mass_kg
        return (kx / m, ky / m, kz / m)


@dataclass(frozen=True)
class ObserverConfig(Section):
    """EKF disturbance observer (paper, section III-B).

    Covariances follow the paper's formulas with ``dt = dt_s``:
    Q = diag(dt^qp/qp (x3), dt^qv/qv (x3), dt^qd_i (x3)) per step of ``dt_s``;
    R = diag(dt^rp (x3), dt^rv (x3), dt^ra/ra (x3)). For a step of another length the
    process noise is scaled by ``step / dt_s`` (random-walk scaling); R is per sample.
    """

    SECTION: ClassVar[str] = "observer"

    dt_s: float = 0.01
    """Nominal sample time, s (the paper's 100 Hz); also the ``dt`` of the Q/R formulas."""
    q_p_exp: float = 2.0
    """Exponent qp of the position process noise dt^qp/qp (m^2 per step)."""
    q_v_exp: float = 2.0
    """Exponent qv of the velocity process noise dt^qv/qv ((m/s)^2 per step)."""
    q_d_exp: tuple[float, float, float] = (4.2, 4.2, 3.5)
    """Exponents qd (x, y, z body) of the disturbance random walk dt^qd ((m/s^2)^2 per step)."""
    r_p_exp: float = 4.0
    """Exponent rp of the mocap position noise dt^rp, m^2."""
    r_v_exp: float = 4.0
    """Exponent rv of the FCU velocity noise dt^rv, (m/s)^2."""
    r_a_exp: float = 2.0
    """Exponent ra of the IMU specific-force noise dt^ra/ra, (m/s^2)^2."""
    p0_var_m2: float = 1e-2
    """Initial position variance after ``reset``, m^2."""
    v0_var_m2_s2: float = 1e-2
    """Initial velocity variance after ``reset``, (m/s)^2."""
    d0_var_m2_s4: float = 1.0
    """Initial disturbance variance after ``reset``, (m/s^2)^2."""
    hover_thrust_norm: float = HOVER_THRUST_NORM_DEFAULT
    """Normalised hover thrust used for t_m = thrust_norm / hover_thrust_norm * g."""
    d_limit_m_s2: float | None = None
    """Clamp of each axis of the world-frame output d_ned, m/s^2; None: the vehicle's
    thrust margin, g / hover_thrust_norm - g (what full thrust can cancel beyond its
    weight; the authors' 4.0 capped a 1 kg vehicle's payload at about 400 g)."""
    p_limit_m: float = 1000.0
    """A position component beyond this magnitude is rejected, m."""
    v_limit_m_s: float = 50.0
    """A velocity component beyond this magnitude is rejected, m/s."""
    a_limit_m_s2: float = 160.0
    """A specific-force component beyond this magnitude is rejected, m/s^2 (16 g IMU range)."""
    q_norm_tol: float = 0.05
    """An attitude quaternion whose norm differs from 1 by more than this is rejected."""
    max_dt_s: float = 0.1
    """Longer prediction steps are cut to this, s (a stalled loop must not blow up P)."""
    drag_frd_1_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Linear drag per FRD axis over the mass, 1/s: ``vehicle.drag_frd_n_s_m /
    vehicle.mass_kg``, copied from the vehicle section (set there). Zeros: none."""

    @property
    def d_limit_used_m_s2(self) -> float:
        """The clamp in use, m/s^2: d_limit_m_s2, or the thrust margin when it is None."""
        if self.d_limit_m_s2 is not None:
            return self.d_limit_m_s2
        return GRAVITY_M_S2 / self.hover_thrust_norm - GRAVITY_M_S2

    def check(self, c: Checks) -> None:
        _check_dt(c, self.dt_s)
        _check_drag(c, "drag_frd_1_s", self.drag_frd_1_s)
        for name in ("q_p_exp", "q_v_exp", "r_p_exp", "r_v_exp", "r_a_exp"):
            c.that(0 < getattr(self, name) <= 12, name, "must be in (0, 12]")
        c.that(all(0 < v <= 12 for v in self.q_d_exp), "q_d_exp", "each must be in (0, 12]")
        c.positive("p0_var_m2", "v0_var_m2_s2", "d0_var_m2_s4")
        _check_hover(c, self.hover_thrust_norm)
        c.positive("p_limit_m", "v_limit_m_s", "a_limit_m_s2")
        c.that(self.d_limit_m_s2 is None or (math.isfinite(self.d_limit_m_s2)
                                            and self.d_limit_m_s2 > 0),
               "d_limit_m_s2", "must be > 0, or null for the thrust margin")
        c.that(0 < self.q_norm_tol < 0.5, "q_norm_tol", "must be in (0, 0.5)")
        c.that(math.isfinite(self.max_dt_s) and self.max_dt_s >= self.dt_s, "max_dt_s",
               "must be >= dt_s")

    @property
    def q_diag(self) -> FloatArray:
        """Process noise per nominal step, (9,): P (m^2), V ((m/s)^2), d_B ((m/s^2)^2)."""
        dt = self.dt_s
        qp = dt**self.q_p_exp / self.q_p_exp
        qv = dt**self.q_v_exp / self.q_v_exp
        return np.array([qp] * 3 + [qv] * 3 + [dt**e for e in self.q_d_exp])

    @property
    def r_diag(self) -> FloatArray:
        """Measurement noise, (9,): P (m^2), V ((m/s)^2), IMU specific force ((m/s^2)^2)."""
        dt = self.dt_s
        ra = dt**self.r_a_exp / self.r_a_exp
        return np.array([dt**self.r_p_exp] * 3 + [dt**self.r_v_exp] * 3 + [ra] * 3)

    @property
    def hover_acc_m_s2(self) -> float:
        """Mass-normalised thrust per unit of normalised thrust, m/s^2 (g / hover)."""
        return GRAVITY_M_S2 / self.hover_thrust_norm


@dataclass(frozen=True)
class PidConfig(Section):
    """Cascaded PID baseline, after PX4's multicopter position controller (its defaults).

    Position P -> velocity setpoint (limited) -> velocity PID -> acceleration setpoint ->
    tilt (limited) and collective thrust.
    """

    SECTION: ClassVar[str] = "pid"

    pos_p_xy: float = 0.95
    """Horizontal position gain, 1/s (PX4 MPC_XY_P)."""
    pos_p_z: float = 1.0
    """Vertical position gain, 1/s (PX4 MPC_Z_P)."""
    vel_p_xy: float = 1.8
    """Horizontal velocity P gain, 1/s (PX4 MPC_XY_VEL_P_ACC)."""
    vel_i_xy: float = 0.4
    """Horizontal velocity I gain, 1/s^2 (PX4 MPC_XY_VEL_I_ACC)."""
    vel_d_xy: float = 0.2
    """Horizontal velocity D gain, dimensionless (PX4 MPC_XY_VEL_D_ACC)."""
    vel_p_z: float = 4.0
    """Vertical velocity P gain, 1/s (PX4 MPC_Z_VEL_P_ACC)."""
    vel_i_z: float = 2.0
    """Vertical velocity I gain, 1/s^2 (PX4 MPC_Z_VEL_I_ACC)."""
    vel_d_z: float = 0.0
    """Vertical velocity D gain, dimensionless (PX4 MPC_Z_VEL_D_ACC)."""
    vel_max_xy_m_s: float = 5.0
    """Limit of the horizontal velocity setpoint, m/s (indoor arena)."""
    vel_max_up_m_s: float = 3.0
    """Limit of the climb-rate setpoint, m/s (PX4 MPC_Z_VEL_MAX_UP)."""
    vel_max_down_m_s: float = 1.5
    """Limit of the descent-rate setpoint, m/s (PX4 MPC_Z_VEL_MAX_DN)."""
    int_limit_m_s2: float = 4.0
    """Clamp of each axis of the velocity integrator, m/s^2."""
    d_filter_hz: float = 5.0
    """Cut-off of the first-order low-pass on the velocity derivative, Hz."""
    tilt_max_deg: float = 45.0
    """Tilt limit of the commanded attitude, deg (PX4 MPC_TILTMAX_AIR; paper's +-45)."""
    thrust_acc_min_m_s2: float = 1.0
    """Lowest commanded mass-normalised thrust, m/s^2 (keeps attitude authority)."""
    thrust_acc_max_m_s2: float = 20.0
    """Highest commanded mass-normalised thrust, m/s^2."""
    hover_thrust_norm: float = HOVER_THRUST_NORM_DEFAULT
    """Normalised hover thrust for the thrust mapping (0..1)."""
    use_disturbance_ff: bool = False
    """Subtract the observer's d_ned as feed-forward (off: the paper's PID has no observer)."""
    dt_s: float = 0.01
    """Nominal control period, s (used on the first call and after gaps)."""

    def check(self, c: Checks) -> None:
        c.non_negative("pos_p_xy", "pos_p_z", "vel_p_xy", "vel_i_xy", "vel_d_xy",
                       "vel_p_z", "vel_i_z", "vel_d_z", "int_limit_m_s2")
        c.positive("vel_max_xy_m_s", "vel_max_up_m_s", "vel_max_down_m_s", "d_filter_hz")
        _check_tilt(c, self.tilt_max_deg)
        _check_thrust_acc(c, self.thrust_acc_min_m_s2, self.thrust_acc_max_m_s2)
        _check_hover(c, self.hover_thrust_norm)
        _check_dt(c, self.dt_s)

    @property
    def tilt_max_rad(self) -> float:
        """Tilt limit, rad."""
        return math.radians(self.tilt_max_deg)


@dataclass(frozen=True)
class NmpcConfig(Section):
    """NMPC of paper Eq. 12 (states P, V, roll, pitch; inputs thrust acc, roll/pitch cmd).

    Weights default to the authors' flight code ("aggressive" set). State order of
    ``q_diag``/``q_terminal_diag``: x, y, z (m), u, v, w (m/s), roll, pitch (rad), NED.
    Input order of ``r_diag``: thrust acceleration (m/s^2, reference g), roll cmd, pitch cmd
    (rad, reference 0).
    """

    SECTION: ClassVar[str] = "nmpc"

    horizon_steps: int = 20
    """Number of shooting intervals N."""
    horizon_s: float = 1.0
    """Length of the prediction horizon, s (stage length horizon_s / N)."""
    q_diag: tuple[float, ...] = (80.0, 80.0, 150.0, 80.0, 80.0, 120.0, 10.0, 10.0)
    """Stage weights on the 8 states (see class docstring), 1/unit^2."""
    q_terminal_diag: tuple[float, ...] = (80.0, 80.0, 150.0, 80.0, 80.0, 120.0, 10.0, 10.0)
    """Terminal weights on the 8 states, 1/unit^2."""
    r_diag: tuple[float, ...] = (20.0, 1000.0, 1000.0)
    """Stage weights on the 3 inputs (see class docstring), 1/unit^2."""
    tilt_max_deg: float = 45.0
    """Box limit on roll and pitch commands (and states), deg (paper: +-45)."""
    thrust_acc_min_m_s2: float = 0.0
    """Lower limit on the mass-normalised thrust, m/s^2."""
    thrust_acc_max_m_s2: float = 20.0
    """Upper limit on the mass-normalised thrust, m/s^2."""
    tau_phi_s: float = 0.152
    """Identified roll time constant of the inner loop, s."""
    tau_theta_s: float = 0.141
    """Identified pitch time constant of the inner loop, s."""
    hover_thrust_norm: float = HOVER_THRUST_NORM_DEFAULT
    """Normalised hover thrust for the thrust mapping (0..1)."""
    backend: str = "acados"
    """Solver backend: "acados" (SQP-RTI, HPIPM) or "casadi"."""
    dt_s: float = 0.01
    """Control period, s (the NMPC is solved at 100 Hz)."""
    drag_frd_1_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Linear drag per FRD axis over the mass, 1/s, in the prediction model:
    ``vehicle.drag_frd_n_s_m / vehicle.mass_kg``, copied from the vehicle section (set
    there). Zeros: none (the paper's model)."""

    def check(self, c: Checks) -> None:
        c.that(1 <= self.horizon_steps <= 200, "horizon_steps", "must be in [1, 200]")
        _check_drag(c, "drag_frd_1_s", self.drag_frd_1_s)
        c.positive("horizon_s")
        for name, n in (("q_diag", 8), ("q_terminal_diag", 8), ("r_diag", 3)):
            weights = getattr(self, name)
            if len(weights) != n:
                c.fail(name, f"expected {n} numbers, got {len(weights)}")
            elif not all(math.isfinite(w) and w >= 0 for w in weights):
                c.fail(name, "each must be >= 0")
            elif name == "r_diag" and not all(w > 0 for w in weights):
                c.fail(name, "each must be > 0")
        _check_tilt(c, self.tilt_max_deg)
        _check_thrust_acc(c, self.thrust_acc_min_m_s2, self.thrust_acc_max_m_s2)
        c.positive("tau_phi_s", "tau_theta_s")
        _check_hover(c, self.hover_thrust_norm)
        c.that(self.backend in NMPC_BACKENDS, "backend",
               f"must be one of {', '.join(NMPC_BACKENDS)}")
        _check_dt(c, self.dt_s)

    @property
    def stage_dt_s(self) -> float:
        """Length of one shooting interval, s."""
        return self.horizon_s / self.horizon_steps

    @property
    def tilt_max_rad(self) -> float:
        """Tilt limit, rad."""
        return math.radians(self.tilt_max_deg)


_HOVER_SECTIONS = ("observer", "pid", "nmpc")
_DRAG_SECTIONS = ("observer", "nmpc")
CORE_SECTIONS = ("vehicle", "observer", "pid", "nmpc", "reference")


@dataclass(frozen=True)
class CoreConfig(Section):
    """All sections; the hover thrust is the vehicle's, copied into the sections."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    """The vehicle: mass and the hover thrust (normalised) every other section uses."""
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    """The disturbance observer."""
    pid: PidConfig = field(default_factory=PidConfig)
    """The PID baseline."""
    nmpc: NmpcConfig = field(default_factory=NmpcConfig)
    """The NMPC."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """The reference trajectories."""

    def check(self, c: Checks) -> None:
        hover = self.vehicle.hover_thrust_norm
        for name in _HOVER_SECTIONS:
            c.that(getattr(self, name).hover_thrust_norm == hover, f"{name}.hover_thrust_norm",
                   f"differs from vehicle.hover_thrust_norm ({hover}): "
                   + SetOnce(hover, "vehicle.hover_thrust_norm").reason)
        drag = self.vehicle.drag_1_s
        for name in _DRAG_SECTIONS:
            c.that(tuple(getattr(self, name).drag_frd_1_s) == drag, f"{name}.drag_frd_1_s",
                   f"differs from vehicle.drag_frd_n_s_m / vehicle.mass_kg ({drag}): "
                   + SetOnce(drag, "vehicle.drag_frd_n_s_m").reason)

    def with_hover_thrust(self, hover_thrust_norm: float) -> CoreConfig:
        """The same configuration with another hover thrust (normalised), in every section
        that uses it (e.g. the value read from the FCU's parameter at start-up)."""
        changes: dict[str, Any] = {
            name: replace(getattr(self, name), hover_thrust_norm=hover_thrust_norm)
            for name in ("vehicle", *_HOVER_SECTIONS)
        }
        return replace(self, **changes)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, where: str = "") -> Self:
        """Build from ``{vehicle:, observer:, pid:, nmpc:, reference:}`` (all optional);
        the hover thrust is ``vehicle.hover_thrust_norm``. Raise ConfigErrors naming every
        bad key (e.g. ``config.yaml.nmpc.backend: must be one of acados, casadi``)."""
        errors: list[ConfigError] = []
        data = as_mapping(d, where, errors)
        for key in data:
            if key not in CORE_SECTIONS:
                errors.append(ConfigError(
                    str(key), f"unknown section (known: {', '.join(CORE_SECTIONS)})", where))
        core = build_core(data, where, errors)
        if errors:
            raise ConfigErrors(errors)
        return cls(**{name: getattr(core, name) for name in CORE_SECTIONS})


def build_core(
    raw: Mapping[str, Any],
    where: str,
    errors: list[ConfigError],
    *,
    hover: SetOnce | None = None,
    hover_source: str = "config",
    dt_s: SetOnce | None = None,
    reference: ReferenceConfig | None = None,
) -> CoreConfig:
    """The core from the sections in ``raw`` (``vehicle``, ``observer``, ``pid``, ``nmpc``,
    ``reference``: plain data, each optional), found at key path ``where``; every mistake
    is appended to ``errors`` (``sav_offboard.config.validate.build``).

    The hover thrust, normalised, is ``hover`` when the file sets it elsewhere (then the
    vehicle's too, with ``hover_source``: "config" or "fcu"), else the vehicle section's;
    it is copied into the observer, PID and NMPC sections, where setting it is an error.
    ``dt_s`` (s), when given, is copied into them the same way; ``reference``, when given,
    is used as it is.
    """
    vehicle_copied = {} if hover is None else {
        "hover_thrust_norm": hover,
        "hover_thrust_source": SetOnce(hover_source, hover.set_at),
    }
    vehicle = build(VehicleConfig, raw.get("vehicle"), join(where, "vehicle"), errors,
                    copied=vehicle_copied)
    shared = {"hover_thrust_norm": hover or SetOnce(vehicle.hover_thrust_norm,
                                                    "vehicle.hover_thrust_norm")}
    if dt_s is not None:
        shared["dt_s"] = dt_s
    sections: dict[str, Any] = {"vehicle": vehicle}
    drag = {"drag_frd_1_s": SetOnce(vehicle.drag_1_s, "vehicle.drag_frd_n_s_m")}
    for name, cls in (("observer", ObserverConfig), ("pid", PidConfig), ("nmpc", NmpcConfig)):
        copied = shared | drag if name in _DRAG_SECTIONS else shared
        sections[name] = build(cls, raw.get(name), join(where, name), errors, copied=copied)
    sections["reference"] = (
        reference if reference is not None
        else build(ReferenceConfig, raw.get("reference"), join(where, "reference"), errors)
    )
    return CoreConfig(**sections)


class ControllerKind(enum.Enum):
    """Which controller flies."""

    DOMPC = "dompc"
    """The NMPC with the disturbance observer's d_ned (the paper's method)."""
    NMPC = "nmpc"
    """The NMPC alone (observer running and logged, its output not applied)."""
    PID = "pid"
    """The cascaded PID baseline."""


@dataclass(frozen=True)
class ControlConfig(Section):
    """The control loop. ``core`` holds the vehicle, observer, NMPC, PID and reference
    sections with the hover thrust and the period filled in."""

    controller: ControllerKind = ControllerKind.DOMPC
    """dompc | nmpc | pid."""
    rate_hz: float = 100.0
    """Control (and observer) rate, Hz; sets the ``dt_s`` of observer, NMPC and PID."""
    idle_thrust_norm: float = 0.05
    """Thrust of the level idle command on the ground, normalised (low enough for the
    FCU's land detector)."""
    cpu: int | None = None
    """The CPU the control loop is pinned to in real time (null: any); one kept free of
    other work (isolcpus, systemd CPUAffinity for the rest) is best."""
    fifo_priority: int = 50
    """SCHED_FIFO priority of the control loop in real time, 1..99 (0: the normal class).
    Without the privilege (CAP_SYS_NICE) the loop runs at normal priority, with a warning."""
    solver_fault_from_s: float | None = None
    """A fault-injection hook for the fault campaign (null, the default: off): from this
    loop time on (s; in lock-step the FCU's, sim time) for ``solver_fault_for_s`` every
    controller call is taken as failed (SOLVER_FAILED, the safe level command), as if the
    solver had failed. No real way makes the solver fail at a chosen time in flight."""
    solver_fault_for_s: float = 1.0
    """How long the injected solver failure lasts, s."""
    core: CoreConfig = field(default_factory=CoreConfig)
    """What the controller runs on (``control.vehicle``, ``.observer``, ``.nmpc``,
    ``.pid`` in the file, and ``mission.reference``)."""

    def check(self, c: Checks) -> None:
        c.that(10.0 <= self.rate_hz <= 500.0, "rate_hz", "must be in [10, 500] Hz")
        c.that(0.0 <= self.idle_thrust_norm <= 0.2, "idle_thrust_norm", "must be in [0, 0.2]")
        if self.cpu is not None:  # whether the machine has it is known where it runs
            c.that(self.cpu >= 0, "cpu", "must be a CPU number, >= 0 (null: any)")
        c.that(0 <= self.fifo_priority <= 99, "fifo_priority", "must be in [0, 99] (0: off)")
        if self.solver_fault_from_s is not None:
            c.that(self.solver_fault_from_s >= 0, "solver_fault_from_s", "must be >= 0 s")
        c.that(self.solver_fault_for_s > 0, "solver_fault_for_s", "must be > 0 s")

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.rate_hz
