"""Each campaign's metrics of one trial, from its log, the daemon's summary and the
simulator's result. Pure: the caller reads the files.

``summary`` is the ``--summary-json`` document of ``sav-offboard``; ``sitl`` the
simulator's ``--result-json`` document (grasp events: t_s, object, outcome attached /
failed / released, reason, probability; final object states: name, p_ned_m, held,
surface). Every metric is a JSON-ready number, bool, string or None (NaN for "none").
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from typing import Any

from sav_offboard.experiments.analysis import (
    Log,
    altitude_response,
    grasp_disturbance,
    state_spans,
    time_to_dropoff_s,
    tracking_error,
)
from sav_offboard.experiments.campaigns import PAPER_MAX_TIME_TO_DROPOFF_S, TrialSpec

RECOVERY_BAND_M = 0.05
"""A payload change is recovered from when the altitude is back within 5 cm of the
reference (and stays there): ten times the DOMPC's hover RMSE, a fifth of the 0.25 m the
paper's payload figure shows as a dip."""
RECOVERY_SETTLE_S = 1.0
"""... for at least this long before the next change, s."""
DROPOFF_RADIUS_M = 0.15
"""An object lying within 15 cm (horizontally) of the drop-off point was delivered: the
vehicle releases it within its 0.15 m arrival tolerance, and it falls from 1 m."""


class SweepFailure(enum.Enum):
    """Why a robustness flight counts as failed; values read as messages."""

    NOT_FINISHED = "mission not finished"
    Z_RMSE = "altitude RMSE over the limit"
    XY_RMSE = "horizontal RMSE over the limit"


def finished(summary: Mapping[str, Any]) -> bool:
    """The mission ran to its end: final state DONE and no failsafe raised."""
    return summary.get("final_state") == "DONE" and not summary.get("failsafes")


def observer_metrics(spec: TrialSpec, log: Log, summary: Mapping[str, Any]) -> dict[str, Any]:
    """Tracking error over the circle itself (state TRAJECTORY), per NED axis."""
    err = tracking_error(log, ["TRAJECTORY"])
    return {**err.as_dict(), "circle_rows": err.rows, "finished": finished(summary)}


def payload_metrics(spec: TrialSpec, log: Log, summary: Mapping[str, Any]) -> dict[str, Any]:
    """Per payload event (``spec.params["events"]``): the altitude's signed peak error
    and recovery time, in the window from the event to the next one (the last: to the
    end of the hover)."""
    hover = state_spans(log, "HOVER")
    hover_end_s = hover[0][1] if hover else math.nan
    events = spec.params["events"]
    out = []
    for k, e in enumerate(events):
        t_end = events[k + 1]["t_s"] if k + 1 < len(events) else hover_end_s
        inside = math.isfinite(hover_end_s) and e["t_s"] < hover_end_s
        if inside:
            r = altitude_response(log, e["t_s"], min(t_end, hover_end_s), RECOVERY_BAND_M,
                                  RECOVERY_SETTLE_S)
            peak, rec = r.peak_dev_m, r.recovery_s
        else:
            peak = rec = math.nan
        out.append({"name": e["name"], "action": e["action"], "t_s": e["t_s"],
                    "in_flight": inside, "peak_dev_m": peak, "recovery_s": rec})  # fmt: skip
    err = tracking_error(log, ["HOVER"])
    return {"events": out, **err.as_dict(), "finished": finished(summary)}


def grasp_metrics(
    spec: TrialSpec, log: Log, summary: Mapping[str, Any], sitl: Mapping[str, Any]
) -> dict[str, Any]:
    """Success by the simulator (the object was held when the gripper opened, and lies
    at the drop-off) and by the daemon (``grasped``); time to the drop-off; d_W z."""
    name = spec.params["object"]
    events = [e for e in sitl.get("events", []) if e.get("object") == name]
    attempts = [e for e in sitl.get("events", []) if e.get("outcome") in ("attached", "failed")]
    attached = any(e["outcome"] == "attached" for e in events)
    released = any(e["outcome"] == "released" for e in events)
    obj = next((o for o in sitl.get("objects", []) if o.get("name") == name), None)
    dn, de = spec.params["dropoff_ne_m"]
    if obj is not None and not obj.get("held", True):
        miss_m = math.hypot(obj["p_ned_m"][0] - dn, obj["p_ned_m"][1] - de)
    else:
        miss_m = math.nan
    delivered = released and miss_m <= DROPOFF_RADIUS_M
    grasped = bool(summary.get("grasped", False))
    failures = [e["reason"] for e in attempts if e.get("outcome") == "failed"]
    t_drop = time_to_dropoff_s(log)
    d = grasp_disturbance(log)
    return {
        "success": delivered and grasped,
        "sitl_attached": attached,
        "sitl_delivered": delivered,
        "grasped": grasped,
        "agree": delivered == grasped,
        "attempts": len(attempts),
        "attach_probability": attempts[0]["probability"] if attempts else math.nan,
        "failure": ",".join(str(f) for f in failures) or None,
        "failsafes": ",".join(summary.get("failsafes", [])) or None,
        "dropoff_miss_m": miss_m,
        "time_to_dropoff_s": t_drop,
        "within_paper_time": bool(t_drop < PAPER_MAX_TIME_TO_DROPOFF_S),
        "d_wz_baseline_m_s2": d.baseline_m_s2,
        "d_wz_held_m_s2": d.held_m_s2,
        "d_wz_rise_m_s2": d.rise_m_s2,
        "expected_d_wz_m_s2": spec.params["expected_d_wz_m_s2"],
        "steady_d_wz_m_s2": spec.params["steady_d_wz_m_s2"],
        "finished": finished(summary),
    }


def robustness_metrics(
    spec: TrialSpec, log: Log, summary: Mapping[str, Any]
) -> dict[str, Any]:
    """Tracking over the circle, and whether the flight failed (and why): see
    campaigns.FAIL_* for the rule."""
    err = tracking_error(log, ["TRAJECTORY"])
    why = []
    if not finished(summary) or err.rows == 0:
        why.append(SweepFailure.NOT_FINISHED)
    if not err.rmse_m[2] <= spec.params["fail_z_rmse_m"]:  # NaN fails too
        why.append(SweepFailure.Z_RMSE)
    if not err.rmse_xy_m <= spec.params["fail_xy_rmse_m"]:
        why.append(SweepFailure.XY_RMSE)
    return {**err.as_dict(), "circle_rows": err.rows, "finished": finished(summary),
            "failed": bool(why), "why": ", ".join(w.value for w in why) or None}  # fmt: skip


def trial_metrics(
    spec: TrialSpec, log: Log, summary: Mapping[str, Any], sitl: Mapping[str, Any]
) -> dict[str, Any]:
    """The metrics of ``spec.campaign`` for one flown trial."""
    if spec.campaign == "observer":
        return observer_metrics(spec, log, summary)
    if spec.campaign == "payload":
        return payload_metrics(spec, log, summary)
    if spec.campaign == "grasp":
        return grasp_metrics(spec, log, summary, sitl)
    if spec.campaign == "robustness":
        return robustness_metrics(spec, log, summary)
    if spec.campaign == "faults":
        from sav_offboard.experiments.faults import fault_metrics

        return fault_metrics(log, summary, sitl, grasp=spec.mission == "grasp-tube",
                             restarted=spec.params.get("fault") == "daemon-sigkill")
    raise ValueError(f"no metrics for campaign {spec.campaign!r}")
