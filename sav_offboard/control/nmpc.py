"""The NMPC (paper Eq. 12) behind one interface, on the acados or the CasADi backend.

``Nmpc(config, backend=None).solve(state, ref_horizon, d_ned, yaw_rad=None)`` returns an
``AttitudeThrustCommand``; ``command(state, reference, t_s, d_ned)`` (the ``Controller``
call) solves on the reference's horizon from t_s. Per call it:

1. checks the inputs (finite, right shapes, unit quaternion): otherwise BAD_INPUT;
2. builds x0 = [p, v, roll, pitch] from the state, the stage references y_ref (position,
   velocity and the roll/pitch/thrust feed-forward that realises the reference
   acceleration with the disturbance d_ned) and the stage parameters [yaw, d_ned];
3. runs one real-time iteration, warm-started by the previous solution moved forward by
   the control period (``config.dt_s``; a whole stage when it equals the stage length);
4. returns the first input, or, if the solver failed or produced non-finite or
   out-of-bounds values, the safe level command (roll = pitch = 0, current yaw, hover
   thrust) with SOLVER_FAILED / NON_FINITE and a detail string; the warm start is then
   reset so the next call starts afresh.

``ref_horizon`` is a ``reference.ReferenceHorizon`` (or any object with p_ned, v_ned, a_ned
(n, 3) and yaw_rad (n,)) sampled at the stage times: n >= N + 1 points, spaced
``stage_dt_s`` apart, the first at the current time. ``yaw_rad`` overrides the yaw of every
stage (the heading to hold); by default the reference's yaw is used.

With linear drag configured (``NmpcConfig.drag_frd_1_s``, from the vehicle section) the
model has the drag term and the feed-forward holds the drag at the reference velocity;
d_ned is then the disturbance beyond drag (the observer estimates it so, with the same
drag).

Defaults (``NmpcConfig``): N = 20 over 1.0 s, RK4 (one step per interval), tilt +-45 deg,
thrust [0, 20] m/s^2, the authors' weights. Input references are the feed-forward, so the
input weights penalise deviation from the trajectory's own attitude and thrust. With
d_ned = 0 and an unmodelled mass the steady state therefore sags (the paper's NMPC-only
case); with the observer's d_ned it does not. No state bounds on roll/pitch are imposed:
the input bounds already keep the first-order attitude model inside the tilt limit, and a
hard bound would make the problem infeasible whenever the measured tilt exceeds it.
"""

from __future__ import annotations

import math
import time
from typing import Any, Protocol

import numpy as np

from sav_offboard.config.control import NmpcConfig
from sav_offboard.control.nmpc_model import (
    NU,
    NX,
    CostWeights,
    ModelParams,
    OcpSpec,
    feedforward,
)
from sav_offboard.control.reference import Reference
from sav_offboard.control.saturation import prioritise_vertical, thrust_acc_max
from sav_offboard.control.types import (
    AttitudeThrustCommand,
    CommandStatus,
    VehicleState,
    thrust_norm_from_acc,
)
from sav_offboard.frames import GRAVITY_M_S2, FloatArray

BACKENDS = ("acados", "casadi")
BOUND_TOL = 1e-3
"""Largest violation of an input bound accepted (and clipped) from a solver, rad or m/s^2."""
QUAT_NORM_TOL = 0.1
"""A state quaternion whose norm is further from 1 than this is a bad input."""
INPUT_LIMITS = {"p_ned": 1e4, "v_ned": 100.0, "d_ned": 50.0}
"""Largest magnitude of any component accepted as input (m, m/s, m/s^2); beyond is BAD_INPUT."""


class NmpcBackend(Protocol):
    """What the front needs from a backend: buffers to fill, one step, a reset."""

    name: str
    spec: OcpSpec
    x0: FloatArray
    u_init: FloatArray
    y_ref: FloatArray
    params: FloatArray
    u0: FloatArray
    x_traj: FloatArray
    u_traj: FloatArray

    def step(self, shift_fraction: float) -> tuple[bool, str]: ...

    def reset(self) -> None: ...


