"""The NMPC prediction model and cost (paper Eq. 12), shared by both NMPC backends.

State x = [p_ned (3, m), v_ned (3, m/s), roll (rad), pitch (rad)] (8).
Input u = [roll_cmd (rad), pitch_cmd (rad), thrust_acc (mass-normalised thrust, m/s^2)] (3).
Stage parameter p = [yaw (rad), d_ned (3, m/s^2)] (4): yaw is held by the inner loop and
d_ned is the disturbance acceleration from the observer, refreshed every step.

    dp = v
    dv = R(roll, pitch, yaw) (0, 0, -thrust_acc) + (0, 0, g) + d_ned      (NED world, FRD body)
         [- R K R^T v, with linear drag]
    droll  = (roll_cmd - roll) / tau_roll
    dpitch = (pitch_cmd - pitch) / tau_pitch

The bracketed term is an option, off by default (the paper's model exactly): linear
airframe drag, K = diag(drag_frd_1_s) the mass-normalised drag per FRD axis (1/s), on the
velocity (still air). With it d_ned is the disturbance beyond drag, held over the horizon,
while the drag turns with the predicted velocity (a draggy airframe on a circle).

Cost: least squares on y = [p, v, roll, pitch, u] (11) minus y_ref over the stages,
weighted by W and by the step length (as acados scales the stage cost), plus a terminal
term on the state (8) with W_e. The reference for roll, pitch and thrust is the feed-forward
that makes the reference acceleration an equilibrium of the model, so perfect tracking has
zero cost and a weight on the inputs does not pull the vehicle off the trajectory.

The same model is available as numpy functions for plants in tests and benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from sav_offboard.frames import GRAVITY_M_S2, FloatArray

NX = 8
NU = 3
NP = 4
NY = NX + NU
NY_E = NX

IDX_ROLL, IDX_PITCH = 6, 7
IDX_THRUST = 2
_DRAG_FF_ITERATIONS = 6
"""Most solves of the feed-forward with drag unequal per axis: from level, the attitude's
effect on the body-frame drag converges to about 1e-5 m/s^2 at 2.5 m/s and 40 degrees."""
_DRAG_FF_CONVERGED_RAD = 1e-6
"""The attitude changed less than this between two solves: converged."""


@dataclass(frozen=True)
class ModelParams:
    """Constants of the prediction model.

    tau_roll_s, tau_pitch_s: first-order time constants of the inner attitude loop, s.
    gravity_m_s2: gravity, m/s^2 (positive; +z in NED).
    drag_frd_1_s: linear drag per FRD axis over the mass, 1/s (N/(m/s) per kg); zeros
    (the default) leave the term out of the model altogether.
    """

    tau_roll_s: float = 0.152
    tau_pitch_s: float = 0.141
    gravity_m_s2: float = GRAVITY_M_S2
    drag_frd_1_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def has_drag(self) -> bool:
        """Whether the model has the drag term."""
        return any(k != 0.0 for k in self.drag_frd_1_s)


@dataclass(frozen=True)
class CostWeights:
    """Diagonal least-squares weights, in the units of the outputs they weigh.

    stage (11,): [p_ned (1/m^2) x3, v_ned (s^2/m^2) x3, roll, pitch (1/rad^2),
    roll_cmd, pitch_cmd (1/rad^2), thrust_acc (s^4/m^2)].
    terminal (8,): the state weights at the end of the horizon (not scaled by step length).
    """

    stage: FloatArray
    terminal: FloatArray

    @property
    def W(self) -> FloatArray:
        """Stage weight matrix (11, 11)."""
        return np.diag(self.stage)

    @property
    def W_e(self) -> FloatArray:
        """Terminal weight matrix (8, 8)."""
        return np.diag(self.terminal)

    @classmethod
    def from_diagonals(cls, q_diag: Any, q_terminal_diag: Any, r_diag: Any) -> CostWeights:
        """Weights from the config's diagonals.

        q_diag, q_terminal_diag (8,): state weights in state order. r_diag (3,) in the
        config's order (thrust_acc, roll_cmd, pitch_cmd), reordered to the input order here.
        """
        q = np.asarray(q_diag, dtype=np.float64)
        r = np.asarray(r_diag, dtype=np.float64)
        stage = np.concatenate([q, [r[1], r[2], r[0]]])
        return cls(stage=stage, terminal=np.asarray(q_terminal_diag, dtype=np.float64))


@dataclass(frozen=True)
class SymbolicModel:
    """CasADi symbols and the explicit ODE of the prediction model."""

    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    f_expl: ca.SX

    def ode(self) -> ca.Function:
        """The ODE as a CasADi function ``f(x, u, p) -> dx``."""
        return ca.Function("sav_ode", [self.x, self.u, self.p], [self.f_expl])


def thrust_axis_ned(roll: Any, pitch: Any, yaw: Any, lib: Any = ca) -> Any:
    """Body z axis (FRD down axis) in NED of ZYX Euler angles; ``lib`` is casadi or numpy.

    Thrust acts along minus this axis. Works element-wise on arrays with ``lib=np``.
    """
    cr, sr = lib.cos(roll), lib.sin(roll)
    cp, sp = lib.cos(pitch), lib.sin(pitch)
    cy, sy = lib.cos(yaw), lib.sin(yaw)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)


def rotation_ned_frd(roll: Any, pitch: Any, yaw: Any, lib: Any = ca) -> tuple[Any, ...]:
    """R (FRD into NED) of ZYX Euler angles as 9 entries, row-major; ``lib`` is casadi
    or numpy (element-wise on arrays). Its last column is :func:`thrust_axis_ned`."""
    cr, sr = lib.cos(roll), lib.sin(roll)
    cp, sp = lib.cos(pitch), lib.sin(pitch)
    cy, sy = lib.cos(yaw), lib.sin(yaw)
    return (
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    )  # fmt: skip


def drag_acc_ned(
    v_ned: Any, roll: Any, pitch: Any, yaw: Any, drag_frd_1_s: Any, lib: Any = ca
) -> tuple[Any, Any, Any]:
    """Linear drag acceleration -R K R^T v (3 entries, NED, m/s^2) for the velocity
    v_ned (3 entries, m/s) at that attitude (rad) with K = diag(drag_frd_1_s) (1/s);
    ``lib`` is casadi or numpy (element-wise on arrays)."""
    r = rotation_ned_frd(roll, pitch, yaw, lib)
    vx, vy, vz = v_ned[0], v_ned[1], v_ned[2]
    kx, ky, kz = drag_frd_1_s
    fx = -kx * (r[0] * vx + r[3] * vy + r[6] * vz)
    fy = -ky * (r[1] * vx + r[4] * vy + r[7] * vz)
    fz = -kz * (r[2] * vx + r[5] * vy + r[8] * vz)
    return (
        r[0] * fx + r[1] * fy + r[2] * fz,
        r[3] * fx + r[4] * fy + r[5] * fz,
        r[6] * fx + r[7] * fy + r[8] * fz,
    )


def continuous_dynamics(x: Any, u: Any, p: Any, params: ModelParams) -> ca.SX:
    """dx/dt (8,) of the prediction model for CasADi x (8,), u (3,), p (4,)."""
    zx, zy, zz = thrust_axis_ned(x[IDX_ROLL], x[IDX_PITCH], p[0])
    thrust = u[IDX_THRUST]
    g = params.gravity_m_s2
    ax, ay, az = -thrust * zx + p[1], -thrust * zy + p[2], -thrust * zz + g + p[3]
    if params.has_drag:
        dx, dy, dz = drag_acc_ned(x[3:6], x[IDX_ROLL], x[IDX_PITCH], p[0], params.drag_frd_1_s)
        ax, ay, az = ax + dx, ay + dy, az + dz
    return ca.vertcat(
        x[3],
        x[4],
        x[5],
        ax,
        ay,
        az,
        (u[0] - x[IDX_ROLL]) / params.tau_roll_s,
        (u[1] - x[IDX_PITCH]) / params.tau_pitch_s,
    )


def symbolic_model(params: ModelParams) -> SymbolicModel:
    """The prediction model as CasADi SX symbols (x, u, p, xdot) and its explicit ODE."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", NP)
    xdot = ca.SX.sym("xdot", NX)
    return SymbolicModel(x=x, u=u, p=p, xdot=xdot, f_expl=continuous_dynamics(x, u, p, params))


