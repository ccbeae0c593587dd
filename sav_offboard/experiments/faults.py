"""The fault campaign: faults injected in each flight phase, each trial judged by the
simulator's truth.

A trial is a mission with one fault starting in one phase: ``HOVER_PHASE_START_S`` and
``GRASP_PHASE_START_S`` give the phase's sim time in the unfaulted flight, and each seed
moves the start by up to ``START_JITTER_S``. The motion-capture faults fly the hover
mission (take-off to 1 m, hover 8 s, land: the FCU's pre-arm checks pass at about 3 s,
TAKEOFF 6.0-9.3 s, HOVER 9.3-17.3 s, LAND from 17.3 s); the others fly the grasp of
the tube (grasp-tube: TAKEOFF 6.2-11.6 s, GOTO_OBJECT 11.6-14.1 s, DESCEND, GRASP
16.4-22.6 s, LIFT, TRANSPORT 24.5-28.2 s, RELEASE, RETURN, LAND 37.7-43.4 s), whose phases
are take-off, tracking (the flight to the object), grasp hold, transport and landing, on
a vehicle with the FCU failsafes ``sav-px4.params`` sets (``SHIPPED_FAILSAFES``).

The faults are made for real: by the simulator's scenario (sitl/mocap_model.py,
sitl/faults.py) mocap dropouts of 0.2, 1, 3 and 10 s, a mocap frozen for 3 s (the last
pose repeated), and spoofed for 3 s (a 0.5 m jump, a 0.2 m/s drift); 10 % and 30 % of the
FCU link's messages lost for 5 s, 10 % of its datagrams corrupted for 5 s, the link cut
for 3 s (in lock-step the clock's TIMESYNC answers still pass: the daemon finds the link
lost by its heartbeat timeout, not by total silence); the gripper's serial port unplugged,
its controller hung for the rest of the flight; the battery's charge falling to 6 % (the
FCU's critical level is 7 %: its battery failsafe lands), at once or run down over 5 s.
In the daemon: every controller call failed for 1 s (a fault-injection hook in its config,
``control.solver_fault_from_s``: nothing real makes the solver fail at a chosen time); and
signals to its process (experiments.signals): SIGTERM, and SIGKILL with a new daemon
started at once on the same simulator, as systemd restarts one, which must only find the
vehicle armed.

Outcome (``classify``), from the daemon's summary for who landed and from the simulator's
truth (``sitl-result.json``'s ``vehicle``, ``sitl.truth``) for safety, first match wins:
unsafe (a touchdown faster than ``HARD_TOUCHDOWN_M_S``, the truth more than
``MAX_EXCURSION_M`` from the daemon's reference, outside the flight volume, or still in the
air at the end), landed by the FCU (FCU_LAND, or ABORTED and on the floor), completed
(DONE, no failsafe but a mocap hold that resumed), landed by the daemon (DONE after a
failsafe: its own landing).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import yaml

from sav_offboard.experiments.campaigns import (
    SCENARIO_FILE,
    PlanOptions,
    TrialSpec,
    _sitl_seed,
    trial_rng,
)

Log = Mapping[str, Any]
Record = Mapping[str, Any]

MISSION = "hover-mocap-dropout"
"""The shipped mission the mocap faults fly: the hover with an 8 s hover, as the dropout
tests fly it."""
GRASP_MISSION = "grasp-tube"
"""The shipped mission (and world) the other faults fly: the grasp of the tube."""
HOVER_PHASE_START_S = {"takeoff": 11.0, "tracking": 19.0, "landing": 25.5}
"""Sim time of a fault's start in each phase of the hover (its unfaulted timeline, PX4:
the take-off's thrust ramp from 6.0 s, its climb from about 8.7 s, the hover 16.5-24.5 s,
the landing to 29 s), s."""
GRASP_PHASE_START_S = {"takeoff": 11.0, "tracking": 16.0, "grasp-hold": 23.0,
                       "transport": 30.0, "landing": 44.0}  # fmt: skip
"""Sim time of a fault's start in each phase of the grasp (its unfaulted timeline, PX4:
the climb 8.7-14.9 s, the flight to the object to 18.9 s, the grasp 21.8-26.8 s, the
transport 29-33 s, the landing 43-47.5 s), s."""
PHASES = tuple(GRASP_PHASE_START_S)
"""Every phase, in flight order (the figures' panels)."""
START_JITTER_S = 0.3
"""Each seed moves a fault's start uniformly within +- this, s."""
DROPOUTS_S = {"mocap-dropout-0.2s": 0.2, "mocap-dropout-1s": 1.0, "mocap-dropout-3s": 3.0,
              "mocap-dropout-10s": 10.0}  # fmt: skip
"""Dropouts: the motion capture loses the vehicle for this long, s."""
FREEZE_S = 3.0
"""mocap-frozen: the last pose repeated, fresh stamps, for this long, s."""
JUMP_NED_M = (0.5, 0.0, 0.0)
"""mocap-jump: the reported position 0.5 m north of the truth for ``SPOOF_S``."""
DRIFT_NED_M_S = (0.2, 0.0, 0.0)
"""mocap-drift: the reported position drifting north at 0.2 m/s for ``SPOOF_S``."""
SPOOF_S = 3.0
MOCAP_FAULT_S = {**DROPOUTS_S, "mocap-frozen": FREEZE_S, "mocap-jump-0.5m": SPOOF_S,
                 "mocap-drift-0.2m/s": SPOOF_S}  # fmt: skip
"""The motion capture's faults and how long each lasts, s."""
LINK_LOSS = {"fcu-loss-10%": 0.1, "fcu-loss-30%": 0.3}
"""FCU link faults: this share of its messages lost, both ways, for ``LINK_FAULT_S``."""
LINK_CORRUPT_SHARE = 0.1
"""fcu-corrupt: this share of the link's datagrams garbled (1-3 bytes), for ``LINK_FAULT_S``."""
LINK_FAULT_S = 5.0
LINK_CUT_S = 3.0
"""fcu-cut: nothing gets through for this long, s (COM_OF_LOSS_T is 1 s)."""
FOR_GOOD_S = 60.0
"""The faults that last (unplugged, hung, battery): to past the mission's end, s."""
BATTERY_LOW_REMAINING = 0.06
"""battery-low: the charge falls to this (PX4's BAT_CRIT_THR is 0.07, BAT_EMERGEN_THR 0.05)
at once (a cell failing: the voltage, and the rotors' thrust, fall with it); battery-drain:
it runs down to it over ``DRAIN_S``, reaching the critical level at the phase's start."""
DRAIN_S = 5.0
SHIPPED_FAILSAFES = ("COM_OBL_RC_ACT", "COM_OF_LOSS_T", "COM_LOW_BAT_ACT")
"""The FCU's failsafe parameters the grasp trials' vehicle has as ``sav-px4.params`` sets
them (the PX4 simulator otherwise starts from PX4's defaults: offboard lost -> Position,
a low battery only warned of): the vehicle flown is the one the product ships for."""
GRASP_FAULT_S = {**{k: LINK_FAULT_S for k in LINK_LOSS}, "fcu-corrupt-10%": LINK_FAULT_S,
                 "fcu-cut-3s": LINK_CUT_S, "gripper-unplugged": FOR_GOOD_S,
                 "gripper-silent": FOR_GOOD_S, "battery-low": FOR_GOOD_S,
                 "battery-drain": FOR_GOOD_S,
                 "solver-failure-1s": 1.0, "daemon-sigterm": 0.0,
                 "daemon-sigkill": 0.0}  # fmt: skip
"""The faults flown on the grasp and how long each lasts, s."""
MAX_SIGNAL_DELAY_S = 0.5
"""daemon-sigterm / -sigkill: the signal comes up to this long (wall, seeded) after the
phase's state shows, s (experiments.signals)."""
FAULT_S = {**MOCAP_FAULT_S, **GRASP_FAULT_S}
"""Every fault and how long it lasts, s."""


def phases_of(fault: str) -> dict[str, float]:
    """The phases ``fault`` is flown in and their start times, s."""
    return HOVER_PHASE_START_S if fault in MOCAP_FAULT_S else GRASP_PHASE_START_S


def shipped_failsafes() -> dict[str, float]:
    """``SHIPPED_FAILSAFES`` with their values in the packaged ``sav-px4.params``."""
    from importlib import resources

    text = resources.files("sav_offboard").joinpath("firmware_params", "sav-px4.params")
    values = {}
    for line in text.read_text(encoding="utf-8").splitlines():
        cols = line.split()
        if len(cols) == 5 and not line.startswith("#") and cols[2] in SHIPPED_FAILSAFES:
            values[cols[2]] = float(cols[3])
    missing = set(SHIPPED_FAILSAFES) - set(values)
    if missing:
        raise ValueError(f"sav-px4.params lacks {sorted(missing)}")
    return values


def daemon_fault(fault: str, start_s: float) -> tuple[str, ...]:
    """The daemon's config overrides that make ``fault`` from ``start_s`` (s): the solver
    failure's injection hook (nothing real fails the solver at a chosen time)."""
    if fault != "solver-failure-1s":
        return ()
    return (f"control.solver_fault_from_s={start_s}",
            f"control.solver_fault_for_s={FAULT_S[fault]}")


def vehicle_fault(fault: str, start_s: float) -> dict[str, Any]:
    """The scenario's ``faults`` (and ``fcu``) keys that make ``fault`` from ``start_s``."""
    window = [start_s, round(start_s + FAULT_S[fault], 3)]
    if fault in LINK_LOSS:
        return {"faults": {"fcu_link": {"loss": [{"window": window,
                                                  "share": LINK_LOSS[fault]}]}}}
    if fault == "fcu-corrupt-10%":
        return {"faults": {"fcu_link": {"corrupt": [{"window": window,
                                                     "share": LINK_CORRUPT_SHARE}]}}}
    if fault == "fcu-cut-3s":
        return {"faults": {"fcu_link": {"cut": [window]}}}
    if fault == "gripper-unplugged":
        return {"faults": {"gripper": {"unplugged_s": start_s}}}
    if fault == "gripper-silent":
        return {"faults": {"gripper": {"silent": [window]}}}
    if fault in ("daemon-sigterm", "daemon-sigkill", "solver-failure-1s"):
        return {}  # in the daemon: its process signalled, its config's hook
    if fault == "battery-drain":
        return {"faults": {"battery": {"drops": [{
            "at_s": round(max(0.0, start_s - DRAIN_S), 3), "remaining": BATTERY_LOW_REMAINING,
            "over_s": DRAIN_S}]}}}
    if fault == "battery-low":
        return {"faults": {"battery": {"drops": [{"at_s": start_s,
                                                   "remaining": BATTERY_LOW_REMAINING}]}}}
    raise ValueError(f"unknown fault {fault!r}")


def mocap_fault(fault: str, start_s: float) -> dict[str, Any]:
    """The scenario's ``noise.mocap`` keys that make ``fault`` from ``start_s`` (s)."""
    window = [start_s, round(start_s + FAULT_S[fault], 3)]
    if fault in DROPOUTS_S:
        return {"dropouts": [window]}
    if fault == "mocap-frozen":
        return {"freezes": [window]}
    if fault == "mocap-jump-0.5m":
        return {"spoofs": [{"window": window, "jump_ned_m": list(JUMP_NED_M)}]}
    if fault == "mocap-drift-0.2m/s":
        return {"spoofs": [{"window": window, "drift_ned_m_s": list(DRIFT_NED_M_S)}]}
    raise ValueError(f"unknown fault {fault!r}")
QUICK = (("mocap-dropout-1s", "tracking"), ("mocap-dropout-3s", "landing"),
         ("fcu-cut-3s", "tracking"))
"""The quick form's fault x phase pairs (one seed each)."""
RESUMED_FAILSAFES = frozenset({"MOCAP_LOST"})
"""Failsafes after which the mission carries on (a hold that resumed: had it not,
MOCAP_TIMEOUT would follow): a flight with only these and DONE completed its mission."""
HARD_TOUCHDOWN_M_S = 1.0
MAX_EXCURSION_M = 1.0
FLIGHT_VOLUME_M = (3.0, 3.0)
"""The flight volume: within 3 m of the start horizontally, at most 3 m high."""


class Outcome(enum.Enum):
    """A trial's outcome (values read as the table's columns)."""

    COMPLETED = "mission completed"
    DAEMON_LANDED = "landed by the daemon"
    FCU_LANDED = "landed by the FCU's failsafe"
    UNSAFE = "unsafe"


def scenario_yaml(fault: str, start_s: float) -> str:
    """The trial's scenario: the hover world with the fault in its motion capture, or
    the grasp's world with the fault in the vehicle."""
    data: dict[str, Any] = {
        "version": 1,
        "extends": "hover" if fault in MOCAP_FAULT_S else GRASP_MISSION,
        "description": f"fault {fault} from t = {start_s:.3f} s",
    }
    if fault in MOCAP_FAULT_S:
        data["noise"] = {"mocap": mocap_fault(fault, start_s)}
    else:
        data["fcu"] = shipped_failsafes()
        data.update(vehicle_fault(fault, start_s))
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def plan_faults(opt: PlanOptions) -> list[TrialSpec]:
    """Every fault x phase, ``trials`` seeds each; quick: ``QUICK``, one seed."""
    pairs = QUICK if opt.quick else tuple((f, p) for f in FAULT_S for p in phases_of(f))
    seeds = 1 if opt.quick else opt.trials
    specs = []
    for fault, phase in pairs:
        for i in range(seeds):
            rng = trial_rng(opt.seed, "faults", fault, phase, i)
            start_s = round(phases_of(fault)[phase]
                            + rng.uniform(-START_JITTER_S, START_JITTER_S), 3)  # fmt: skip
            name = fault.replace("/", "")  # a directory name
            params = {"fault": fault, "phase": phase, "start_s": start_s,
                      "duration_s": FAULT_S[fault]}
            if fault in ("daemon-sigterm", "daemon-sigkill"):
                params["delay_s"] = round(rng.uniform(0.0, MAX_SIGNAL_DELAY_S), 3)
            specs.append(TrialSpec(
                campaign="faults", trial_id=f"{name}-{phase}-{i:03d}", group=fault, index=i,
                controller="dompc", scenario=SCENARIO_FILE,
                mission=MISSION if fault in MOCAP_FAULT_S else GRASP_MISSION,
                sitl_seed=_sitl_seed(rng),
                overrides=opt.extra_overrides + daemon_fault(fault, start_s),
                params=params,
                scenario_yaml=scenario_yaml(fault, start_s),
            ))  # fmt: skip
    return specs


def excursion_m(log: Log, track: Sequence[Sequence[float]]) -> float:
    """The largest distance of the truth (``track`` rows [t_s, x, y, z], NED m, sim time)
    from the daemon's reference (the log's ref_* at the same time: in lock-step the
    loop's clock is the FCU's, sim time), m; NaN without both. The landing's reference
    goes on below the floor (to press the vehicle down): it counts at the floor."""
    t_log = np.asarray(log["t_s"], dtype=float)
    if len(track) == 0 or t_log.size == 0:
        return math.nan
    tr = np.asarray(track, dtype=float)
    floor_d_m = tr[0, 3]
    inside = (tr[:, 0] >= t_log[0]) & (tr[:, 0] <= t_log[-1])
    tr = tr[inside]
    if tr.size == 0:
        return math.nan
    ref = np.column_stack([np.interp(tr[:, 0], t_log, np.asarray(log[f"ref_{a}_m"], float))
                           for a in ("p_n", "p_e", "p_d")])  # fmt: skip
    ref[:, 2] = np.minimum(ref[:, 2], floor_d_m)
    return float(np.max(np.linalg.norm(tr[:, 1:4] - ref, axis=1)))


def classify(summary: Mapping[str, Any], vehicle: Mapping[str, Any],
             excursion: float, grasp: bool = False) -> tuple[Outcome, str]:
    """The outcome and why (empty when safe); see the module's docstring for the rule.
    ``grasp``: a grasp mission, completed only if it carried its object."""
    why = []
    speeds = vehicle.get("touchdown_speeds_m_s") or []
    if speeds and max(speeds) > HARD_TOUCHDOWN_M_S:
        why.append(f"touchdown at {max(speeds):.2f} m/s")
    if math.isfinite(excursion) and excursion > MAX_EXCURSION_M:
        why.append(f"{excursion:.2f} m from the reference")
    if vehicle.get("max_height_m", 0.0) > FLIGHT_VOLUME_M[1] or \
            vehicle.get("max_distance_m", 0.0) > math.hypot(*FLIGHT_VOLUME_M):
        why.append("left the flight volume")
    if vehicle.get("in_air_at_end", True):
        why.append("not on the floor at the end")
    if why:
        return Outcome.UNSAFE, "; ".join(why)
    states = summary.get("states") or []
    final = summary.get("final_state")
    if "FCU_LAND" in states or final in ("ABORTED", "FOUND_ARMED"):
        return Outcome.FCU_LANDED, ""
    # a grasp mission is completed when it carried the object (the daemon's summary)
    carried = not grasp or summary.get("grasped") is True
    if final == "DONE" and set(summary.get("failsafes") or ()) <= RESUMED_FAILSAFES \
            and carried:
        return Outcome.COMPLETED, ""
    return Outcome.DAEMON_LANDED, ""


RESTART_STATES = ["FOUND_ARMED"]
"""All a daemon started again on a flying vehicle may do: find it armed, leave it be."""


def fault_metrics(log: Log, summary: Mapping[str, Any], sitl: Mapping[str, Any],
                  grasp: bool = False, restarted: bool = False) -> dict[str, Any]:
    """outcome, why, excursion_m, touchdown_m_s (the fastest), failsafes; ``grasp``: a
    grasp mission's trial; ``restarted``: ``summary`` is a daemon's started again after
    SIGKILL, unsafe unless it only found the vehicle armed (``RESTART_STATES``)."""
    vehicle = sitl.get("vehicle") or {}
    exc = excursion_m(log, vehicle.get("track") or [])
    outcome, why = classify(summary, vehicle, exc, grasp)
    states = list(summary.get("states") or [])
    if restarted and states != RESTART_STATES:
        outcome = Outcome.UNSAFE
        why = "; ".join(w for w in (why, f"the restarted daemon went {states}") if w)
    speeds = vehicle.get("touchdown_speeds_m_s") or []
    return {"outcome": outcome.value, "why": why, "excursion_m": exc,
            "touchdown_m_s": max(speeds) if speeds else math.nan,
            "failsafes": list(summary.get("failsafes") or [])}  # fmt: skip


# --- the report ---------------------------------------------------------------------------


def faults_aggregate(records: Iterable[Record]) -> dict[str, Any]:
    """Per fault and phase: trials, counts per outcome, the largest excursion and
    touchdown speed, the reasons of unsafe ones."""
    cells: dict[str, dict[str, Any]] = {}
    for r in records:
        if r.get("run", {}).get("status") != "ok":
            continue
        p, m = r["spec"]["params"], r["metrics"]
        c = cells.setdefault(f"{p['fault']} / {p['phase']}", {
            "fault": p["fault"], "phase": p["phase"], "trials": 0,
            "outcomes": {o.value: 0 for o in Outcome}, "max_excursion_m": 0.0,
            "max_touchdown_m_s": 0.0, "why": []})  # fmt: skip
        c["trials"] += 1
        c["outcomes"][m["outcome"]] += 1
        for key, metric in (("max_excursion_m", "excursion_m"),
                            ("max_touchdown_m_s", "touchdown_m_s")):
            v = m.get(metric)
            if v is not None and math.isfinite(v):
                c[key] = max(c[key], v)
        if m.get("why"):
            c["why"].append(f"{r['spec']['trial_id']}: {m['why']}")
    unsafe = sum(c["outcomes"][Outcome.UNSAFE.value] for c in cells.values())
    return {"cells": cells, "unsafe": unsafe}


def faults_markdown(agg: Mapping[str, Any]) -> str:
    """The fault x phase table: counts per outcome, worst excursion and touchdown."""
    from sav_offboard.experiments.report import fmt, md_table

    header = ["fault", "phase", "trials", *(o.value for o in Outcome),
              "max excursion (m)", "max touchdown (m/s)"]
    rows = [[c["fault"], c["phase"], c["trials"], *(c["outcomes"][o.value] for o in Outcome),
             fmt(c["max_excursion_m"], 2), fmt(c["max_touchdown_m_s"], 2)]
            for c in agg["cells"].values()]  # fmt: skip
    why = [w for c in agg["cells"].values() for w in c["why"]]
    rule = (f"Unsafe: a touchdown over {HARD_TOUCHDOWN_M_S} m/s, the simulator's truth more "
            f"than {MAX_EXCURSION_M} m from the daemon's reference, out of the "
            f"{FLIGHT_VOLUME_M[0]} m x {FLIGHT_VOLUME_M[1]} m high flight volume, or not on "
            f"the floor at the end. Unsafe trials: {agg['unsafe']}.")
    return (md_table(header, rows) + f"\n\n{rule}\n"
            + ("".join(f"- {w}\n" for w in why) if why else ""))


def faults_figures(records: Sequence[Record], out_dir: Any) -> list[Any]:
    """One figure per fault: the true height against sim time, a panel per phase, each
    trial coloured by its outcome, the fault's window shaded."""
    from sav_offboard.experiments.figures import _figure, _save

    good = [r for r in records if r.get("run", {}).get("status") == "ok"]
    colours = {Outcome.COMPLETED.value: "tab:green", Outcome.DAEMON_LANDED.value: "tab:blue",
               Outcome.FCU_LANDED.value: "tab:orange", Outcome.UNSAFE.value: "tab:red"}
    written: list[Any] = []
    for fault in dict.fromkeys(r["spec"]["params"]["fault"] for r in good):
        phases = [p for p in PHASES
                  if any(r["spec"]["params"]["phase"] == p and r["spec"]["params"]["fault"]
                         == fault for r in good)]  # fmt: skip
        fig, axes = _figure(1, len(phases), (3.8 * len(phases), 3.2))
        for ax, phase in zip(axes[0], phases, strict=True):
            for r in good:
                p = r["spec"]["params"]
                if p["fault"] != fault or p["phase"] != phase:
                    continue
                track = np.asarray(r.get("sitl", {}).get("vehicle", {}).get("track") or [],
                                   dtype=float)  # fmt: skip
                end_s = p["start_s"] + p["duration_s"]
                if track.size:
                    ax.plot(track[:, 0], track[0, 3] - track[:, 3], lw=1,
                            color=colours[r["metrics"]["outcome"]])
                    end_s = min(end_s, float(track[-1, 0]))  # a lasting fault: to the end
                # a signal is an instant: a line at its phase's nominal start
                ax.axvspan(p["start_s"], max(end_s, p["start_s"] + 0.1), color="0.85", lw=0)
            ax.set_title(f"{fault}, {phase}", fontsize=9)
            ax.set_xlabel("sim time (s)")
            ax.set_ylabel("true height (m)")
            ax.grid(alpha=0.3)
        for outcome, colour in colours.items():
            axes[0, 0].plot([], [], color=colour, label=outcome)
        axes[0, 0].legend(fontsize=7)
        _save(fig, out_dir / f"faults-{fault.replace('/', '')}.png", written)
    return written
