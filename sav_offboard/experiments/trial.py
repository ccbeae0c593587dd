"""One trial: write its scenario file, fly it, collect what happened.

``run_trial(spec, options)`` runs ``sav-offboard --sitl --fast ...`` as a subprocess in
the trial's own directory (``OUT/trials/CAMPAIGN/TRIAL_ID/``), with the simulator's
result file named by ``$SAV_SITL_RESULT_JSON`` and its working files under the trial
directory (``$TMPDIR``). It reads the summary, the simulator's result and the flight log,
computes the campaign's metrics and writes ``trial.json``; the same record is returned.
A flight that fails to run (timeout, crash, no summary) gives a record with status
``error`` and the reason, never an exception: one bad trial does not stop a campaign.

Runs in a worker process (a ``ProcessPoolExecutor``'s or a Dask worker's): the spec and
options are plain picklable data and ``OUT`` must be an absolute path the worker sees.
"""

from __future__ import annotations

import contextlib
import enum
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sav_offboard.experiments.campaigns import SCENARIO_FILE, TrialSpec
from sav_offboard.experiments.metrics import trial_metrics
from sav_offboard.experiments.signals import SIGNALS, fly_signalled
from sav_offboard.logs.flightlog import read_controller_log

TRIAL_JSON = "trial.json"
SUMMARY_KEYS = ("scenario", "controller", "grasped", "final_state", "failsafes", "states",
                "rmse_m", "max_err_m", "sim_s", "wall_s", "solve_ms", "deadline_misses")
"""What of the daemon's summary goes into the trial record."""


class TrialStatus(enum.Enum):
    OK = "ok"
    """Flown, logs read, metrics computed (whatever the flight's outcome)."""
    ERROR = "error"
    """The trial could not be flown or read: see ``error``."""


@dataclass(frozen=True)
class RunOptions:
    """How to run trials. out_dir: the campaign's output directory (absolute).
    timeout_s: wall-clock limit of one flight, s. keep_tlog: keep the MAVLink log
    (about 2 MB per flight; the controller log is always kept)."""

    out_dir: str
    timeout_s: float = 300.0
    keep_tlog: bool = False


def trial_dir(out_dir: Path | str, spec: TrialSpec) -> Path:
    """The directory of one trial's files."""
    return Path(out_dir) / "trials" / spec.campaign / spec.trial_id


def flight_command(spec: TrialSpec, tdir: Path) -> list[str]:
    """The ``sav-offboard`` command line that flies ``spec`` from ``tdir``."""
    scenario = str(tdir / SCENARIO_FILE) if spec.scenario == SCENARIO_FILE else spec.scenario
    cmd = [
        sys.executable, "-m", "sav_offboard.cli", "--sitl", "--fast",
        "--scenario", scenario, "--controller", spec.controller,
        "--seed", str(spec.sitl_seed), "--summary-json", str(tdir / "summary.json"),
        "--log-dir", str(tdir / "logs"),
    ]  # fmt: skip
    if spec.mission is not None:
        cmd += ["--mission", spec.mission]
    for item in spec.overrides:
        cmd += ["--set", item]
    return cmd