def rk4_symbolic(ode: ca.Function, x: Any, u: Any, p: Any, dt_s: float) -> Any:
    """One explicit RK4 step of ``ode`` over ``dt_s`` (the integrator of both backends)."""
    k1 = ode(x, u, p)
    k2 = ode(x + dt_s / 2 * k1, u, p)
    k3 = ode(x + dt_s / 2 * k2, u, p)
    k4 = ode(x + dt_s * k3, u, p)
    return x + dt_s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def dynamics_np(x: FloatArray, u: FloatArray, p: FloatArray, params: ModelParams) -> FloatArray:
    """Numpy twin of :func:`continuous_dynamics`: dx/dt (8,) for x (8,), u (3,), p (4,)."""
    zx, zy, zz = thrust_axis_ned(x[IDX_ROLL], x[IDX_PITCH], p[0], lib=np)
    thrust = u[IDX_THRUST]
    drag = (
        drag_acc_ned(x[3:6], x[IDX_ROLL], x[IDX_PITCH], p[0], params.drag_frd_1_s, lib=np)
        if params.has_drag
        else (0.0, 0.0, 0.0)
    )
    return np.array(
        [
            x[3],
            x[4],
            x[5],
            -thrust * zx + p[1] + drag[0],
            -thrust * zy + p[2] + drag[1],
            -thrust * zz + params.gravity_m_s2 + p[3] + drag[2],
            (u[0] - x[IDX_ROLL]) / params.tau_roll_s,
            (u[1] - x[IDX_PITCH]) / params.tau_pitch_s,
        ]
    )


