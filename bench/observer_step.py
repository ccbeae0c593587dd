"""Time ``DisturbanceObserver.step`` on realistic inputs.

The inputs come from a seeded point-mass flight around the paper's circle (1.8 m, 2 m/s)
with a constant body disturbance, mocap / FCU / IMU noise, and measurement dropouts
(mocap 5 %, IMU 2 %), all generated before timing so that only ``step`` is measured.

    python -m bench.observer_step [--json] [--steps N] [--seed S]

prints p50 / p99 / max of one step in microseconds (one JSON line with ``--json``).
Interleaved with the steps, a fixed reference workload (twelve 9x9 matrix products) is
timed too: its p99 / p50 shows how much of the observer's tail is the machine's jitter.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import time

import numpy as np

from sav_offboard.control.reference import Circle
from sav_offboard.core_config import ObserverConfig
from sav_offboard.frames import GRAVITY_M_S2, euler_to_quat
from sav_offboard.observer import DisturbanceObserver, Measurement

TARGET_P99_US = 50.0


Inputs = list[tuple[float, np.ndarray, float, Measurement]]


def make_inputs(steps: int, rng: np.random.Generator, cfg: ObserverConfig) -> Inputs:
    """(dt_s, q_ned_frd, thrust_norm, Measurement) per step of a noisy circle flight."""
    dt = cfg.dt_s
    ref = Circle((0.0, 0.0, 0.0), 1.8, 2.0, 1.0, ramp_s=3.0)
    d_frd = np.array([0.2, -0.1, 1.3])
    out = []
    for k in range(steps):
        s = ref.sample(k * dt)
        # attitude that would produce the reference acceleration (small-angle)
        roll = float(np.clip(s.a_ned[1] / GRAVITY_M_S2, -0.5, 0.5))
        pitch = float(np.clip(-s.a_ned[0] / GRAVITY_M_S2, -0.5, 0.5))
        q = euler_to_quat(roll, pitch, 0.0)
        thrust_norm = cfg.hover_thrust_norm * (1.0 + 0.02 * rng.standard_normal())
        t_m = thrust_norm / cfg.hover_thrust_norm * GRAVITY_M_S2
        a_frd = np.array([0.0, 0.0, -t_m]) + d_frd
        p = s.p_ned + rng.normal(0.0, 5e-4, 3)
        v = s.v_ned + rng.normal(0.0, 0.02, 3)
        a = a_frd + rng.normal(0.0, 0.3, 3)
        z = Measurement(
            p_ned=None if rng.random() < 0.05 else p,
            v_ned=v,
            a_frd=None if rng.random() < 0.02 else a,
        )
        out.append((dt, q, thrust_norm, z))
    return out


def run(steps: int, seed: int) -> dict[str, object]:
    """Time ``steps`` observer steps; return the result record."""
    cfg = ObserverConfig()
    rng = np.random.default_rng(seed)
    inputs = make_inputs(steps, rng, cfg)
    obs = DisturbanceObserver(cfg)
    obs.reset(np.array([1.8, 0.0, -1.0]), np.zeros(3))
    for dt, q, thr, z in inputs[:500]:  # warm-up
        obs.step(dt, q, thr, z)
    obs.reset(np.array([1.8, 0.0, -1.0]), np.zeros(3))
    times_ns = np.empty(steps, dtype=np.int64)
    ref_ns = np.empty(steps, dtype=np.int64)
    m = np.eye(9) + 0.01
    clock = time.perf_counter_ns
    gc.collect()
    for i, (dt, q, thr, z) in enumerate(inputs):
        t0 = clock()
        obs.step(dt, q, thr, z)
        t1 = clock()
        for _ in range(12):
            m @ m
        t2 = clock()
        times_ns[i] = t1 - t0
        ref_ns[i] = t2 - t1
    us = times_ns / 1000.0
    ref_us = ref_ns / 1000.0
    return {
        "bench": "observer_step",
        "machine": platform.node(),
        "arch": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "steps": steps,
        "p50_us": round(float(np.percentile(us, 50)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
        "max_us": round(float(us.max()), 2),
        "target_p99_us": TARGET_P99_US,
        "ref_workload_p50_us": round(float(np.percentile(ref_us, 50)), 2),
        "ref_workload_p99_us": round(float(np.percentile(ref_us, 99)), 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    res = run(max(args.steps, 1), args.seed)
    if args.json:
        print(json.dumps(res))
    else:
        print(
            f"observer step on {res['machine']} ({res['arch']}), {res['steps']} steps: "
            f"p50 {res['p50_us']} us, p99 {res['p99_us']} us, max {res['max_us']} us "
            f"(target p99 <= {TARGET_P99_US} us); reference workload p50 "
            f"{res['ref_workload_p50_us']} us, p99 {res['ref_workload_p99_us']} us"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
