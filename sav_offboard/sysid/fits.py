"""The fits of system identification: least squares on one flight's series, pure.

Each fit takes uniformly sampled series (period ``dt_s``) and a mask of the rows it may
use (in the air, commanded), and returns its estimates with 95 % confidence intervals
from a moving-block bootstrap (blocks of ``BLOCK_S``: the residuals of a flight are
correlated over a fraction of a second, so the textbook interval of independent rows
would be far too narrow) and its goodness of fit (R^2 of what it explains).

- ``fit_attitude_lag``: an attitude angle following its command as a first-order lag
  after a dead time, the NMPC model's ``d(angle)/dt = (cmd - angle) / tau`` (the paper's
  eq. 1); the time constant tau and the dead time.
- ``fit_vertical``: the vertical balance ``g - a_d = k T cos(roll) cos(pitch) + c_d v_d``
  (thrust proportional to the normalised command, linear drag), optionally with k moving
  linearly with the battery voltage; the hover thrust is ``g / k``.
- ``fit_horizontal``: with k known, the horizontal balance ``a + k T z_b = -c v + b`` per
  heading-frame axis: the linear drag per unit mass c and a constant disturbance b.
- ``fit_latency``: the delay of a position source relative to the attitude: the lag
  that best lines up the position's acceleration with the thrust's direction.

Accelerations are differentiated from sampled velocities or positions with the same
smoothing applied to every regressor, so the smoothing biases no coefficient.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from sav_offboard.frames import GRAVITY_M_S2, FloatArray

BLOCK_S = 1.0
"""Length of the bootstrap's blocks, s."""
BOOTSTRAP_RESAMPLES = 200
SMOOTH_S = 0.05
"""Width of the moving average applied before differentiating, s."""


class FitError(ValueError):
    """Too little usable data for a fit (fewer rows than it needs, no excitation)."""


@dataclass(frozen=True)
class Estimate:
    """One estimated value with its 95 % confidence interval, in the value's unit."""

    value: float
    low: float
    high: float

    @property
    def half_width(self) -> float:
        """Half the interval's width, in the value's unit."""
        return 0.5 * (self.high - self.low)


@dataclass(frozen=True)
class LinearFit:
    """A least-squares fit ``y ~ X beta``: the coefficients, their bootstrap samples
    (resamples, k), R^2, the residuals' RMS and the rows used."""

    beta: FloatArray
    samples: FloatArray
    r2: float
    rms: float
    rows: int

    def estimate(self, fn: Callable[[FloatArray], float]) -> Estimate:
        """The estimate of ``fn(beta)`` with its bootstrap interval."""
        value = float(fn(self.beta))
        draws = np.array([fn(b) for b in self.samples], dtype=float)
        draws = draws[np.isfinite(draws)]
        if len(draws) == 0:
            return Estimate(value, math.nan, math.nan)
        low, high = np.percentile(draws, [2.5, 97.5])
        return Estimate(value, float(min(low, value)), float(max(high, value)))


