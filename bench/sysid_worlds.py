"""``sav-offboard sysid`` against the simulator's truth, on three worlds.

    python -m bench.sysid_worlds [--json] [--out DIR]

Each world is circle-257g (a 257 g load carried off-centre, a circle of r 1.8 m at
2 m/s) or a variant of it: ``slow-attitude`` (PX4's MC_ROLL_P and MC_PITCH_P 4 instead
of 6.5) and ``draggy`` (linear drag 1.0 N per m/s on both horizontal axes, a real PX4
SIH's). The real daemon flies one and a half laps (``sav-offboard --sitl --fast``), its
log is identified, and each estimate is put beside its truth:

- hover thrust: the simulator's own (``hover_thrust_track`` of its result file: the
  normalised command that hovers the vehicle as it is, battery and load included);
- horizontal drag: the scenario's ``drag_frd_n_s_m`` over the vehicle's mass with its
  load;
- mocap latency: the scenario's ``noise.mocap.latency_s``;
- roll and pitch time constants: the attitude loop is PX4's (an attitude P controller
  over a rate PID, motors with their own lag), not a first-order lag, so its time
  constant depends on the frequency it is looked at (on the default vehicle the best
  first-order lag is 0.16 s for sines up to 0.5 Hz, 0.17 s at 1 Hz, 0.25 s at 2 Hz).
  Its truth is that of a clean experiment in the band missions fly: 0.3 Hz sines of
  +-5 degrees on each axis at 1 m, a pilot on the simulator's onboard link, no daemon.

One JSON line per world (``--json``), or a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from sav_offboard.sysid.fits import fit_attitude_lag
from sav_offboard.sysid.identify import Identification, identify
from sav_offboard.sysid.series import load_series
from sitl.common.fmath import q_from_euler
from sitl.scenario import load_scenario
from tests.sitl.helpers import AltitudeHold, Pilot, arm_offboard, running_sim

TIMEOUT_S = 300
WORLDS: dict[str, str | None] = {
    "circle-257g": None,
    "slow-attitude": "fcu:\n  MC_ROLL_P: 4.0\n  MC_PITCH_P: 4.0\n",
    "draggy": "vehicle:\n  drag_frd_n_s_m: [1.0, 1.0, 0.3]\n",
}
SINE_HZ = 0.3
SINE_AMPLITUDE_DEG = 5.0


def world_scenario(directory: Path, name: str) -> str:
    """The scenario of world ``name`` (a shipped name, or a file written in directory)."""
    extra = WORLDS[name]
    if extra is None:
        return name
    path = directory / f"{name}.yaml"
    path.write_text(f"version: 1\nextends: circle-257g\ndescription: \"{name}\"\n{extra}")
    return str(path)


def fly(directory: Path, scenario: str) -> tuple[Path, dict[str, Any]]:
    """One and a half laps of circle-257g's circle in ``scenario``; the flight
    directory and the simulator's result. RuntimeError if the flight fails."""
    result = directory / "sitl-result.json"
    summary = directory / "summary.json"
    env = {**os.environ, "SAV_SITL_RESULT_JSON": str(result), "TMPDIR": str(directory)}
    cmd = [sys.executable, "-m", "sav_offboard.cli", "--sitl", "--fast",
           "--scenario", scenario, "--mission", "circle-257g",
           "--set", "mission.reference.circle_laps=1.5",
           "--summary-json", str(summary), "--log-dir", str(directory / "logs")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S,
                          check=False, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"flight failed (exit {proc.returncode}):\n{proc.stdout}{proc.stderr}")
    (flight,) = sorted((directory / "logs").glob("flight-*"))
    return flight, json.loads(result.read_text())


