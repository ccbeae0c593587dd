"""How fast the whole simulator runs with MAVLink on: sim seconds per wall second.

    python -m bench.sim_speed --json [--sim-seconds 20]

Two cases, each with every socket live and every message encoded and decoded:
- ``free``: the sim free-running as fast as it can (no lock-step), streams at PX4's
  default rates on the onboard and ground-station links and mocap at its rate, all to a
  reader process that decodes everything with pymavlink (and, at 3.5 s, arms and sends
  NAV_TAKEOFF, so the vehicle flies to 2.5 m and holds there on the FCU's control).
- ``lockstep``: a pilot process flies an offboard altitude hold, one SET_ATTITUDE_TARGET
  per 10 ms control step, decoding all telemetry (the deterministic test setup).

One JSON line per case: the overall ratio and p50/p99/max of the wall time taken by
each simulated second (as sim-s per wall-s), plus the machine. Also the simulator
process's CPU time per simulated second (``sim_cpu_ms_per_sim_s``: what the simulator
itself costs, less sensitive than wall time to other work on a shared machine) and the
1-minute load average when the case started (``load_avg_1m``: 2 or more on 2 cores
means the wall-time figures are shared with someone else).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import socket
import threading
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")


def _reader(ports_q: Any, stop: Any, count_q: Any) -> None:
    """Decode everything that arrives on three sockets until ``stop`` is set; once the
    estimator is ready, arm and take off (so the plant flies: its expensive case)."""
    import selectors

    from pymavlink.dialects.v20 import common as mav

    sel = selectors.DefaultSelector()
    socks = []
    for _ in range(3):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        socks.append(s)
    ports_q.put([s.getsockname()[1] for s in socks])
    dec = mav.MAVLink(None)
    dec.robust_parsing = True
    enc = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    n = 0
    sent = 0
    while not stop.is_set():
        for key, _ in sel.select(0.05):
            sock = key.fileobj
            while True:
                try:
                    data, addr = sock.recvfrom(65535)  # type: ignore[union-attr]
                except BlockingIOError:
                    break
                for m in dec.parse_buffer(data) or []:
                    n += 1
                    if (sock is socks[0] and m.get_type() == "ATTITUDE"
                            and m.time_boot_ms >= 3500 and sent < 2):
                        cmd = (400, 1.0, 0.0) if sent == 0 else (22, 0.0, float("nan"))
                        msg = mav.MAVLink_command_long_message(
                            1, 1, cmd[0], 0, cmd[1], 0, 0, 0, 0, 0, cmd[2])
                        sock.sendto(bytes(msg.pack(enc)), addr)
                        enc.seq += 1
                        sent += 1
    count_q.put(n)


def _pilot(port_q: Any, result_q: Any, sim_seconds: float) -> None:
    """A lock-step offboard client: OFFBOARD, arm, altitude hold at 1 m."""
    from pymavlink.dialects.v20 import common as mav

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(10.0)
    port_q.put(s.getsockname()[1])
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    dec = mav.MAVLink(None)
    dec.robust_parsing = True
    peer: Any = None
    z = vz = 0.0
    integral = 0.0
    t_ms = -1
    n = 0

    def send(msg: Any) -> None:
        s.sendto(bytes(msg.pack(enc)), peer)
        enc.seq = (enc.seq + 1) % 256

    while t_ms < sim_seconds * 1000:
        data, addr = s.recvfrom(65535)
        peer = peer or addr
        for m in dec.parse_buffer(data) or []:
            n += 1
            kind = m.get_type()
            if kind == "LOCAL_POSITION_NED":
                z, vz = m.z, m.vz
            if kind != "ATTITUDE" or m.time_boot_ms <= t_ms:
                continue
            t_ms = m.time_boot_ms
            if t_ms == 500:
                send(mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
            if t_ms == 3500:
                send(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            err = z + 1.0
            integral = max(-3.0, min(3.0, integral + err * 0.01))
            thrust = 0.5 + 0.12 * err + 0.06 * integral + 0.15 * vz if t_ms > 3500 else 0.0
            send(mav.MAVLink_set_attitude_target_message(
                0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, max(0.0, min(1.0, thrust))))
    result_q.put((n, z))


def _sample(sim: Any, stop: threading.Event, out: list[tuple[float, float]]) -> None:
    while not stop.is_set():
        out.append((time.perf_counter(), sim.t_s))
        time.sleep(0.005)


def _summary(case: str, samples: list[tuple[float, float]], extra: dict[str, Any]
             ) -> dict[str, Any]:
    import numpy as np

    walls, sims = np.array([s[0] for s in samples]), np.array([s[1] for s in samples])
    per_second = []
    for k in range(1, int(sims[-1])):
        w0 = float(np.interp(k - 1, sims, walls))
        w1 = float(np.interp(k, sims, walls))
        if w1 > w0:
            per_second.append(1.0 / (w1 - w0))
    ratio = (sims[-1] - sims[0]) / (walls[-1] - walls[0])
    rates = np.array(per_second)
    return {
        "bench": "sim_speed",
        "case": case,
        "sim_s": round(float(sims[-1]), 3),
        "sim_s_per_wall_s": round(float(ratio), 2),
        "p50_sim_s_per_wall_s": round(float(np.percentile(rates, 50)), 2),
        "p99_sim_s_per_wall_s": round(float(np.percentile(rates, 1)), 2),
        "max_sim_s_per_wall_s": round(float(rates.max()), 2),
        "note": "p99 is the slowest 1 % of simulated seconds (lower is worse)",
        "machine": f"{platform.node()} {platform.machine()}",
        "python": platform.python_version(),
        **extra,
    }


def run_free(sim_seconds: float) -> dict[str, Any]:
    from sitl.scenario import load_scenario
    from sitl.sim import SimConfig, Simulator

    ctx = mp.get_context("spawn")
    ports_q, count_q, stop = ctx.Queue(), ctx.Queue(), ctx.Event()
    reader = ctx.Process(target=_reader, args=(ports_q, stop, count_q))
    reader.start()
    p_onb, p_gcs, p_moc = ports_q.get(timeout=30)
    cfg = SimConfig(onboard_port=0, gcs_port=0, mocap_port=0,
                    onboard_target=("127.0.0.1", p_onb), gcs_target=("127.0.0.1", p_gcs),
                    mocap_target=("127.0.0.1", p_moc), gripper=False, speed=1e6,
                    duration_s=sim_seconds)
    sim = Simulator(load_scenario("default"), cfg)
    samples: list[tuple[float, float]] = []
    done = threading.Event()
    th = threading.Thread(target=_sample, args=(sim, done, samples), daemon=True)
    load = os.getloadavg()[0]
    th.start()
    cpu0 = time.process_time()
    sim.run()
    cpu = time.process_time() - cpu0
    samples.append((time.perf_counter(), sim.t_s))
    done.set()
    th.join()
    time.sleep(0.3)
    stop.set()
    decoded = count_q.get(timeout=30)
    reader.join(10)
    return _summary("free", samples, {"sim_cpu_ms_per_sim_s": round(cpu / sim.t_s * 1e3, 2),
                                      "load_avg_1m": round(load, 2),
                                      "final_z_m": round(float(sim.plant.state.p_ned[2]), 3),
                                      "messages_out": sim.stats.messages_out,
                                      "mocap_out": sim.stats.mocap_out,
                                      "decoded_by_reader": decoded})


def run_lockstep(sim_seconds: float) -> dict[str, Any]:
    from sitl.scenario import load_scenario
    from sitl.sim import SimConfig, Simulator

    ctx = mp.get_context("spawn")
    port_q, result_q = ctx.Queue(), ctx.Queue()
    pilot = ctx.Process(target=_pilot, args=(port_q, result_q, sim_seconds))
    pilot.start()
    port = port_q.get(timeout=30)
    cfg = SimConfig(onboard_port=0, gcs_port=0, mocap_port=0,
                    onboard_target=("127.0.0.1", port), gcs_target=None, mocap_target=None,
                    gripper=False, lockstep=True, duration_s=sim_seconds + 0.05)
    sim = Simulator(load_scenario("default"), cfg)
    samples: list[tuple[float, float]] = []
    done = threading.Event()
    th = threading.Thread(target=_sample, args=(sim, done, samples), daemon=True)
    load = os.getloadavg()[0]
    cpu0 = time.process_time()  # this thread only waits: the CPU time is the simulator's
    sim.start()
    th.start()
    decoded, z = result_q.get(timeout=600)
    cpu = time.process_time() - cpu0
    samples.append((time.perf_counter(), sim.t_s))
    done.set()
    th.join()
    sim.stop()
    pilot.join(10)
    return _summary("lockstep", samples, {"sim_cpu_ms_per_sim_s": round(cpu / sim.t_s * 1e3, 2),
                                          "load_avg_1m": round(load, 2),
                                          "messages_out": sim.stats.messages_out,
                                          "decoded_by_pilot": decoded,
                                          "final_z_m": round(float(z), 3)})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="sim seconds per wall second, MAVLink on")
    ap.add_argument("--json", action="store_true", help="one JSON line per case")
    ap.add_argument("--sim-seconds", type=float, default=20.0)
    args = ap.parse_args(argv)
    for fn in (run_free, run_lockstep):
        r = fn(args.sim_seconds)
        if args.json:
            print(json.dumps(r), flush=True)
        else:
            print(f"{r['case']:9s} {r['sim_s_per_wall_s']:6.1f}x real time  "
                  f"(p50 {r['p50_sim_s_per_wall_s']:.1f}x, slowest 1 % "
                  f"{r['p99_sim_s_per_wall_s']:.1f}x)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