def _plain_fit(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Least squares of y (n,) on x (n, k) without intervals: beta, residuals, R^2.
    Raises FitError with fewer than 10 k rows."""
    n, k = x.shape
    if n < 10 * k:
        raise FitError(f"{n} usable rows, fewer than the {10 * k} the fit needs")
    beta, *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = y - x @ beta
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else math.nan
    return np.asarray(beta, dtype=np.float64), resid, r2


def least_squares(x: FloatArray, y: FloatArray, dt_s: float, seed: int = 0) -> LinearFit:
    """Least squares of y (n,) on x (n, k), with a moving-block bootstrap of the rows
    (blocks of BLOCK_S at period dt_s, s). Raises FitError with fewer than 10 k rows."""
    n, k = x.shape
    beta, resid, r2 = _plain_fit(x, y)
    block = max(1, round(BLOCK_S / dt_s))
    starts_max = max(1, n - block + 1)
    rng = np.random.default_rng(seed)
    samples = np.empty((BOOTSTRAP_RESAMPLES, k))
    for i in range(BOOTSTRAP_RESAMPLES):
        starts = rng.integers(0, starts_max, size=math.ceil(n / block))
        idx = (starts[:, None] + np.arange(block)[None, :]).ravel()
        idx = idx[idx < n][:n]
        samples[i], *_ = np.linalg.lstsq(x[idx], y[idx], rcond=None)
    return LinearFit(beta, samples, r2,
                     float(np.sqrt(np.mean(resid**2))), n)


def best_delay_fit(problems: Iterable[tuple[int, FloatArray, FloatArray]],
                   dt_s: float) -> tuple[int, LinearFit]:
    """Of the candidate problems (delay in rows, x (n, k), y (n,)), the delay whose fit
    explains most (the highest R^2; the first of equals) and its fit with intervals: only
    that one is bootstrapped."""
    best: tuple[float, int, FloatArray, FloatArray] | None = None
    for d, x, y in problems:
        r2 = _plain_fit(x, y)[2]
        score = 1.0 - r2 if math.isfinite(r2) else math.inf
        if best is None or score < best[0]:
            best = (score, d, x, y)
    assert best is not None
    _, d, x, y = best
    return d, least_squares(x, y, dt_s)


def smooth(x: FloatArray, dt_s: float) -> FloatArray:
    """Centred moving average over SMOOTH_S of x (n,) or (n, m) along axis 0."""
    w = max(1, round(SMOOTH_S / dt_s)) | 1  # odd: centred
    kernel = np.ones(w) / w
    if x.ndim == 1:
        return np.convolve(x, kernel, mode="same")
    return np.stack([np.convolve(c, kernel, mode="same") for c in x.T], axis=1)


def derivative(x: FloatArray, dt_s: float) -> FloatArray:
    """Central difference of x (n,) or (n, m) along axis 0, per s; the ends copied."""
    d = np.empty_like(x)
    d[1:-1] = (x[2:] - x[:-2]) / (2.0 * dt_s)
    d[0], d[-1] = d[1], d[-2]
    return d


def _edges_out(mask: np.ndarray, dt_s: float) -> np.ndarray:
    """``mask`` with SMOOTH_S trimmed at every edge of its runs (a smoothed value there
    mixes in rows the mask leaves out)."""
    w = max(1, round(SMOOTH_S / dt_s)) + 1
    m = mask.astype(bool).copy()
    bad = ~m
    for s in range(1, w + 1):
        m[s:] &= ~bad[:-s]
        m[:-s] &= ~bad[s:]
    m[:w] = False
    m[-w:] = False
    return m


@dataclass(frozen=True)
class AttitudeLag:
    """An angle's first-order response to its command: time constant and dead time, s."""

    tau_s: Estimate
    dead_time_s: float
    fit: LinearFit


MAX_DEAD_TIME_S = 0.1


def fit_attitude_lag(angle_rad: FloatArray, cmd_rad: FloatArray, mask: np.ndarray,
                     dt_s: float, max_dead_time_s: float = MAX_DEAD_TIME_S) -> AttitudeLag:
    """Fit ``angle[k+1] - angle[k] = a (cmd[k-d] - angle[k]) + b`` (angles (n,) rad, one
    axis; b a constant bias of the attitude estimate) for each dead time d of up to
    max_dead_time_s, keeping the best; tau = -dt / ln(1 - a), s (the exact discrete form
    of the first-order lag). With max_dead_time_s 0 it is the NMPC's model exactly (a
    lag with no dead time), whose tau then stands for both. Both series are smoothed
    first with the same moving average (SMOOTH_S): a linear filter applied to both sides
    keeps the lag's equation, and takes the noise of an attitude measured by mocap out
    of the one-step differences (unsmoothed, it halves tau's estimate)."""
    angle_rad, cmd_rad = smooth(angle_rad, dt_s), smooth(cmd_rad, dt_s)
    mask = _edges_out(mask, dt_s)
    n = len(angle_rad)

    def problem(d: int) -> tuple[int, FloatArray, FloatArray]:
        k = np.arange(max(d, 1), n - 1)
        k = k[mask[k] & mask[k + 1] & mask[k - d]]
        x = np.stack([cmd_rad[k - d] - angle_rad[k], np.ones(len(k))], axis=1)
        return d, x, angle_rad[k + 1] - angle_rad[k]

    d, fit = best_delay_fit(
        (problem(d) for d in range(round(max_dead_time_s / dt_s) + 1)), dt_s)

    def tau(b: FloatArray) -> float:
        a = float(b[0])
        return -dt_s / math.log(1.0 - a) if 0.0 < a < 1.0 else math.nan

    if not math.isfinite(tau(fit.beta)):
        raise FitError("the angle does not follow its command as a first-order lag")
    return AttitudeLag(fit.estimate(tau), d * dt_s, fit)


@dataclass(frozen=True)
class Vertical:
    """The vertical balance: hover thrust (normalised, at ``voltage_ref_v``), its change
    per volt (None without voltage), vertical drag per unit mass (1/s), and the delay of
    the thrust behind its command (the motors' lag), s."""

    hover_thrust_norm: Estimate
    hover_per_volt: Estimate | None
    voltage_ref_v: float | None
    drag_d_per_s: Estimate
    thrust_delay_s: float
    fit: LinearFit


def thrust_z_norm(thrust_norm: FloatArray, roll_rad: FloatArray,
                  pitch_rad: FloatArray) -> FloatArray:
    """The command's vertical part T cos(roll) cos(pitch), (n,), normalised."""
    return thrust_norm * np.cos(roll_rad) * np.cos(pitch_rad)


def delayed(x: FloatArray, steps: int) -> FloatArray:
    """x (n, ...) delayed by ``steps`` rows, the first value held before it starts."""
    if steps <= 0:
        return x
    return np.concatenate([np.repeat(x[:1], steps, axis=0), x[:-steps]], axis=0)


MIN_VOLTAGE_SPREAD_V = 0.1
"""Less spread of the battery's voltage than this (std): its effect is not fitted, V."""
MAX_THRUST_DELAY_S = 0.1


def fit_vertical(v_d_m_s: FloatArray, thrust_norm: FloatArray, tilt_cos: FloatArray,
                 mask: np.ndarray, dt_s: float,
                 voltage_v: FloatArray | None = None) -> Vertical:
    """Fit ``g - a_d = k (1 + beta (V - V_ref)) T(t - d) cos_tilt + c v_d`` on v_d (n,)
    m/s NED down, the thrust command T (n,) normalised and cos(roll) cos(pitch) (n,); V
    (n,) in volts when known (V_ref its median); the thrust's delay d (up to
    MAX_THRUST_DELAY_S) the one that fits best. Hover thrust g / k; its change per
    volt -beta g / k."""
    a_d = derivative(smooth(v_d_m_s, dt_s), dt_s)
    vd = smooth(v_d_m_s, dt_s)
    use = _edges_out(mask, dt_s) & np.isfinite(a_d)
    with_volts = voltage_v is not None and bool(np.all(np.isfinite(voltage_v[use]))) and \
        float(np.std(voltage_v[use])) >= MIN_VOLTAGE_SPREAD_V
    v_ref = float(np.median(voltage_v[use])) if with_volts and voltage_v is not None else None
    y = GRAVITY_M_S2 - a_d[use]

    def problem(d: int) -> tuple[int, FloatArray, FloatArray]:
        tz = smooth(delayed(thrust_norm, d) * tilt_cos, dt_s)
        cols = [tz[use], vd[use]]
        if v_ref is not None and voltage_v is not None:
            cols.append(smooth(voltage_v - v_ref, dt_s)[use] * tz[use])
        return d, np.stack(cols, axis=1), y

    d, fit = best_delay_fit(
        (problem(d) for d in range(round(MAX_THRUST_DELAY_S / dt_s) + 1)), dt_s)

    def hover(b: FloatArray) -> float:
        return GRAVITY_M_S2 / float(b[0]) if b[0] > 0 else math.nan

    per_volt = None
    if v_ref is not None:
        per_volt = fit.estimate(
            lambda b: -GRAVITY_M_S2 * float(b[2]) / float(b[0]) ** 2 if b[0] > 0 else math.nan)
    return Vertical(fit.estimate(hover), per_volt, v_ref,
                    fit.estimate(lambda b: float(b[1])), d * dt_s, fit)


@dataclass(frozen=True)
class Horizontal:
    """Linear drag per unit mass along the heading frame's forward and right axes, 1/s,
    and the constant disturbance fitted beside it, m/s^2."""

    drag_per_s: tuple[Estimate, Estimate]
    bias_m_s2: tuple[float, float]
    fits: tuple[LinearFit, LinearFit]


def heading_frame(vec_ned: FloatArray, yaw_rad: FloatArray) -> FloatArray:
    """The horizontal part of vec_ned (n, 3) in the heading frame (forward, right),
    (n, 2): rotated by -yaw about down."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.stack([c * vec_ned[:, 0] + s * vec_ned[:, 1],
                     -s * vec_ned[:, 0] + c * vec_ned[:, 1]], axis=1)


def thrust_acc_ned(k_per_norm: float, thrust_norm: FloatArray,
                   z_body_ned: FloatArray) -> FloatArray:
    """The thrust's acceleration -k T z_b, (n, 3) m/s^2 NED: k (m/s^2 per unit of
    normalised thrust), T (n,), z_b (n, 3) the body's down axis in NED."""
    return -k_per_norm * thrust_norm[:, None] * z_body_ned


