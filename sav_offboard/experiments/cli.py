"""``sav-offboard experiment NAME``: fly a campaign of trials in parallel and report it.

    sav-offboard experiment NAME [--trials N] [--seed S] [--jobs J] [--out DIR]
                                 [--scheduler tcp://HOST:8786] [--quick] [--set K=V]...

Trials run in worker processes, each flying the real daemon against the SITL in
accelerated lock-step time (``sav-offboard --sitl --fast`` as a subprocess): locally in
a ``concurrent.futures.ProcessPoolExecutor(J)``, or with ``--scheduler`` on a Dask
cluster through its ``concurrent.futures`` executor (one code path; DIR must then be a
path every worker sees). Writes ``DIR/trials/NAME/ID/trial.json`` per trial (with the
flight's files beside it), ``DIR/NAME.csv``, ``DIR/NAME.json``, ``DIR/NAME.md`` and
``DIR/NAME-*.png``. Exit code 0 when every trial flew (whatever its outcome), 1 when
some could not be flown, 2 on a bad option.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

from sav_offboard.experiments.campaigns import CAMPAIGNS, CampaignError, PlanOptions, TrialSpec
from sav_offboard.experiments.trial import (
    RunOptions,
    load_record,
    recompute_metrics,
    run_trial,
)

EXIT_OK, EXIT_TRIALS_FAILED, EXIT_USAGE = 0, 1, 2


def default_jobs() -> int:
    """Parallel flights by default: one per CPU (a flight is about one CPU's worth: the
    daemon's loop and the simulator in lock-step)."""
    return max(1, os.cpu_count() or 1)


class Progress:
    """A progress bar on a terminal; one plain line per finished trial elsewhere."""

    def __init__(self, total: int, stream: TextIO) -> None:
        self.total = total
        self.done = 0
        self.errors = 0
        self.stream = stream
        self.tty = stream.isatty()
        self.t0 = time.monotonic()

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        run = record.get("run", {})
        if run.get("status") != "ok":
            self.errors += 1
        elapsed = time.monotonic() - self.t0
        eta = elapsed / self.done * (self.total - self.done)
        trial = record["spec"]["trial_id"]
        if self.tty:
            width = 30
            filled = round(width * self.done / self.total)
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r\x1b[K[{bar}] {self.done}/{self.total} {trial:<24} "
                              f"{elapsed:5.0f} s, about {eta:4.0f} s left"
                              + (f", {self.errors} not flown" if self.errors else ""))
            if self.done == self.total:
                self.stream.write("\n")
        else:
            state = run.get("error") or (record.get("summary") or {}).get("final_state")
            self.stream.write(f"[{self.done}/{self.total}] {trial}: {run.get('status')} "
                              f"({state}), {run.get('wall_s', 0.0):.1f} s; "
                              f"{elapsed:.0f} s elapsed, about {eta:.0f} s left\n")
        self.stream.flush()


@contextmanager
def executor_for(jobs: int, scheduler: str | None) -> Iterator[tuple[Executor, str]]:
    """A concurrent.futures executor and its description: a local process pool of
    ``jobs``, or the Dask cluster at ``scheduler`` (dask imported only then)."""
    if scheduler is None:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            yield pool, f"{jobs} local processes"
        return
    try:
        from distributed import Client
    except ImportError as exc:
        raise CampaignError(
            "--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    client = Client(scheduler)
    try:
        workers = len(client.scheduler_info().get("workers", {}))
        # pure=False: two trials with equal arguments are still two flights
        pool = client.get_executor(pure=False)
        yield pool, f"Dask at {scheduler} ({workers} workers)"
        pool.shutdown(wait=True)
    finally:
        client.close()


def run_campaign(
    specs: list[TrialSpec],
    options: RunOptions,
    executor: Executor,
    on_done: Callable[[dict[str, Any]], None],
) -> list[dict[str, Any]]:
    """Submit every trial, collect the records as they finish; returned in plan order."""
    futures: dict[Future[dict[str, Any]], int] = {
        executor.submit(run_trial, spec, options): k for k, spec in enumerate(specs)
    }
    records: list[dict[str, Any] | None] = [None] * len(specs)
    try:
        for fut in as_completed(futures):
            k = futures[fut]
            try:
                record = fut.result()
            except Exception as exc:  # a worker that died: the trial is reported, not lost
                record = {"spec": specs[k].to_json(),
                          "run": {"status": "error", "error": f"worker: {exc!r}"}}
            records[k] = record
            on_done(record)
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        raise
    return [r for r in records if r is not None]


def _parser() -> argparse.ArgumentParser:
    names = ", ".join(f"{c.name} ({c.description}; --trials per {c.trials_per}, default "
                      f"{c.default_trials})" for c in CAMPAIGNS.values())
    p = argparse.ArgumentParser(prog="sav-offboard experiment",
                                description="Fly a campaign of trials in parallel and report it.",
                                epilog=f"campaigns: {names}")
    p.add_argument("name", choices=sorted(CAMPAIGNS), help="the campaign")
    p.add_argument("--trials", type=int, default=None,
                   help="trials per controller / object / sweep point (campaign's default)")
    p.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    p.add_argument("--jobs", "-j", type=int, default=default_jobs(),
                   help=f"parallel flights (default: CPUs, {default_jobs()})")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: experiments/NAME)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run the trials on this Dask scheduler's workers")
    p.add_argument("--quick", action="store_true",
                   help="a pipeline check: fewer variants, shorter flights")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="daemon config override for every trial (repeatable)")
    p.add_argument("--timeout", type=float, default=300.0,
                   help="wall-clock limit of one flight, s (default 300)")
    p.add_argument("--keep-tlog", action="store_true", help="keep each flight's mavlink.tlog")
    p.add_argument("--report-only", action="store_true",
                   help="fly nothing: report the trials a previous run left in DIR "
                        "(their metrics computed again from their files)")
    p.add_argument("--only", action="append", default=[], metavar="GROUP",
                   help="plan only the trials of this group (a fault, a controller, an "
                        "object: the table's first column; repeatable)")
    p.add_argument("--resume", action="store_true",
                   help="fly only the trials without a good record in DIR (same spec)")
    return p  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``sav-offboard experiment``; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    campaign = CAMPAIGNS[args.name]
    trials = campaign.default_trials if args.trials is None else args.trials
    try:
        if args.jobs < 1:
            raise CampaignError(f"--jobs must be >= 1, got {args.jobs}")
        specs = campaign.plan(PlanOptions(trials, args.seed, args.quick, tuple(args.set)))
        if args.only:
            groups = {s.group for s in specs}
            unknown = sorted(set(args.only) - groups)
            if unknown:
                raise CampaignError(f"--only {unknown[0]}: no such group in {args.name} "
                                    f"(groups: {', '.join(sorted(groups))})")
            specs = [s for s in specs if s.group in args.only]
    except CampaignError as exc:
        print(f"sav-offboard experiment: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = (args.out or Path("experiments") / args.name).resolve()
    out.mkdir(parents=True, exist_ok=True)
    options = RunOptions(str(out), args.timeout, args.keep_tlog)
    t0 = time.monotonic()
    kept: dict[str, dict[str, Any]] = {}
    if args.report_only:
        found = [load_record(out, s) for s in specs]
        records = [recompute_metrics(out, r) for r in found if r is not None]
        where = "records of an earlier run"
        print(f"{len(records)} of {len(specs)} trials found in {out}", file=sys.stderr)
    else:
        if args.resume:
            for s in specs:
                r = load_record(out, s)
                if r is not None and r.get("run", {}).get("status") == "ok":
                    kept[s.trial_id] = r
        todo = [s for s in specs if s.trial_id not in kept]
        print(f"{args.name}: {len(todo)} trials into {out}"
              + (f" ({len(kept)} kept from an earlier run)" if kept else ""), file=sys.stderr)
        progress = Progress(len(todo), sys.stderr)
        try:
            with executor_for(args.jobs, args.scheduler) as (executor, where):
                flown = {r["spec"]["trial_id"]: r
                         for r in run_campaign(todo, options, executor, progress.update)}
            records = [kept.get(s.trial_id) or flown[s.trial_id] for s in specs]
        except CampaignError as exc:
            print(f"sav-offboard experiment: {exc}", file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt:
            print("\ninterrupted", file=sys.stderr)
            return EXIT_TRIALS_FAILED
    wall_s = time.monotonic() - t0
    run_info = {
        "command": shlex.join(["sav-offboard", "experiment", *argv]),
        "campaign": args.name, "trials": trials, "seed": args.seed, "quick": args.quick,
        "jobs": args.jobs, "executor": where, "wall_s": None if args.report_only else wall_s,
        "kept_trials": len(kept),
        "machine": f"{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs)",
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }  # fmt: skip
    previous = out / f"{args.name}.json"
    if args.report_only and previous.exists():
        # the tables keep saying how the trials were flown
        run_info = {**json.loads(previous.read_text()).get("run", {}), "reported": run_info["date"]}
    from sav_offboard.experiments.report import write_report

    paths, _ = write_report(args.name, records, out, run_info)
    try:
        from sav_offboard.experiments.figures import write_figures  # matplotlib only here

        paths += write_figures(args.name, records, out)
    except ImportError as exc:  # the tables are written; say why the figures are not
        print(f"no figures: {exc} (pip install 'sav-offboard[plot]')", file=sys.stderr)
    print((out / f"{args.name}.md").read_text())
    for path in paths:
        print(path)
    errors = sum(1 for r in records if r.get("run", {}).get("status") != "ok")
    return EXIT_OK if errors == 0 and len(records) == len(specs) else EXIT_TRIALS_FAILED
