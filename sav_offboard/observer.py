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
arrived, stacked, with the Joseph form and a symmetrisation. Bad inputs are rejected
(never raised) and counted per ``RejectReason``.

API: ``DisturbanceObserver(config)``; ``.reset(p_ned, v_ned, d_frd=None)``;
``.step(dt_s, q_ned_frd, thrust_norm, z: Measurement) -> ObserverEstimate``;
``.rejection_counts``; pure helpers ``dynamics``, ``rk4_step``, ``jacobian``,
``transition``, ``measurement``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from sav_offboard.core_config import ObserverConfig
from sav_offboard.errors import ObserverError
from sav_offboard.frames import GRAVITY_M_S2, FloatArray

try:
    # the gufunc behind np.linalg.solve, without the public wrapper's checks and errstate
    # (about 3 us of a 9x9 solve); S = P + R is positive definite, so never singular here
    from numpy.linalg import _umath_linalg

    _solve: Any = _umath_linalg.solve
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _solve = np.linalg.solve

N_STATE = 9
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


@dataclass(frozen=True)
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
    w, x, y, z = q_ned_frd
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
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


class DisturbanceObserver:
    """The EKF of the module docstring. Pure: time steps are passed in, no clock."""

    def __init__(self, config: ObserverConfig | None = None) -> None:
        self.config = config or ObserverConfig()
        c = self.config
        self._g = GRAVITY_M_S2
        self._q_mat = np.diag(c.q_diag)
        self._r = c.r_diag
        self._r_mat = np.diag(c.r_diag)
        self._eye = np.eye(N_STATE)
        self._rows_cache: dict[tuple[bool, bool, bool], slice | npt.NDArray[np.intp]] = {}
        self._phi = np.eye(N_STATE)
        self._phi_dt = 0.0
        self._coef = np.zeros((6, 1))
        self._counts: dict[RejectReason, int] = dict.fromkeys(RejectReason, 0)
        self._x: list[float] = [0.0] * N_STATE
        self._p = np.eye(N_STATE)
        self._rot: Rot = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._t_m = self._g
        self.reset(np.zeros(3), np.zeros(3))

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
        self._p = np.diag([c.p0_var_m2] * 3 + [c.v0_var_m2_s2] * 3 + [c.d0_var_m2_s4] * 3)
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
        c = self.config
        rejected: list[RejectReason] = []

        rot = self._attitude(q_ned_frd, rejected)
        thrust_ok = self._thrust(thrust_norm, rejected)

        try:
            dt = float(dt_s)
        except (TypeError, ValueError):
            dt = math.nan
        if not (math.isfinite(dt) and dt > 0):
            rejected.append(RejectReason.BAD_DT)
        else:
            if dt > c.max_dt_s:
                rejected.append(RejectReason.LONG_DT)
                dt = c.max_dt_s
            self._predict(dt, rot)

        if not self._update(z, thrust_ok, rejected):
            self._p = 0.5 * (self._p + self._p.T)  # the update did not symmetrise it

        for reason in rejected:
            self._counts[reason] += 1
        return self._estimate(rot, tuple(rejected))

    def _attitude(self, q_ned_frd: npt.ArrayLike, rejected: list[RejectReason]) -> Rot:
        try:
            if isinstance(q_ned_frd, np.ndarray) and q_ned_frd.shape == (4,):
                w, x, y, zq = q_ned_frd.tolist()
            else:
                w, x, y, zq = np.asarray(q_ned_frd, dtype=np.float64).reshape(4).tolist()
            n = math.sqrt(w * w + x * x + y * y + zq * zq)
        except (TypeError, ValueError):
            n = math.nan
        if not (math.isfinite(n) and abs(n - 1.0) <= self.config.q_norm_tol):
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
        self._t_m = t * self.config.hover_acc_m_s2
        return True

    def _predict(self, dt: float, rot: Rot) -> None:
        self._x = _rk4_held(self._x, dt, rot, self._t_m, self._g)
        phi = self._phi
        if dt != self._phi_dt:
            h2 = 0.5 * dt * dt
            self._coef = np.array([[h2], [h2], [h2], [dt], [dt], [dt]])
            phi[0, 3] = phi[1, 4] = phi[2, 5] = dt
            self._phi_dt = dt
        # rows 0-2: R dt^2/2, rows 3-5: R dt, in one assignment
        phi[0:6, 6:9] = np.array(rot + rot).reshape(6, 3) * self._coef
        p = phi @ self._p @ phi.T
        nominal = self.config.dt_s
        if dt == nominal:
            p += self._q_mat
        else:
            p += self._q_mat * (dt / nominal)
        self._p = p

    def _update(self, z: Measurement, thrust_ok: bool, rejected: list[RejectReason]) -> bool:
        """Fuse the sane blocks of z; False if nothing was fused."""
        c = self.config
        x = self._x
        resid: list[float] = []
        pos = self._block(
            z.p_ned,
            c.p_limit_m,
            RejectReason.POSITION_INVALID,
            RejectReason.POSITION_OUT_OF_RANGE,
            rejected,
        )
        if pos is not None:
            resid += [pos[0] - x[0], pos[1] - x[1], pos[2] - x[2]]
        vel = self._block(
            z.v_ned,
            c.v_limit_m_s,
            RejectReason.VELOCITY_INVALID,
            RejectReason.VELOCITY_OUT_OF_RANGE,
            rejected,
        )
        if vel is not None:
            resid += [vel[0] - x[3], vel[1] - x[4], vel[2] - x[5]]
        acc = self._block(
            z.a_frd,
            c.a_limit_m_s2,
            RejectReason.ACCEL_INVALID,
            RejectReason.ACCEL_OUT_OF_RANGE,
            rejected,
        )
        if acc is not None and not thrust_ok:
            acc = None
        if acc is not None:
            # residual of h_a = (0, 0, -t_m) + d: adding t_m to the body z reading
            resid += [acc[0] - x[6], acc[1] - x[7], acc[2] + self._t_m - x[8]]
        if not resid:
            return False
        p = self._p
        if len(resid) == N_STATE:
            # H = I: P H^T = P, S = P + R, I - K H = I - K
            k = _solve(p + self._r_mat, p).T  # S, P symmetric: K^T = S^-1 P
            a_mat = self._eye - k
            r_sel = self._r
        else:
            rows = self._rows(pos is not None, vel is not None, acc is not None)
            ph_t = p[:, rows]
            r_sel = self._r[rows]
            s = ph_t[rows, :] + np.diag(r_sel)  # a new array: ph_t may be a view of P
            k = _solve(s, ph_t.T).T
            a_mat = self._eye.copy()
            a_mat[:, rows] -= k
        dx = (k @ np.array(resid)).tolist()
        if not math.isfinite(sum(dx)):  # cannot happen with S positive definite; stay sane
            return False
        self._x = [a + b for a, b in zip(x, dx, strict=True)]
        # Joseph form: stays symmetric positive definite under round-off
        p_new = a_mat @ p @ a_mat.T + (k * r_sel) @ k.T
        self._p = 0.5 * (p_new + p_new.T)
        return True

    def _rows(self, pos: bool, vel: bool, acc: bool) -> slice | npt.NDArray[np.intp]:
        """The state rows of the present blocks: a slice when contiguous (a view, cheap)."""
        key = (pos, vel, acc)
        rows = self._rows_cache.get(key)
        if rows is None:
            idx = [3 * b + j for b, on in enumerate(key) if on for j in range(3)]
            contiguous = idx == list(range(idx[0], idx[-1] + 1))
            rows = slice(idx[0], idx[-1] + 1) if contiguous else np.array(idx, dtype=np.intp)
            self._rows_cache[key] = rows
        return rows

    @staticmethod
    def _block(
        value: Any,
        limit: float,
        invalid: RejectReason,
        out_of_range: RejectReason,
        rejected: list[RejectReason],
    ) -> Vec3 | None:
        if value is None:
            return None
        v = _vec3(value)
        if v is None:
            rejected.append(invalid)
            return None
        if abs(v[0]) >= limit or abs(v[1]) >= limit or abs(v[2]) >= limit:
            rejected.append(out_of_range)
            return None
        return v

    def _estimate(self, rot: Rot, rejected: tuple[RejectReason, ...]) -> ObserverEstimate:
        x = self._x
        dx, dy, dz = x[6], x[7], x[8]
        lim = self.config.d_limit_m_s2
        d_w = [
            rot[0] * dx + rot[1] * dy + rot[2] * dz,
            rot[3] * dx + rot[4] * dy + rot[5] * dz,
            rot[6] * dx + rot[7] * dy + rot[8] * dz,
        ]
        clamped = [min(lim, max(-lim, v)) for v in d_w]
        xa = np.array(x + clamped)  # one allocation, four views
        return ObserverEstimate(
            p_ned=xa[0:3],
            v_ned=xa[3:6],
            d_frd=xa[6:9],
            d_ned=xa[9:12],
            covariance_diag=self._p.diagonal().copy(),
            rejected=rejected,
            d_saturated=clamped != d_w,
        )