def sine_experiment_tau(scenario: str) -> tuple[float, float]:
    """The roll and pitch time constants (s) of the first-order lags (the NMPC's model)
    that best fit two periods of a SINE_HZ, +-SINE_AMPLITUDE_DEG sine command on each
    axis, flown at 1 m on the simulator alone."""
    with running_sim(scenario=scenario, lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        arm_offboard(p)
        hold = AltitudeHold(-1.0, hover=sim.plant.hover_thrust_norm)
        p.run_until(lambda q: q.t_ms >= 9000, 900, each=hold)
        taus = []
        for axis in range(2):
            angles, cmds = [], []
            for k in range(round(2.0 / SINE_HZ / 0.01)):
                c = math.radians(SINE_AMPLITUDE_DEG) * math.sin(2 * math.pi * SINE_HZ * k * 0.01)
                p.q = q_from_euler(c, 0.0, 0.0) if axis == 0 else q_from_euler(0.0, c, 0.0)
                hold(p)
                p.step()
                att = p.latest["ATTITUDE"]
                angles.append(att.roll if axis == 0 else att.pitch)
                cmds.append(c)
            # angles[k] is read after the step command k flew; command k+1 drives the
            # next step: as in a flight log, where a row's command acts from that row on
            lag = fit_attitude_lag(np.array(angles[:-1]), np.array(cmds[1:]),
                                   np.ones(len(angles) - 1, dtype=bool), 0.01, 0.0)
            taus.append(lag.tau_s.value)
    return taus[0], taus[1]


def truth(scenario: str, result: dict[str, Any]) -> dict[str, float]:
    """The simulator's truth of the values sysid estimates (units as the estimates')."""
    sc = load_scenario(scenario)
    # the load attached from the start (circle-257g's) is carried all flight
    mass_kg = sc.vehicle.mass_kg + sum(e.payload.mass_kg for e in sc.payload_events
                                       if e.payload is not None and e.t_s == 0.0)
    tau_roll, tau_pitch = sine_experiment_tau(scenario)
    return {
        "hover_thrust_norm": float(np.mean([h for _, h in
                                            result["vehicle"]["hover_thrust_track"]])),
        "tau_roll_s": tau_roll, "tau_pitch_s": tau_pitch,
        "drag_forward_per_s": sc.vehicle.drag_frd_n_s_m[0] / mass_kg,
        "drag_right_per_s": sc.vehicle.drag_frd_n_s_m[1] / mass_kg,
        "mocap_latency_s": sc.noise.mocap.latency_s,
    }


def estimates(ident: Identification) -> dict[str, tuple[float, float, float]]:
    """Each estimate as (value, low, high) of its 95 % interval, named as ``truth``'s."""
    def e(x: Any) -> tuple[float, float, float]:
        return (x.value, x.low, x.high)

    assert ident.latency is not None
    return {
        "hover_thrust_norm": e(ident.vertical.hover_thrust_norm),
        "tau_roll_s": e(ident.roll.tau_s), "tau_pitch_s": e(ident.pitch.tau_s),
        "drag_forward_per_s": e(ident.horizontal.drag_per_s[0]),
        "drag_right_per_s": e(ident.horizontal.drag_per_s[1]),
        "mocap_latency_s": e(ident.latency.latency_s),
    }


def run_world(name: str, directory: Path) -> dict[str, Any]:
    """Fly and identify world ``name``; its estimates beside their truth."""
    scenario = world_scenario(directory, name)
    flight, result = fly(directory, scenario)
    ident = identify([load_series(flight)])
    est, tru = estimates(ident), truth(scenario, result)
    return {"world": name, "flight": str(flight), "values": {
        key: {"estimate": est[key][0], "ci95": [est[key][1], est[key][2]], "truth": tru[key],
              "rel_error": (est[key][0] - tru[key]) / tru[key]} for key in tru}}


def main() -> None:
    p = argparse.ArgumentParser(prog="python -m bench.sysid_worlds", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="one JSON line per world")
    p.add_argument("--out", type=Path, default=None, help="keep the flights here")
    args = p.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="sav-sysid-"))
    for name in WORLDS:
        d = out / name
        d.mkdir(parents=True, exist_ok=True)
        row = {"bench": "sysid_worlds", "machine": platform.node(), **run_world(name, d)}
        if args.json:
            print(json.dumps(row), flush=True)
        else:
            print(f"\n{name} ({row['flight']})")
            print("| value | estimate | 95 % interval | truth | error |")
            print("| --- | --- | --- | --- | --- |")
            for key, v in row["values"].items():
                print(f"| {key} | {v['estimate']:.4f} | {v['ci95'][0]:.4f} .. "
                      f"{v['ci95'][1]:.4f} | {v['truth']:.4f} | {100 * v['rel_error']:+.1f} % |")


if __name__ == "__main__":
    main()