def rk4_np(
    x: FloatArray, u: FloatArray, p: FloatArray, dt_s: float, params: ModelParams
) -> FloatArray:
    """One RK4 step (8,) of the numpy model over ``dt_s`` seconds, inputs held."""
    k1 = dynamics_np(x, u, p, params)
    k2 = dynamics_np(x + dt_s / 2 * k1, u, p, params)
    k3 = dynamics_np(x + dt_s / 2 * k2, u, p, params)
    k4 = dynamics_np(x + dt_s * k3, u, p, params)
    return x + dt_s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def feedforward(
    a_ned: FloatArray,
    yaw_rad: FloatArray,
    d_ned: Any,
    tilt_max_rad: float,
    thrust_min_m_s2: float,
    thrust_max_m_s2: float,
    g_m_s2: float = GRAVITY_M_S2,
    v_ned: FloatArray | None = None,
    drag_frd_1_s: tuple[float, float, float] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Roll, pitch (rad) and thrust (m/s^2) that give acceleration ``a_ned`` (n, 3).

    Solves ``-T z_b + g e_z + d = a`` for T and the thrust axis z_b at each yaw (n,),
    with the disturbance d_ned (3,) m/s^2; results clipped to the input limits. Returns
    three arrays of shape (n,). With ``drag_frd_1_s`` (1/s, per FRD axis) and the
    velocity ``v_ned`` (n, 3) m/s, d also holds the model's drag at that velocity; it
    depends on the attitude solved for, so the solve is repeated from the level one.
    """
    if drag_frd_1_s is not None and v_ned is not None:
        level = np.zeros(len(a_ned))
        roll, pitch = level, level
        # drag equal on every axis does not depend on the attitude: one solve is exact
        for _ in range(1 if len(set(drag_frd_1_s)) == 1 else _DRAG_FF_ITERATIONS):
            drag = np.stack(drag_acc_ned(v_ned.T, roll, pitch, yaw_rad, drag_frd_1_s, np), 1)
            last_roll, last_pitch = roll, pitch
            roll, pitch, thrust = feedforward(a_ned - drag, yaw_rad, d_ned, tilt_max_rad,
                                              thrust_min_m_s2, thrust_max_m_s2, g_m_s2)
            change = max(float(np.abs(roll - last_roll).max()),
                         float(np.abs(pitch - last_pitch).max()))
            if change < _DRAG_FF_CONVERGED_RAD:
                break
        return roll, pitch, thrust
    fx = d_ned[0] - a_ned[:, 0]
    fy = d_ned[1] - a_ned[:, 1]
    fz = (d_ned[2] + g_m_s2) - a_ned[:, 2]
    thrust = np.sqrt(fx * fx + fy * fy + fz * fz)
    if float(thrust.min()) < 1e-6:
        # a free-fall reference has no thrust axis: keep those stages level
        level = thrust < 1e-6
        fx[level], fy[level], fz[level] = 0.0, 0.0, 1.0
        thrust_axis = np.where(level, 1.0, thrust)
    else:
        thrust_axis = thrust
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    # the thrust axis in the yaw-rotated frame is
    # (sin(pitch) cos(roll), -sin(roll), cos(pitch) cos(roll)) * T
    bx = cy * fx + sy * fy
    by = cy * fy - sy * fx
    roll = np.arcsin(np.clip(-by / thrust_axis, -1.0, 1.0))
    pitch = np.arctan2(bx, fz)
    np.clip(roll, -tilt_max_rad, tilt_max_rad, out=roll)
    np.clip(pitch, -tilt_max_rad, tilt_max_rad, out=pitch)
    np.clip(thrust, thrust_min_m_s2, thrust_max_m_s2, out=thrust)
    return roll, pitch, thrust


def stage_cost_symbolic(x: Any, u: Any, y_ref: Any, w_stage: FloatArray) -> Any:
    """0.5 * ||[x; u] - y_ref||^2_W for one stage (not yet scaled by the step length)."""
    r = ca.vertcat(x, u) - y_ref
    return 0.5 * ca.dot(r, ca.DM(w_stage) * r)


def terminal_cost_symbolic(x: Any, y_ref_e: Any, w_terminal: FloatArray) -> Any:
    """0.5 * ||x - y_ref_e||^2_W_e for the terminal stage."""
    r = x - y_ref_e
    return 0.5 * ca.dot(r, ca.DM(w_terminal) * r)


@dataclass(frozen=True)
class OcpSpec:
    """Everything that defines the optimal control problem both backends solve.

    horizon_steps: N shooting intervals of stage_dt_s seconds each.
    tilt_max_rad: box on roll/pitch commands, rad. thrust_min/max_m_s2: box on the
    mass-normalised thrust, m/s^2. rk4_steps: RK4 steps per shooting interval.
    """

    horizon_steps: int
    stage_dt_s: float
    model: ModelParams
    weights: CostWeights
    tilt_max_rad: float
    thrust_min_m_s2: float
    thrust_max_m_s2: float
    rk4_steps: int = 1

    @property
    def u_lower(self) -> FloatArray:
        """Lower input bounds (3,): roll_cmd, pitch_cmd (rad), thrust_acc (m/s^2)."""
        return np.array([-self.tilt_max_rad, -self.tilt_max_rad, self.thrust_min_m_s2])

    @property
    def u_upper(self) -> FloatArray:
        """Upper input bounds (3,): roll_cmd, pitch_cmd (rad), thrust_acc (m/s^2)."""
        return np.array([self.tilt_max_rad, self.tilt_max_rad, self.thrust_max_m_s2])

    def digest_fields(self) -> dict[str, Any]:
        """Plain data identifying the problem (for cache keys)."""
        return {
            "N": self.horizon_steps,
            "dt": repr(self.stage_dt_s),
            "tau": [repr(self.model.tau_roll_s), repr(self.model.tau_pitch_s)],
            "g": repr(self.model.gravity_m_s2),
            "W": [repr(float(w)) for w in self.weights.stage],
            "W_e": [repr(float(w)) for w in self.weights.terminal],
            "u_lo": [repr(float(v)) for v in self.u_lower],
            "u_hi": [repr(float(v)) for v in self.u_upper],
            "rk4_steps": self.rk4_steps,
        } | ({"drag": [repr(k) for k in self.model.drag_frd_1_s]} if self.model.has_drag else {})
