"""EKF disturbance observer (paper, section III-B).

State chi = [p_ned (3) m, v_ned (3) m/s, d_frd (3) m/s^2]; measurements zeta =
[p_ned (mocap), v_ned (FCU), a_frd (IMU specific force, body FRD)], each may be missing.

Process model, with R = R(q_ned_frd) and the mass-normalised thrust
t_m = thrust_norm / hover_thrust_norm * g that the FCU was commanded:

    dp = v,   dv = R (a_thrust_frd + d_frd) + g_ned,   dd = 0 (random walk)
    a_thrust_frd = (0, 0, -t_m),   g_ned = (0, 0, +g)

Measurement model: p and v are measured directly; the accelerometer measures the
specific force (gravity is not felt): a_frd = (0, 0, -t_m) + d_frd. The paper's "add t_m to
the body z acceleration" is this model: a_frd + (0, 0, t_m) = d_frd. Signs, at level:
hovering with no disturbance the IMU reads (0, 0, -g) and t_m = g, so d = 0. With an
unmodelled mass dm at the hover thrust of mass m, the IMU reads about (0, 0, -g m/(m+dm))
and d_z = +g dm/(m+dm) (downwards, positive in FRD).

The dynamics are linear in the state for given inputs (q, t_m held over a step), so
F = df/dchi = [[0, I, 0], [0, 0, R], [0, 0, 0]] exactly, F^3 = 0, and the discrete
transition used for the covariance, Phi = I + F dt + F^2 dt^2 / 2, is both exp(F dt) and the
exact linearisation of the RK4 step (RK4 is exact for this model). P = Phi P Phi^T + Q (the
paper's "F P F^T + Q" read with F as this discrete transition).

The state is predicted by the classical RK4 (k2 and k3 from half steps, the state's own v
in f; ``rk4_step``). In ``step`` it is unrolled for this model: with dd = 0 all four stages
see the same d, hence the same acceleration (the tests check it equals ``rk4_step``).

Q and R are the paper's (``ObserverConfig.q_diag`` / ``r_diag``); Q is per nominal step
and scaled by ``dt / dt_nominal`` for other steps. The update uses only the blocks that
arrived, with the Joseph form and a symmetrisation. Bad inputs are rejected (never raised)
and counted per ``RejectReason``.

How a step is computed. It runs at 100 Hz next to the NMPC; on 9x9 matrices a numpy call
costs 0.1-1 us and the flops are nothing, so a step is a fixed sequence of about twenty
numpy calls on preallocated buffers, and the rest (state, rotation, RK4, residuals) is
plain Python floats:

- predict: Phi's R blocks are refreshed (rows 0-2 of the d columns R dt^2/2, rows 3-5
  R dt) and P = Phi P Phi^T + Q is two products and an addition.
- gain: H is I when all three blocks arrived (the accelerometer's row block is [0 0 I] on
  d), so S = P + R and K^T = S^-1 P is one LAPACK solve (S and P are symmetric). A
  missing block stays in the 9-row layout: its rows and columns of S are replaced by the
  identity and its rows of H P by zero, so the solve returns exactly zero gain rows for
  it. K (9, 9) below is therefore K H, with zero columns for the missing blocks, and the
  result is the update with only the blocks that arrived.
- Joseph form in two products: with G = [I - K | K] (9, 18) and
  J = [[P, 0, 0], [0, R, resid]] (18, 19), G J = [A P | K R | K resid]: its last column is
  the state correction and A P A^T + K R K^T = (G J)[:, :18] G^T, symmetrised as
  (M + M^T) / 2, which is exactly symmetric.

The tests compare the step with a dense textbook EKF (explicit H, inv(S)); they agree to
round-off (about 1e-13 relative).

Linear drag (``ObserverConfig.drag_frd_1_s``, K per FRD axis, 1/s; off by default). When
the vehicle's drag is configured, d_frd is the disturbance beyond it: the drag's specific
force a_drag_frd = -K R^T v, taken at the estimate's velocity at the start of the step and
held over it like the thrust, is a known input, added to d in the process model and in
h_a (the accelerometer feels it). The NMPC predicts with the same drag, so what it holds
constant over its horizon is what stays constant around a circle (a load), not the drag,
which turns with the velocity. Its velocity dependence is left out of F (an input, like
the thrust), which keeps Phi as above.

API: ``DisturbanceObserver(config)``; ``.reset(p_ned, v_ned, d_frd=None)``;
``.step(dt_s, q_ned_frd, thrust_norm, z: Measurement) -> ObserverEstimate``;
``.rejection_counts``; pure helpers ``dynamics``, ``rk4_step``, ``jacobian``,
``transition``, ``measurement``.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from sav_offboard.config.control import ObserverConfig
from sav_offboard.errors import ObserverError
from sav_offboard.frames import GRAVITY_M_S2, FloatArray

try:
    # the LAPACK gufunc behind np.linalg.solve, without the public wrapper's checks,
    # errstate and allocation: about 2.6 us instead of 6.3 us for the 9x9 system of a step,
    # a fifth of the step. Private numpy API, hence the fallback below.
    from numpy.linalg import _umath_linalg

    _LAPACK_SOLVE: Any = _umath_linalg.solve
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _LAPACK_SOLVE = None


def _solve_public(s: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """out (9, 9) = S^-1 B through the public ``np.linalg.solve`` (NaN if S is singular)."""
    try:
        out[...] = np.linalg.solve(s, b)
    except np.linalg.LinAlgError:
        out.fill(math.nan)


_solve_into: Any = _LAPACK_SOLVE if _LAPACK_SOLVE is not None else _solve_public
"""``(s, b, out)``: out (9, 9) = S^-1 B, the solve ``DisturbanceObserver`` uses (looked up
per call). The gufunc is called directly: a singular S would give NaN and numpy's "invalid
value" warning (an errstate around it costs 1.7 us), but S = H P H^T + R with R > 0 is
positive definite, and a non-finite correction is rejected anyway."""

N_STATE = 9
_N_JOSEPH = 2 * N_STATE
Rot = tuple[float, float, float, float, float, float, float, float, float]
"""A rotation matrix as 9 floats, row-major."""
Vec3 = tuple[float, float, float]


class RejectReason(enum.Enum):
    """Why an input was not used; values read as messages."""

    BAD_DT = "non-finite or non-positive time step: prediction skipped"
    LONG_DT = "time step longer than max_dt_s: prediction cut to max_dt_s"
    BAD_ATTITUDE = "non-finite or non-unit attitude: last good attitude used"
    BAD_THRUST = "non-finite or out-of-range thrust: last good thrust used, IMU skipped"
    POSITION_INVALID = "non-finite or malformed mocap position: skipped"
    POSITION_OUT_OF_RANGE = "mocap position beyond p_limit_m: skipped"
    VELOCITY_INVALID = "non-finite or malformed FCU velocity: skipped"
    VELOCITY_OUT_OF_RANGE = "FCU velocity beyond v_limit_m_s: skipped"
    ACCEL_INVALID = "non-finite or malformed IMU specific force: skipped"
    ACCEL_OUT_OF_RANGE = "IMU specific force beyond a_limit_m_s2: skipped"


@dataclass(frozen=True)
class Measurement:
    """What arrived since the last step; None for a missing block.

    p_ned (3,) m, NED, from mocap; v_ned (3,) m/s, NED, from the FCU;
    a_frd (3,) m/s^2, body FRD, IMU specific force (about (0, 0, -g) at rest).
    """

    p_ned: npt.ArrayLike | None = None
    v_ned: npt.ArrayLike | None = None
    a_frd: npt.ArrayLike | None = None


@dataclass(frozen=True, slots=True)
class ObserverEstimate:
    """The observer's output after one step.

    p_ned (3,) m and v_ned (3,) m/s, NED; d_frd (3,) m/s^2, body FRD, the filter's
    disturbance state (not clamped); d_ned (3,) m/s^2, NED, R(q) d_frd clamped per axis
    to +-d_limit_m_s2 (what a controller should use); covariance_diag (9,) in the state's
    units squared; rejected: the reasons inputs of this step were not used (empty if
    none); d_saturated: whether the clamp was active.
    """

    p_ned: FloatArray
    v_ned: FloatArray
    d_frd: FloatArray
    d_ned: FloatArray
    covariance_diag: FloatArray
    rejected: tuple[RejectReason, ...] = ()
    d_saturated: bool = False


def _rot_of(q_ned_frd: Sequence[float]) -> Rot:
    """R(q) rotating FRD into NED for a unit q_ned_frd (4,), w first (products shared)."""
    w, x, y, z = q_ned_frd
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1 - 2 * (yy + zz),
        2 * (xy - wz),
        2 * (xz + wy),
        2 * (xy + wz),
        1 - 2 * (xx + zz),
        2 * (yz - wx),
        2 * (xz - wy),
        2 * (yz + wx),
        1 - 2 * (xx + yy),
    )


def _rot_tuple(r_ned_frd: npt.ArrayLike) -> Rot:
    r = np.asarray(r_ned_frd, dtype=np.float64).reshape(9)
    return tuple(float(v) for v in r)  # type: ignore[return-value]


def _dyn(x: Sequence[float], r: Rot, t_m: float, g: float) -> list[float]:
    dx, dy, fz = x[6], x[7], x[8] - t_m
    return [
        x[3],
        x[4],
        x[5],
        r[0] * dx + r[1] * dy + r[2] * fz,
        r[3] * dx + r[4] * dy + r[5] * fz,
        r[6] * dx + r[7] * dy + r[8] * fz + g,
        0.0,
        0.0,
        0.0,
    ]


def _rk4(x: Sequence[float], dt: float, r: Rot, t_m: float, g: float) -> list[float]:
    h = 0.5 * dt
    k1 = _dyn(x, r, t_m, g)
    k2 = _dyn([a + h * b for a, b in zip(x, k1, strict=True)], r, t_m, g)
    k3 = _dyn([a + h * b for a, b in zip(x, k2, strict=True)], r, t_m, g)
    k4 = _dyn([a + dt * b for a, b in zip(x, k3, strict=True)], r, t_m, g)
    s = dt / 6.0
    return [
        a + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
    ]


def _rk4_held(x: Sequence[float], dt: float, r: Rot, t_m: float, g: float) -> list[float]:
    """``_rk4`` unrolled for this model: dd = 0, so all four stages see the same d and the
    same acceleration; the position still takes the half-step velocities of k2 and k3."""
    dx, dy, fz = x[6], x[7], x[8] - t_m
    ax = r[0] * dx + r[1] * dy + r[2] * fz
    ay = r[3] * dx + r[4] * dy + r[5] * fz
    az = r[6] * dx + r[7] * dy + r[8] * fz + g
    h = 0.5 * dt
    s = dt / 6.0
    vx, vy, vz = x[3], x[4], x[5]
    # k1 = v, k2 = k3 = v + h a, k4 = v + dt a (position rows); every velocity row is a
    return [
        x[0] + s * (6.0 * vx + (4.0 * h + dt) * ax),
        x[1] + s * (6.0 * vy + (4.0 * h + dt) * ay),
        x[2] + s * (6.0 * vz + (4.0 * h + dt) * az),
        vx + dt * ax,
        vy + dt * ay,
        vz + dt * az,
        x[6],
        x[7],
        x[8],
    ]


def dynamics(
    x: npt.ArrayLike, r_ned_frd: npt.ArrayLike, t_m_m_s2: float, g_m_s2: float = GRAVITY_M_S2
) -> FloatArray:
    """Continuous dynamics f(chi) (9,) of state x (9,) [p_ned, v_ned, d_frd].

    r_ned_frd (3, 3) rotates FRD into NED; t_m_m_s2 is the mass-normalised thrust, m/s^2.
    """
    xs = [float(v) for v in np.asarray(x, dtype=np.float64).reshape(N_STATE)]
    return np.array(_dyn(xs, _rot_tuple(r_ned_frd), float(t_m_m_s2), g_m_s2))


def rk4_step(
    x: npt.ArrayLike,
    dt_s: float,
    r_ned_frd: npt.ArrayLike,
    t_m_m_s2: float,
    g_m_s2: float = GRAVITY_M_S2,
) -> FloatArray:
    """One classical RK4 step of ``dynamics`` over dt_s (s), inputs held; returns (9,)."""
    xs = [float(v) for v in np.asarray(x, dtype=np.float64).reshape(N_STATE)]
    return np.array(_rk4(xs, float(dt_s), _rot_tuple(r_ned_frd), float(t_m_m_s2), g_m_s2))


def jacobian(r_ned_frd: npt.ArrayLike) -> FloatArray:
    """F = df/dchi (9, 9): [[0, I, 0], [0, 0, R], [0, 0, 0]] (independent of the state)."""
    f = np.zeros((N_STATE, N_STATE))
    f[0:3, 3:6] = np.eye(3)
    f[3:6, 6:9] = np.asarray(r_ned_frd, dtype=np.float64)
    return f


def transition(r_ned_frd: npt.ArrayLike, dt_s: float) -> FloatArray:
    """Phi = I + F dt + F^2 dt^2 / 2 (9, 9): exp(F dt), and the exact RK4 linearisation."""
    r = np.asarray(r_ned_frd, dtype=np.float64)
    phi = np.eye(N_STATE)
    phi[0:3, 3:6] = dt_s * np.eye(3)
    phi[0:3, 6:9] = (0.5 * dt_s * dt_s) * r
    phi[3:6, 6:9] = dt_s * r
    return phi


def measurement(x: npt.ArrayLike, t_m_m_s2: float) -> FloatArray:
    """h(chi) (9,): [p_ned, v_ned, a_frd = (0, 0, -t_m) + d_frd]; its Jacobian H is I."""
    xa = np.asarray(x, dtype=np.float64).reshape(N_STATE)
    h = xa.copy()
    h[8] -= float(t_m_m_s2)
    return h


def _vec3(value: Any) -> Vec3 | None:
    """Three finite floats, or None if malformed or non-finite."""
    if isinstance(value, np.ndarray) and value.shape == (3,):
        a, b, c = value.tolist()  # the common case, without a conversion
    else:
        try:
            a, b, c = np.asarray(value, dtype=np.float64).reshape(3).tolist()
        except (TypeError, ValueError):
            return None
    try:
        if math.isfinite(a) and math.isfinite(b) and math.isfinite(c):
            return float(a), float(b), float(c)
    except TypeError:
        pass
    return None


_F64 = np.dtype(np.float64)
_PACK_PHI_R = struct.Struct("=18d").pack_into
"""Packs Phi's 18 R-block entries as raw doubles: 0.25 us, where handing numpy 18 Python
floats costs about 0.5 us."""


@dataclass(frozen=True)
class _Missing:
    """One pattern of missing blocks in the full 9-row measurement layout: S = P * keep + r.

    keep (9, 9): 1.0 where both row and column were measured, else 0.0;
    r (9, 9): R on the measured rows, 1.0 on the diagonal of the missing ones, else 0.0;
    keep_rows (9, 1): 1.0 for a measured row, 0.0 for a missing one (zeroes rows of H P).
    """

    keep: FloatArray
    r: FloatArray
    keep_rows: FloatArray

    @classmethod
    def of(cls, present: tuple[bool, bool, bool], r_diag: FloatArray) -> _Missing:
        """The masks for present = (p_ned, v_ned, a_frd) arrived; r_diag (9,) is R's."""
        keep = np.repeat(np.array(present, dtype=np.float64), 3)
        return cls(
            keep=np.outer(keep, keep),
            r=np.diag(np.where(keep == 1.0, r_diag, 1.0)),
            keep_rows=keep[:, None],
        )


