"""The experiment campaigns end to end: ``sav-offboard experiment NAME`` as a subprocess,
flying real daemon + SITL flights, in short versions (``--quick``, ``--trials 1``).

The flights are flown once for the module (two campaign commands at a time) and every
test reads what they left: files, tables, per-trial records, checked against the
trials' own summary and the simulator's result files. The robustness check is flown
twice with the same seed, once on a local process pool and once on a local Dask cluster
(two worker processes), so the Dask path and the determinism of the per-trial
parameters are checked on the same flights.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from sav_offboard.experiments.campaigns import payload_events
from sav_offboard.frames import GRAVITY_M_S2

pytestmark = pytest.mark.integration

SEED = 4
TIMEOUT_S = 400


@dataclass
class Run:
    """One campaign command: its output directory, exit code and output."""

    name: str
    out: Path
    exit_code: int
    output: str

    def aggregate(self) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((self.out / f"{self.name}.json").read_text())
        return doc

    def records(self) -> list[dict[str, Any]]:
        paths = sorted((self.out / "trials" / self.name).glob("*/trial.json"))
        return [json.loads(p.read_text()) for p in paths]


def experiment(name: str, out: Path, *args: str) -> Run:
    cmd = [sys.executable, "-m", "sav_offboard.cli", "experiment", name, "--seed", str(SEED),
           "--out", str(out), *args]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    return Run(name, out, proc.returncode, proc.stdout + proc.stderr)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Run]:
    from distributed import LocalCluster

    root = tmp_path_factory.mktemp("experiments")
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)  # fmt: skip
    jobs: dict[str, tuple[str, Path, list[str]]] = {
        "grasp": ("grasp", root / "local", ["--trials", "1", "--jobs", "1"]),
        "observer": ("observer", root / "local", ["--quick", "--trials", "1", "--jobs", "1"]),
        "payload": ("payload", root / "local", ["--quick", "--jobs", "1"]),
        "robustness": ("robustness", root / "local", ["--quick", "--jobs", "2"]),
        "faults": ("faults", root / "local", ["--quick", "--jobs", "1"]),
        "robustness-dask": ("robustness", root / "dask",
                            ["--quick", "--scheduler", cluster.scheduler_address]),
    }  # fmt: skip
    try:
        # two campaign commands at a time: at most three flights share the two cores
        with ThreadPoolExecutor(2) as pool:
            futures = {k: pool.submit(experiment, name, out, *args)
                       for k, (name, out, args) in jobs.items()}
            return {k: f.result() for k, f in futures.items()}
    finally:
        cluster.close()


def test_every_campaign_flew_every_trial_and_wrote_its_files(runs: dict[str, Run]) -> None:
    expected = {"grasp": 3, "observer": 3, "payload": 1, "robustness": 2, "robustness-dask": 2,
                "faults": 3}
    for key, run in runs.items():
        assert run.exit_code == 0, run.output
        for ext in ("csv", "json", "md"):
            assert (run.out / f"{run.name}.{ext}").stat().st_size > 100
        assert list(run.out.glob(f"{run.name}-*.png"))
        records = run.records()
        assert len(records) == expected[key]
        assert all(r["run"]["status"] == "ok" for r in records), run.output
        assert run.aggregate()["trials"] == expected[key]
        with open(run.out / f"{run.name}.csv") as f:
            rows = list(csv.DictReader(f))
        per_trial = 4 if run.name == "payload" else 1
        assert len(rows) == expected[key] * per_trial
        # progress: one plain line per finished trial (not a terminal)
        assert run.output.count(f"/{expected[key]}] ") == expected[key]
        for png in run.out.glob("*.png"):
            assert 5_000 < png.stat().st_size < 200_000


def test_observer_dompc_holds_altitude_the_nmpc_sags_pid_lags(runs: dict[str, Run]) -> None:
    per = runs["observer"].aggregate()["aggregate"]["controllers"]
    d, n, p = per["dompc"], per["nmpc"], per["pid"]
    assert d["rmse_z_m"] < n["rmse_z_m"]
    assert d["rmse_z_m"] < 0.05 and n["rmse_z_m"] > 0.3  # the unknown 257 g
    assert d["rmse_x_m"] < p["rmse_x_m"] and d["rmse_y_m"] < p["rmse_y_m"]
    for r in runs["observer"].records():
        m = r["metrics"]
        assert m["finished"] and m["circle_rows"] > 500
        # over the circle alone the errors are below the flight's largest of any phase
        # (the log's 6 decimals against the summary's full precision)
        assert m["max_z_m"] <= r["summary"]["max_err_m"]["z"] + 1e-6


def test_grasp_success_is_what_the_simulator_and_the_daemon_say(runs: dict[str, Run]) -> None:
    records = runs["grasp"].records()
    assert sorted(r["spec"]["group"] for r in records) == ["bottle", "sphere", "tube"]
    for r in records:
        spec, m = r["spec"], r["metrics"]
        tdir = Path(r["run"]["log_dir"]).parent.parent
        assert (tdir / "scenario.yaml").read_text() == spec["scenario_yaml"]
        sitl = json.loads((tdir / "sitl-result.json").read_text())
        summary = json.loads((tdir / "summary.json").read_text())
        assert sitl["seed"] == spec["sitl_seed"]  # the trial's simulator seed was used
        name = spec["params"]["object"]
        released = any(e["object"] == name and e["outcome"] == "released"
                       for e in sitl["events"])  # fmt: skip
        (obj,) = [o for o in sitl["objects"] if o["name"] == name]
        dn, de = spec["params"]["dropoff_ne_m"]
        at_dropoff = math.hypot(obj["p_ned_m"][0] - dn, obj["p_ned_m"][1] - de) < 0.15
        assert m["sitl_delivered"] == (released and at_dropoff and not obj["held"])
        assert m["grasped"] == summary["grasped"]
        assert m["success"] == (m["sitl_delivered"] and summary["grasped"])
        if m["success"]:
            assert 15.0 < m["time_to_dropoff_s"] < 30.0
            # the observer sees the object's weight: near g dm / m
            assert m["d_wz_rise_m_s2"] == pytest.approx(m["steady_d_wz_m_s2"], rel=0.35)
            assert m["steady_d_wz_m_s2"] == pytest.approx(
                GRAVITY_M_S2 * spec["params"]["object_mass_kg"] / 1.002, abs=1e-3)
            states = r["summary"]["states"]
            assert states.index("RELEASE") < states.index("LAND")
            assert "RETURN" not in states  # landed at the drop-off
    objects = runs["grasp"].aggregate()["aggregate"]["objects"]
    assert sum(o["successes"] for o in objects.values()) == sum(
        r["metrics"]["success"] for r in records)


def test_payload_dips_and_recovers_from_the_box(runs: dict[str, Run]) -> None:
    (r,) = runs["payload"].records()
    box, lipo, *later = r["metrics"]["events"]
    assert [e["t_s"] for e in r["metrics"]["events"]] == [e["t_s"] for e in payload_events()]
    assert box["in_flight"] and -0.5 < box["peak_dev_m"] < -0.05  # a dip, not a fall
    assert 0.0 < box["recovery_s"] < 8.0
    for e in (lipo, *later):  # the quick hover may end before them, or just after the lipo
        assert not e["in_flight"] or -0.5 < e["peak_dev_m"] < 0.05


def test_robustness_on_dask_matches_the_local_run_with_the_same_seed(
    runs: dict[str, Run],
) -> None:
    local = {r["spec"]["trial_id"]: r for r in runs["robustness"].records()}
    dask = {r["spec"]["trial_id"]: r for r in runs["robustness-dask"].records()}
    assert sorted(local) == sorted(dask)
    assert "Dask at tcp://127.0.0.1" in runs["robustness-dask"].aggregate()["run"]["executor"]
    for k, a in local.items():
        b = dask[k]
        assert a["spec"] == b["spec"]  # the deterministic fields: identical
        assert a["sitl"]["seed"] == b["sitl"]["seed"] == a["spec"]["sitl_seed"]
        # The same flights: every outcome alike, every figure to 1e-5 of itself. Not to the
        # last digit: on a loaded machine a trial's observer has been seen to differ in the
        # 7th digit from its same-seed twin (its history before lift-off; the logged states
        # identical), an open finding, not a property of the Dask path.
        ma, mb = a["metrics"], b["metrics"]
        assert ma.keys() == mb.keys(), k
        for name, va in ma.items():
            vb = mb[name]
            if isinstance(va, float) and isinstance(vb, float):
                assert vb == pytest.approx(va, rel=1e-5, abs=1e-9), (k, name)
            else:
                assert va == vb, (k, name)
    agg = runs["robustness"].aggregate()["aggregate"]
    assert agg["first_failing_payload_kg"] == {"dompc": None, "nmpc": 0.4}


def test_faults_quick_outcomes_follow_the_daemon_and_the_simulators_truth(
    runs: dict[str, Run],
) -> None:
    run = runs["faults"]
    by_id = {r["spec"]["trial_id"]: r for r in run.records()}
    assert set(by_id) == {"mocap-dropout-1s-tracking-000", "mocap-dropout-3s-landing-000",
                          "fcu-cut-3s-tracking-000"}
    cut = by_id.pop("fcu-cut-3s-tracking-000")
    # the daemon finds the link lost and stops commanding; the FCU's offboard-loss failsafe
    # (COM_OBL_RC_ACT 4, as sav-px4.params sets it) lands it, flown on after the daemon
    assert cut["summary"]["final_state"] == "ABORTED"
    assert "FCU_LINK_LOST" in cut["summary"]["failsafes"]
    assert cut["metrics"]["outcome"] == "landed by the FCU's failsafe", cut["metrics"]
    assert not cut["sitl"]["vehicle"]["in_air_at_end"]
    # (cut on the way to the object, it may set down on the table's edge: no speed seen)
    assert 0.0 <= cut["metrics"]["touchdown_m_s"] < 1.0
    hold = by_id["mocap-dropout-1s-tracking-000"]
    # held on the FCU's estimate, resumed, and finished the mission
    assert hold["summary"]["failsafes"] == ["MOCAP_LOST"]
    assert "HOLD" in hold["summary"]["states"]
    for r in by_id.values():
        vehicle, m = r["sitl"]["vehicle"], r["metrics"]
        assert r["summary"]["final_state"] == "DONE"
        assert m["outcome"] == "mission completed", m
        assert not vehicle["in_air_at_end"]
        assert 0.95 < vehicle["max_height_m"] < 1.1  # the 1 m hover, in the simulator's truth
        assert len(vehicle["touchdown_speeds_m_s"]) == 1  # one landing, no bounce
        assert 0.05 < m["touchdown_m_s"] < 1.0
        assert 0.0 < m["excursion_m"] < 0.3
    cells = run.aggregate()["aggregate"]["cells"]
    assert cells["mocap-dropout-1s / tracking"]["outcomes"]["mission completed"] == 1
    assert run.aggregate()["aggregate"]["unsafe"] == 0
    table = (run.out / "faults.md").read_text()
    assert "| mocap-dropout-3s | landing | 1 | 1 | 0 | 0 | 0 |" in table


def test_report_only_rebuilds_the_tables_without_flying(runs: dict[str, Run]) -> None:
    run = runs["observer"]
    before = run.aggregate()
    again = experiment("observer", run.out, "--quick", "--trials", "1", "--report-only")
    assert again.exit_code == 0, again.output
    after = again.aggregate()
    assert after["aggregate"] == before["aggregate"]
    assert after["run"]["wall_s"] == before["run"]["wall_s"]  # how it was flown is kept