def _json_safe(value: Any) -> Any:
    """NaN and infinities as None (strict JSON), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _fly(cmd: list[str], env: dict[str, str], output: Path, timeout_s: float) -> int:
    """Run the flight in its own process group; on timeout end the group (the CLI and
    the simulator it started) and raise TimeoutExpired."""
    with open(output, "wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)  # fmt: skip
        try:
            return proc.wait(timeout=timeout_s)
        except BaseException:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            raise


START_ATTEMPTS = 3
"""A flight that could not start because a UDP port it had picked was taken meanwhile is
started again, up to this many times in all: the port is chosen free, then bound a moment
later, and a flight starting in parallel can take it in between."""


def _fresh_dir(tdir: Path, spec: TrialSpec) -> None:
    if tdir.exists():
        shutil.rmtree(tdir)  # a rerun into the same directory starts clean
    tdir.mkdir(parents=True)
    if spec.scenario_yaml is not None:
        (tdir / SCENARIO_FILE).write_text(spec.scenario_yaml, encoding="utf-8")


def _port_race(output: Path) -> bool:
    """The flight stopped before it started because an address was in use."""
    try:
        return "Address already in use" in output.read_text(errors="replace")
    except OSError:
        return False


def run_trial(spec: TrialSpec, options: RunOptions) -> dict[str, Any]:
    """Fly one trial and return its record (also written to ``trial.json``): spec, run
    (status, exit code, attempts, wall time, error), summary (SUMMARY_KEYS), sitl (the
    simulator's result), metrics."""
    tdir = trial_dir(options.out_dir, spec)
    env = {**os.environ, "SAV_SITL_RESULT_JSON": str(tdir / "sitl-result.json"),
           "TMPDIR": str(tdir)}  # fmt: skip
    record: dict[str, Any] = {"spec": spec.to_json()}
    run: dict[str, Any] = {"status": TrialStatus.OK.value, "exit_code": None, "error": None,
                           "command": flight_command(spec, tdir), "attempts": 0}  # fmt: skip
    t0 = time.monotonic()
    try:
        if spec.params.get("fault") in SIGNALS:
            _fresh_dir(tdir, spec)
            run["attempts"] = 1
            run["signals"] = fly_signalled(run["command"], env, tdir, dict(spec.params),
                                           spec.params["delay_s"], options.timeout_s)
            run["exit_code"] = run["signals"]["exit_code"]
            if not run["signals"]["signalled"]:
                # the fault was never injected: not a trial of it
                raise RuntimeError(f"not injected: the {spec.params['phase']} phase's state "
                                   "never showed, the flight ended unsignalled")
        for _ in range(START_ATTEMPTS if run["attempts"] == 0 else 0):
            _fresh_dir(tdir, spec)
            run["attempts"] += 1
            run["exit_code"] = _fly(run["command"], env, tdir / "output.txt", options.timeout_s)
            if (tdir / "summary.json").exists() or not _port_race(tdir / "output.txt"):
                break
        summary = json.loads((tdir / "summary.json").read_text())
        sitl_path = tdir / "sitl-result.json"
        sitl = json.loads(sitl_path.read_text()) if sitl_path.exists() else {}
        flights = sorted((tdir / "logs").glob("flight-*"))
        if len(flights) != 1:
            raise RuntimeError(f"expected one flight log, found {len(flights)}")
        log = read_controller_log(flights[0])
        record["summary"] = {k: summary.get(k) for k in SUMMARY_KEYS}
        record["sitl"] = sitl
        record["metrics"] = trial_metrics(spec, log, summary, sitl)
        run["log_dir"] = str(flights[0])
        if not options.keep_tlog:
            with contextlib.suppress(OSError):
                (flights[0] / "mavlink.tlog").unlink()
    except subprocess.TimeoutExpired:
        run["status"] = TrialStatus.ERROR.value
        run["error"] = f"flight did not end in {options.timeout_s:.0f} s"
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        run["status"] = TrialStatus.ERROR.value
        run["error"] = f"{type(exc).__name__}: {exc}"
    run["wall_s"] = time.monotonic() - t0
    record["run"] = run
    record = _json_safe(record)
    (tdir / TRIAL_JSON).write_text(json.dumps(record, indent=1) + "\n")
    return record


def load_record(out_dir: Path | str, spec: TrialSpec) -> dict[str, Any] | None:
    """The record a previous run wrote for ``spec`` (None if absent or of another spec)."""
    path = trial_dir(out_dir, spec) / TRIAL_JSON
    if not path.exists():
        return None
    record: dict[str, Any] = json.loads(path.read_text())
    return record if record.get("spec") == _json_safe(spec.to_json()) else None


def recompute_metrics(out_dir: Path | str, record: dict[str, Any]) -> dict[str, Any]:
    """The record with its metrics computed again from the files the flight left (after a
    change to the analysis, without flying again); rewritten to ``trial.json``. A record
    whose files are gone is returned as it was."""
    if record.get("run", {}).get("status") != TrialStatus.OK.value:
        return record
    spec = TrialSpec.from_json(record["spec"])
    tdir = trial_dir(out_dir, spec)
    try:
        summary = json.loads((tdir / "summary.json").read_text())
        sitl_path = tdir / "sitl-result.json"
        sitl = json.loads(sitl_path.read_text()) if sitl_path.exists() else {}
        log = read_controller_log(record["run"]["log_dir"])
    except (OSError, ValueError, KeyError):
        return record
    out = _json_safe({**record, "metrics": trial_metrics(spec, log, summary, sitl)})
    (tdir / TRIAL_JSON).write_text(json.dumps(out, indent=1) + "\n")
    return dict(out)