def fit_horizontal(v_ned_m_s: FloatArray, thrust_acc: FloatArray, yaw_rad: FloatArray,
                   mask: np.ndarray, dt_s: float) -> Horizontal:
    """Fit, per heading-frame axis, ``a - a_thrust = -c v + b``: v (n, 3) m/s NED, the
    thrust's acceleration (n, 3) m/s^2 NED (``thrust_acc_ned``), yaw (n,) rad."""
    v_h = heading_frame(smooth(v_ned_m_s, dt_s), yaw_rad)
    a_h = derivative(v_h, dt_s)
    t_h = heading_frame(smooth(thrust_acc, dt_s), yaw_rad)
    use = _edges_out(mask, dt_s) & np.all(np.isfinite(a_h), axis=1) & \
        np.all(np.isfinite(t_h), axis=1)
    fits = []
    for axis in range(2):
        x = np.stack([-v_h[use, axis], np.ones(int(use.sum()))], axis=1)
        fits.append(least_squares(x, a_h[use, axis] - t_h[use, axis], dt_s, seed=axis))
    drag = tuple(f.estimate(lambda b: float(b[0])) for f in fits)
    return Horizontal((drag[0], drag[1]), (float(fits[0].beta[1]), float(fits[1].beta[1])),
                      (fits[0], fits[1]))


