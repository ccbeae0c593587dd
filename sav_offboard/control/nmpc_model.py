"""The NMPC prediction model and cost (paper Eq. 12), shared by both NMPC backends.

State x = [p_ned (3, m), v_ned (3, m/s), roll (rad), pitch (rad)] (8).
Input u = [roll_cmd (rad), pitch_cmd (rad), thrust_acc (mass-normalised thrust, m/s^2)] (3).
Stage parameter p = [yaw (rad), d_ned (3, m/s^2)] (4): yaw is held by the inner loop and
d_ned is the disturbance acceleration from the observer, refreshed every step.

    dp = v
    dv = R(roll, pitch, yaw) (0, 0, -thrust_acc) + (0, 0, g) + d_ned      (NED world, FRD body)
    droll  = (roll_cmd - roll) / tau_roll
    dpitch = (pitch_cmd - pitch) / tau_pitch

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


@dataclass(frozen=True)
class ModelParams:
    """Constants of the prediction model.

    tau_roll_s, tau_pitch_s: first-order time constants of the inner attitude loop, s.
    gravity_m_s2: gravity, m/s^2 (positive; +z in NED).
    """

    tau_roll_s: float = 0.152
    tau_pitch_s: float = 0.141
    gravity_m_s2: float = GRAVITY_M_S2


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


def continuous_dynamics(x: Any, u: Any, p: Any, params: ModelParams) -> ca.SX:
    """dx/dt (8,) of the prediction model for CasADi x (8,), u (3,), p (4,)."""
    zx, zy, zz = thrust_axis_ned(x[IDX_ROLL], x[IDX_PITCH], p[0])
    thrust = u[IDX_THRUST]
    g = params.gravity_m_s2
    return ca.vertcat(
        x[3],
        x[4],
        x[5],
        -thrust * zx + p[1],
        -thrust * zy + p[2],
        -thrust * zz + g + p[3],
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
    return np.array(
        [
            x[3],
            x[4],
            x[5],
            -thrust * zx + p[1],
            -thrust * zy + p[2],
            -thrust * zz + params.gravity_m_s2 + p[3],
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
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Roll, pitch (rad) and thrust (m/s^2) that give acceleration ``a_ned`` (n, 3).

    Solves ``-T z_b + g e_z + d = a`` for T and the thrust axis z_b at each yaw (n,),
    with the disturbance d_ned (3,) m/s^2; results clipped to the input limits. Returns
    three arrays of shape (n,).
    """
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
        }