def ocp_spec(config: NmpcConfig) -> OcpSpec:
    """The OCP both backends solve, from the NMPC config."""
    return OcpSpec(
        horizon_steps=config.horizon_steps,
        stage_dt_s=config.stage_dt_s,
        model=ModelParams(
            tau_roll_s=config.tau_phi_s,
            tau_pitch_s=config.tau_theta_s,
            gravity_m_s2=GRAVITY_M_S2,
            drag_frd_1_s=config.drag_frd_1_s,
        ),
        weights=CostWeights.from_diagonals(config.q_diag, config.q_terminal_diag, config.r_diag),
        tilt_max_rad=config.tilt_max_rad,
        thrust_min_m_s2=config.thrust_acc_min_m_s2,
        thrust_max_m_s2=config.thrust_acc_max_m_s2,
    )


def make_backend(spec: OcpSpec, backend: str, **options: Any) -> NmpcBackend:
    """Construct a backend by name ("acados" or "casadi"; options go to its constructor)."""
    if backend == "acados":
        from sav_offboard.control.nmpc_acados import AcadosRti

        return AcadosRti(spec, **options)
    if backend == "casadi":
        from sav_offboard.control.nmpc_casadi import CasadiRti

        return CasadiRti(spec, **options)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")


def _vector(a: Any, n: int) -> list[float] | None:
    """The n finite numbers of a (n,) array-like as floats, or None."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != (n,):
        return None
    values: list[float] = arr.tolist()
    return values if all(map(math.isfinite, values)) else None


class Nmpc:
    """The NMPC controller; see the module docstring. Not thread-safe (one per loop)."""

    def __init__(
        self,
        config: NmpcConfig | None = None,
        backend: str | NmpcBackend | None = None,
        **backend_options: Any,
    ) -> None:
        """config: the NMPC settings (defaults if None). backend: "acados", "casadi", None
        for ``config.backend``, or an already built backend of the same OCP (shared, and
        reset here). backend_options go to the backend's constructor (e.g. qp_solver)."""
        self.config = config if config is not None else NmpcConfig()
        self.spec = ocp_spec(self.config)
        if backend is None or isinstance(backend, str):
            name = backend if backend is not None else self.config.backend
            self._solver = make_backend(self.spec, name, **backend_options)
        else:
            if backend.spec.digest_fields() != self.spec.digest_fields():
                raise ValueError("the given backend was built for another OCP than config's")
            self._solver = backend
            self._solver.reset()
        self.backend_name = self._solver.name
        self._n = self.spec.horizon_steps
        self._g = GRAVITY_M_S2
        self._hover = self.config.hover_thrust_norm
        self._thrust_max_m_s2 = min(self.config.thrust_acc_max_m_s2,
                                    thrust_acc_max(self._hover, GRAVITY_M_S2))
        self._shift = min(1.0, self.config.dt_s / self.spec.stage_dt_s)
        self._lo = self.spec.u_lower
        self._hi = self.spec.u_upper
        self._d_zero = [0.0, 0.0, 0.0]
        self._drag = self.spec.model.drag_frd_1_s if self.spec.model.has_drag else None
        self.failures = 0
        """Number of calls that returned a safe command."""

    @property
    def horizon_steps(self) -> int:
        """N, the number of shooting intervals; a reference horizon needs N + 1 points."""
        return self._n

    @property
    def stage_dt_s(self) -> float:
        """Length of one shooting interval, s (the spacing of the reference horizon)."""
        return self.spec.stage_dt_s

    @property
    def backend(self) -> NmpcBackend:
        """The solver backend (its buffers hold the last problem and solution)."""
        return self._solver

    @property
    def predicted_states(self) -> FloatArray:
        """The last solution's states (N+1, 8): p_ned, v_ned, roll, pitch (a copy)."""
        return np.array(self._solver.x_traj)

    @property
    def predicted_inputs(self) -> FloatArray:
        """The last solution's inputs (N, 3): roll_cmd, pitch_cmd (rad), thrust (m/s^2)."""
        return np.array(self._solver.u_traj)

    def reset(self) -> None:
        """Drop the warm start (e.g. before a new flight phase)."""
        self._solver.reset()

    def command(
        self, state: VehicleState, reference: Reference, t_s: float, d_ned: FloatArray
    ) -> AttitudeThrustCommand:
        """``solve`` on the reference's N + 1 points from ``t_s`` (s), one stage apart;
        see ``Controller``."""
        horizon = reference.horizon(t_s, self._n + 1, self.spec.stage_dt_s)
        return self.solve(state, horizon, d_ned)

    def solve(
        self, state: VehicleState, ref_horizon: Any, d_ned: Any = None, yaw_rad: float | None = None
    ) -> AttitudeThrustCommand:
        """One control step: attitude and thrust command for the vehicle state.

        state: p_ned (3,) m, v_ned (3,) m/s, q_ned_frd (4,). ref_horizon: p_ned, v_ned,
        a_ned (>= N+1, 3) NED, yaw_rad (>= N+1,) rad at the stage times. d_ned (3,) m/s^2:
        disturbance acceleration (NED) from the observer, None for zero. yaw_rad: heading
        to hold (rad), default the reference's. Never raises on bad numbers.
        """
        t_start = time.perf_counter()
        problem = self.prepare(state, ref_horizon, d_ned, yaw_rad)
        if problem:
            return self._safe(
                state, yaw_rad, ref_horizon, CommandStatus.BAD_INPUT, problem, t_start, reset=False
            )
        solver = self._solver
        try:
            ok, detail = solver.step(self._shift)
        except RuntimeError as exc:  # CasADi raises on internal errors it cannot flag
            ok, detail = False, f"{solver.name} raised: {exc}"
        u0 = solver.u0
        roll_cmd, pitch_cmd, thrust = float(u0[0]), float(u0[1]), float(u0[2])
        if not ok:
            return self._safe(
                state, yaw_rad, ref_horizon, CommandStatus.SOLVER_FAILED, detail, t_start
            )
        if not (
            math.isfinite(roll_cmd)
            and math.isfinite(pitch_cmd)
            and math.isfinite(thrust)
            and math.isfinite(float(np.add.reduce(solver.x_traj[1])))
        ):
            return self._safe(
                state,
                yaw_rad,
                ref_horizon,
                CommandStatus.NON_FINITE,
                f"solver returned u0 = {u0.tolist()}",
                t_start,
            )
        lo, hi = self._lo, self._hi
        if (
            min(
                roll_cmd - lo[0],
                pitch_cmd - lo[1],
                thrust - lo[2],
                hi[0] - roll_cmd,
                hi[1] - pitch_cmd,
                hi[2] - thrust,
            )
            < -BOUND_TOL
        ):
            return self._safe(
                state,
                yaw_rad,
                ref_horizon,
                CommandStatus.SOLVER_FAILED,
                f"solver input {u0.tolist()} outside its bounds",
                t_start,
            )
        roll_cmd = min(max(roll_cmd, lo[0]), hi[0])
        pitch_cmd = min(max(pitch_cmd, lo[1]), hi[1])
        thrust = min(max(thrust, lo[2]), hi[2])
        # beyond full collective the vehicle keeps its height and the tilt gives way
        roll_cmd, pitch_cmd, thrust = prioritise_vertical(
            roll_cmd, pitch_cmd, thrust, self._thrust_max_m_s2)
        return AttitudeThrustCommand(
            roll_rad=roll_cmd,
            pitch_rad=pitch_cmd,
            yaw_rad=float(solver.params[0, 0]),
            thrust_norm=thrust_norm_from_acc(thrust, self._hover, self._g),
            thrust_acc_m_s2=thrust,
            status=CommandStatus.OK,
            solve_time_s=time.perf_counter() - t_start,
        )

    def prepare(self, state: VehicleState, ref: Any, d_ned: Any = None,
                yaw_rad: float | None = None) -> str:
        """Check the inputs of :meth:`solve` and fill the backend's buffers (x0, y_ref,
        params, u_init) without solving; return "" or what is wrong with the inputs."""
        n1 = self._n + 1
        try:
            p = _vector(state.p_ned, 3)
            v = _vector(state.v_ned, 3)
            q = _vector(state.q_ned_frd, 4)
            d = self._d_zero if d_ned is None else _vector(d_ned, 3)
            rp = np.asarray(ref.p_ned, dtype=np.float64)
            rv = np.asarray(ref.v_ned, dtype=np.float64)
            ra = np.asarray(ref.a_ned, dtype=np.float64)
            ryaw = np.asarray(ref.yaw_rad, dtype=np.float64)
        except (AttributeError, TypeError, ValueError) as exc:
            return f"malformed input: {exc}"
        if p is None or v is None or q is None:
            return "state p_ned (3,), v_ned (3,), q_ned_frd (4,) must be finite numbers"
        if d is None:
            return f"d_ned must be 3 finite numbers, got {d_ned!r}"
        lim = INPUT_LIMITS
        if (
            max(map(abs, p)) > lim["p_ned"]
            or max(map(abs, v)) > lim["v_ned"]
            or max(map(abs, d)) > lim["d_ned"]
        ):
            return f"state or d_ned beyond the input limits {lim}"
        if (
            rp.ndim != 2
            or rp.shape[0] < n1
            or rp.shape[1] != 3
            or rv.shape != rp.shape
            or ra.shape != rp.shape
            or ryaw.shape != (rp.shape[0],)
        ):
            return f"reference horizon must have >= {n1} points of p, v, a (3,) and yaw"
        rp, rv, ra, ryaw = rp[:n1], rv[:n1], ra[:n1], ryaw[:n1]
        if not math.isfinite(
            float(
                np.add.reduce(rp, axis=None)
                + np.add.reduce(rv, axis=None)
                + np.add.reduce(ra, axis=None)
                + np.add.reduce(ryaw)
            )
        ):
            return "reference horizon must be finite"
        if yaw_rad is not None and not math.isfinite(yaw_rad):
            return f"yaw_rad must be finite, got {yaw_rad}"
        w, x, y, z = q
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            return f"q_ned_frd norm {norm:.3f} is not 1"
        w, x, y, z = w / norm, x / norm, y / norm, z / norm

        s = self._solver
        x0 = s.x0
        x0[0:3] = p
        x0[3:6] = v
        x0[6] = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        x0[7] = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))

        yaw = ryaw if yaw_rad is None else np.full(n1, float(yaw_rad))
        roll_ff, pitch_ff, thrust_ff = feedforward(
            ra,
            yaw,
            d,
            self.spec.tilt_max_rad,
            self.spec.thrust_min_m_s2,
            self.spec.thrust_max_m_s2,
            self._g,
            rv,
            self._drag,
        )
        y_ref = s.y_ref
        y_ref[:, 0:3] = rp
        y_ref[:, 3:6] = rv
        y_ref[:, 6] = roll_ff
        y_ref[:, 7] = pitch_ff
        y_ref[:, 8] = roll_ff
        y_ref[:, 9] = pitch_ff
        y_ref[:, 10] = thrust_ff
        params = s.params
        params[:, 0] = yaw
        params[:, 1:4] = d
        s.u_init[:] = y_ref[0, NX : NX + NU]
        return ""

    def _safe(
        self,
        state: VehicleState,
        yaw_rad: float | None,
        ref: Any,
        status: CommandStatus,
        detail: str,
        t_start: float,
        reset: bool = True,
    ) -> AttitudeThrustCommand:
        """Level attitude at the current yaw and hover thrust; resets the warm start."""
        self.failures += 1
        if reset:
            self._solver.reset()
        yaw = _safe_yaw(state, yaw_rad, ref)
        return AttitudeThrustCommand(
            roll_rad=0.0,
            pitch_rad=0.0,
            yaw_rad=yaw,
            thrust_norm=thrust_norm_from_acc(self._g, self._hover, self._g),
            thrust_acc_m_s2=self._g,
            status=status,
            solve_time_s=time.perf_counter() - t_start,
            detail=detail,
        )


def _safe_yaw(state: Any, yaw_rad: float | None, ref: Any) -> float:
    """The current yaw if the state has a usable attitude, else the commanded one, else 0."""
    try:
        w, x, y, z = (float(c) for c in np.asarray(state.q_ned_frd, dtype=np.float64))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        if math.isfinite(yaw) and (w * w + x * x + y * y + z * z) > 1e-6:
            return yaw
    except (AttributeError, TypeError, ValueError):
        pass
    if yaw_rad is not None and math.isfinite(yaw_rad):
        return float(yaw_rad)
    try:
        yaw0 = float(np.asarray(ref.yaw_rad, dtype=np.float64)[0])
        if math.isfinite(yaw0):
            return yaw0
    except (AttributeError, TypeError, ValueError, IndexError):
        pass
    return 0.0