MAX_LATENCY_S = 0.08
LATENCY_STEP_S = 0.0005


@dataclass(frozen=True)
class Latency:
    """The delay of a position source behind the velocity estimate, s, and the share of
    the position's velocity the delayed estimate explains (R^2)."""

    latency_s: Estimate
    r2: float


def fit_latency(p_ned_m: FloatArray, v_ned_m_s: FloatArray, mask: np.ndarray,
                dt_s: float) -> Latency:
    """The lag L (0..MAX_LATENCY_S, s) for which the horizontal velocity differentiated
    from the position p (n, 3) m NED best matches the velocity estimate v (n, 3) m/s
    NED of L earlier: p(t) is the pose of t - L. The autopilot's velocity estimate is
    driven by its IMU and is current (its EKF's output predictor); a motion-capture
    pose arrives late by its latency. Sub-sample lags by linear interpolation. The
    interval: the lags whose residual sum of squares is within 4 SSE_min / n_eff of the
    least (a profile-likelihood band of 95 %, n_eff the number of BLOCK_S blocks: the
    rows are not independent)."""
    n = len(p_ned_m)
    t = np.arange(n) * dt_s
    v_p = derivative(smooth(p_ned_m[:, :2], dt_s), dt_s)
    v_s = smooth(v_ned_m_s[:, :2], dt_s)
    use = _edges_out(mask, dt_s)
    lags = np.arange(0.0, MAX_LATENCY_S + 1e-12, LATENCY_STEP_S)
    sse = np.empty(len(lags))
    for i, lag in enumerate(lags):
        v_then = np.stack([np.interp(t - lag, t, v_s[:, j]) for j in range(2)], axis=1)
        r = (v_p - v_then)[use]
        sse[i] = float(np.sum(r**2))
    i = int(np.argmin(sse))
    best = float(lags[i])
    if 0 < i < len(lags) - 1:  # a parabola through the minimum and its neighbours
        y0, y1, y2 = sse[i - 1], sse[i], sse[i + 1]
        den = y0 - 2 * y1 + y2
        if den > 0:
            best += 0.5 * (y0 - y2) / den * LATENCY_STEP_S
    blocks = max(1.0, float(use.sum()) * dt_s / BLOCK_S)
    inside = lags[sse <= sse[i] * (1.0 + 4.0 / blocks)]
    total = float(np.sum((v_p[use] - v_p[use].mean(axis=0)) ** 2))
    r2 = 1.0 - sse[i] / total if total > 0 else math.nan
    return Latency(Estimate(best, float(inside.min()), float(inside.max())), r2)