class DisturbanceObserver:
    """The EKF of the module docstring. Pure: time steps are passed in, no clock."""

    def __init__(self, config: ObserverConfig | None = None) -> None:
        self.config = config or ObserverConfig()
        self._d_limit_m_s2 = self.config.d_limit_used_m_s2
        c = self.config
        self._g = GRAVITY_M_S2
        self._hover_acc = c.hover_acc_m_s2  # a property of the config: read once
        self._q_norm_tol = c.q_norm_tol
        self._q_mat = np.diag(c.q_diag)
        self._r_mat = np.diag(c.r_diag)
        self._eye = np.eye(N_STATE)
        self._counts: dict[RejectReason, int] = dict.fromkeys(RejectReason, 0)
        self._x: list[float] = [0.0] * N_STATE
        self._rot: Rot = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._t_m = self._g
        kx, ky, kz = (float(k) for k in c.drag_frd_1_s)
        self._drag: Vec3 | None = (kx, ky, kz) if (kx, ky, kz) != (0.0, 0.0, 0.0) else None
        self._missing: dict[tuple[bool, bool, bool], _Missing] = {}
        self._pos_check = (
            c.p_limit_m,
            RejectReason.POSITION_INVALID,
            RejectReason.POSITION_OUT_OF_RANGE,
        )
        self._vel_check = (
            c.v_limit_m_s,
            RejectReason.VELOCITY_INVALID,
            RejectReason.VELOCITY_OUT_OF_RANGE,
        )
        self._acc_check = (
            c.a_limit_m_s2,
            RejectReason.ACCEL_INVALID,
            RejectReason.ACCEL_OUT_OF_RANGE,
        )
        self._init_buffers()
        self.reset(np.zeros(3), np.zeros(3))

    def _init_buffers(self) -> None:
        """Preallocate every array a step writes (see the module docstring for the layout).

        All ufunc outputs are contiguous: a ufunc writing a strided view costs about twice
        as much, so P is kept apart and copied into J (a plain copy is cheap).
        """
        n = N_STATE
        self._p = np.eye(n)
        self._p_t = self._p.T
        # J = [[P, 0, 0], [0, R, resid]] (18, 19)
        self._joseph = np.zeros((_N_JOSEPH, _N_JOSEPH + 1))
        self._joseph[n:, n:_N_JOSEPH] = self._r_mat
        self._joseph_p = self._joseph[:n, :n]
        self._resid = self._joseph[n:, _N_JOSEPH]
        # G^T = [[A^T], [K^T]] (18, 9) with A = I - K H: both halves contiguous
        self._gain_t = np.zeros((_N_JOSEPH, n))
        self._a_t = self._gain_t[:n]
        self._k_t = self._gain_t[n:]
        self._gain = self._gain_t.T
        # G J = [A P | K R | K resid] (9, 19)
        self._gj = np.empty((n, _N_JOSEPH + 1))
        self._gj_left = self._gj[:, :_N_JOSEPH]
        self._gj_dx = self._gj[:, _N_JOSEPH]
        self._s = np.empty((n, n))
        self._hp = np.empty((n, n))
        self._tmp = np.empty((n, n))
        self._tmp_t = self._tmp.T
        self._tmp2 = np.empty((n, n))
        # Phi: the dt entries are set per step length, the R blocks per step
        self._phi = np.eye(n)
        self._phi_t = self._phi.T
        self._phi_r = self._phi[0:6, 6:9]
        self._phi_r_bytes = bytearray(18 * 8)
        self._phi_r_new = np.frombuffer(self._phi_r_bytes).reshape(6, 3)
        self._phi_dt = math.nan
        self._phi_h2 = math.nan
        self._q_step = self._q_mat
        # bound ``dot`` methods of the buffers: 0.15 us less per product than np.dot
        self._phi_dot = self._phi.dot
        self._tmp_dot = self._tmp.dot
        self._gain_dot = self._gain.dot
        self._gj_left_dot = self._gj_left.dot

    def reset(
        self, p_ned: npt.ArrayLike, v_ned: npt.ArrayLike, d_frd: npt.ArrayLike | None = None
    ) -> None:
        """Restart at p_ned (3,) m, v_ned (3,) m/s, NED, and d_frd (3,) m/s^2 (default 0),
        with the configured initial covariance. Rejection counts are kept."""
        p, v = _vec3(p_ned), _vec3(v_ned)
        d = (0.0, 0.0, 0.0) if d_frd is None else _vec3(d_frd)
        if p is None or v is None or d is None:
            raise ObserverError("reset needs finite p_ned, v_ned and d_frd of 3 numbers")
        c = self.config
        self._x = [*p, *v, *d]
        p0 = [c.p0_var_m2] * 3 + [c.v0_var_m2_s2] * 3 + [c.d0_var_m2_s4] * 3
        self._p[...] = np.diag(p0)
        self._rot = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._t_m = self._g

    @property
    def rejection_counts(self) -> dict[RejectReason, int]:
        """How many times each reason occurred since construction (a copy)."""
        return dict(self._counts)

    @property
    def state(self) -> FloatArray:
        """The state chi (9,): p_ned m, v_ned m/s, d_frd m/s^2."""
        return np.array(self._x)

    @property
    def covariance(self) -> FloatArray:
        """The state covariance (9, 9) (a copy)."""
        return self._p.copy()

    def step(
        self, dt_s: float, q_ned_frd: npt.ArrayLike, thrust_norm: float, z: Measurement
    ) -> ObserverEstimate:
        """Predict over dt_s (s) and update with the blocks of z that are present and sane.

        q_ned_frd (4,), w first: attitude now (rotates FRD into NED), held over the step and
        used to rotate the output. thrust_norm in [0, 1]: the normalised thrust commanded
        over the step that just ended. Never raises on bad values: they are rejected,
        counted and listed in the estimate's ``rejected``.
        """
        rejected: list[RejectReason] = []
        rot = self._attitude(q_ned_frd, rejected)
        thrust_ok = self._thrust(thrust_norm, rejected)
        dt = self._time_step(dt_s, rejected)
        # the blocks are checked before the prediction (they do not depend on it)
        pos = _block(z.p_ned, self._pos_check, rejected)
        vel = _block(z.v_ned, self._vel_check, rejected)
        acc = _block(z.a_frd, self._acc_check, rejected)
        if not thrust_ok:
            acc = None  # h_a needs the thrust
        if self._drag is not None:
            acc = self._predict_with_drag(dt, rot, acc)
        elif dt is not None:
            self._predict(dt, rot)
        if not self._update(pos, vel, acc):
            self._symmetrise(self._p, self._p_t)  # the update did not symmetrise it
        for reason in rejected:
            self._counts[reason] += 1
        return self._estimate(rot, tuple(rejected) if rejected else ())

    def _attitude(self, q_ned_frd: npt.ArrayLike, rejected: list[RejectReason]) -> Rot:
        try:
            if type(q_ned_frd) is np.ndarray and q_ned_frd.shape == (4,):
                w, x, y, zq = q_ned_frd.tolist()
            else:
                w, x, y, zq = np.asarray(q_ned_frd, dtype=np.float64).reshape(4).tolist()
            n = math.sqrt(w * w + x * x + y * y + zq * zq)
        except (TypeError, ValueError):
            n = math.nan
        if not (math.isfinite(n) and abs(n - 1.0) <= self._q_norm_tol):
            rejected.append(RejectReason.BAD_ATTITUDE)
            return self._rot
        self._rot = _rot_of((w / n, x / n, y / n, zq / n))
        return self._rot

    def _thrust(self, thrust_norm: float, rejected: list[RejectReason]) -> bool:
        try:
            t = float(thrust_norm)
        except (TypeError, ValueError):
            t = math.nan
        if not (math.isfinite(t) and -1e-6 <= t <= 1.0 + 1e-6):
            rejected.append(RejectReason.BAD_THRUST)
            return False
        self._t_m = t * self._hover_acc
        return True

    def _time_step(self, dt_s: float, rejected: list[RejectReason]) -> float | None:
        """The step to predict over, s, cut to max_dt_s; None to skip the prediction."""
        try:
            dt = float(dt_s)
        except (TypeError, ValueError):
            dt = math.nan
        if not (math.isfinite(dt) and dt > 0):
            rejected.append(RejectReason.BAD_DT)
            return None
        if dt > self.config.max_dt_s:
            rejected.append(RejectReason.LONG_DT)
            return self.config.max_dt_s
        return dt

    def _predict(self, dt: float, rot: Rot) -> None:
        """x = RK4(x); P = Phi P Phi^T + Q."""
        self._x = _rk4_held(self._x, dt, rot, self._t_m, self._g)
        if dt != self._phi_dt:
            self._set_step_length(dt)
        self._set_phi_rotation(rot)
        self._phi_dot(self._p, self._tmp)
        self._tmp_dot(self._phi_t, self._tmp2)
        np.add(self._tmp2, self._q_step, out=self._p)

    def _predict_with_drag(self, dt: float | None, rot: Rot, acc: Vec3 | None) -> Vec3 | None:
        """The prediction with the drag's specific force a_drag_frd = -K R^T v (v of the
        estimate now) as a known input on top of d; returns the accelerometer block less
        that force, so that the update's h_a = (0, 0, -t_m) + d holds as without drag."""
        assert self._drag is not None
        kx, ky, kz = self._drag
        x, r = self._x, rot
        vx, vy, vz = x[3], x[4], x[5]
        ax = -kx * (r[0] * vx + r[3] * vy + r[6] * vz)
        ay = -ky * (r[1] * vx + r[4] * vy + r[7] * vz)
        az = -kz * (r[2] * vx + r[5] * vy + r[8] * vz)
        if dt is not None:
            d = x[6], x[7], x[8]
            self._x = [*x[:6], d[0] + ax, d[1] + ay, d[2] + az]
            self._predict(dt, rot)
            self._x[6:9] = d  # d does not change over a step (dd = 0)
        if acc is None:
            return None
        return acc[0] - ax, acc[1] - ay, acc[2] - az

    def _set_step_length(self, dt: float) -> None:
        """Cache what depends on the step dt (s) only: Phi's dt entries, dt^2 / 2, Q."""
        self._phi[0, 3] = self._phi[1, 4] = self._phi[2, 5] = dt
        nominal = self.config.dt_s
        self._q_step = self._q_mat if dt == nominal else self._q_mat * (dt / nominal)
        self._phi_h2 = 0.5 * dt * dt
        self._phi_dt = dt

    def _set_phi_rotation(self, r: Rot) -> None:
        """Phi's R blocks: rows 0-2 of the d columns R dt^2/2, rows 3-5 R dt."""
        h, t = self._phi_h2, self._phi_dt
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
        # fmt: off
        _PACK_PHI_R(
            self._phi_r_bytes, 0,
            h * r0, h * r1, h * r2, h * r3, h * r4, h * r5, h * r6, h * r7, h * r8,
            t * r0, t * r1, t * r2, t * r3, t * r4, t * r5, t * r6, t * r7, t * r8,
        )
        # fmt: on
        self._phi_r[...] = self._phi_r_new

    def _update(self, pos: Vec3 | None, vel: Vec3 | None, acc: Vec3 | None) -> bool:
        """Fuse the blocks that are not None (already checked); False if nothing was fused."""
        if pos is None and vel is None and acc is None:
            return False
        x = self._x
        p = self._p
        s = self._s
        if pos is not None and vel is not None and acc is not None:
            np.add(p, self._r_mat, out=s)  # S = H P H^T + R with H = I
            # residual of h_a = (0, 0, -t_m) + d: adding t_m to the body z reading
            self._resid[:] = [
                *(pos[0] - x[0], pos[1] - x[1], pos[2] - x[2]),
                *(vel[0] - x[3], vel[1] - x[4], vel[2] - x[5]),
                *(acc[0] - x[6], acc[1] - x[7], acc[2] + self._t_m - x[8]),
            ]
            _solve_into(s, p, self._k_t)  # K^T = S^-1 P: S, P symmetric (to round-off)
        else:
            masks = self._missing_of((pos is not None, vel is not None, acc is not None))
            np.multiply(p, masks.keep, out=s)
            np.add(s, masks.r, out=s)
            np.multiply(p, masks.keep_rows, out=self._hp)
            self._resid[:] = self._partial_resid(pos, vel, acc)
            _solve_into(s, self._hp, self._k_t)  # zero rows of K^T for the missing blocks
        np.subtract(self._eye, self._k_t, out=self._a_t)
        self._joseph_p[...] = p
        self._gain_dot(self._joseph, self._gj)
        dx = self._gj_dx.tolist()
        if not math.isfinite(sum(dx)):  # cannot happen with S positive definite; stay sane
            return False
        self._x = [
            *(x[0] + dx[0], x[1] + dx[1], x[2] + dx[2]),
            *(x[3] + dx[3], x[4] + dx[4], x[5] + dx[5]),
            *(x[6] + dx[6], x[7] + dx[7], x[8] + dx[8]),
        ]
        # Joseph form (A P A^T + K R K^T): stays symmetric positive definite under round-off
        self._gj_left_dot(self._gain_t, self._tmp)
        self._symmetrise(self._tmp, self._tmp_t)
        return True

    def _partial_resid(self, pos: Vec3 | None, vel: Vec3 | None, acc: Vec3 | None) -> list[float]:
        """z - h(x) (9,) with zeros for the missing blocks."""
        x = self._x
        out = [0.0] * N_STATE
        if pos is not None:
            out[0:3] = pos[0] - x[0], pos[1] - x[1], pos[2] - x[2]
        if vel is not None:
            out[3:6] = vel[0] - x[3], vel[1] - x[4], vel[2] - x[5]
        if acc is not None:
            out[6:9] = acc[0] - x[6], acc[1] - x[7], acc[2] + self._t_m - x[8]
        return out

    def _missing_of(self, present: tuple[bool, bool, bool]) -> _Missing:
        masks = self._missing.get(present)
        if masks is None:
            masks = self._missing[present] = _Missing.of(present, self.config.r_diag)
        return masks

    def _symmetrise(self, m: FloatArray, m_t: FloatArray) -> None:
        """P = (M + M^T) / 2 for m (9, 9) (may be P) and its transpose view m_t.

        Exactly symmetric: a + b == b + a in floating point.
        """
        tmp = self._tmp2
        tmp[...] = m_t  # a plain copy, then contiguous ufuncs: half the cost of m + m_t
        np.add(tmp, m, out=self._p)
        np.multiply(self._p, 0.5, out=self._p)

    def _estimate(self, rot: Rot, rejected: tuple[RejectReason, ...]) -> ObserverEstimate:
        x = self._x
        dx, dy, dz = x[6], x[7], x[8]
        lim = self._d_limit_m_s2
        wx = rot[0] * dx + rot[1] * dy + rot[2] * dz
        wy = rot[3] * dx + rot[4] * dy + rot[5] * dz
        wz = rot[6] * dx + rot[7] * dy + rot[8] * dz
        # conditional expressions: min/max calls cost 0.3 us per axis here
        cx = lim if wx > lim else -lim if wx < -lim else wx
        cy = lim if wy > lim else -lim if wy < -lim else wy
        cz = lim if wz > lim else -lim if wz < -lim else wz
        xa = np.array([*x, cx, cy, cz])  # one allocation, four views
        return ObserverEstimate(
            p_ned=xa[0:3],
            v_ned=xa[3:6],
            d_frd=xa[6:9],
            d_ned=xa[9:12],
            covariance_diag=self._p.diagonal().copy(),
            rejected=rejected,
            d_saturated=cx != wx or cy != wy or cz != wz,
        )


def _block(
    value: Any, check: tuple[float, RejectReason, RejectReason], rejected: list[RejectReason]
) -> Vec3 | None:
    """The measurement block value (3,) if present and sane, else None (reason appended).

    check: (limit on each component, reason if malformed or non-finite, reason if beyond).
    """
    if value is None:
        return None
    limit, invalid, out_of_range = check
    if type(value) is np.ndarray and value.shape == (3,) and value.dtype is _F64:
        a, b, c = value.tolist()  # the common case; NaN fails the comparisons
        if -limit < a < limit and -limit < b < limit and -limit < c < limit:
            return a, b, c
    v = _vec3(value)
    if v is None:
        rejected.append(invalid)
        return None
    if abs(v[0]) >= limit or abs(v[1]) >= limit or abs(v[2]) >= limit:
        rejected.append(out_of_range)
        return None
    return v
