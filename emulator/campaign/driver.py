"""A whole campaign: plan, skip what ``DIR`` already holds, run the rest on Dask, store as results come.

The results table is rewritten (atomically) after every finished run, so an interrupted campaign
(SIGINT, SIGTERM) leaves every finished row intact, and the same command run again executes only the
runs that are missing or failed.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from emulator.campaign.results import row_of, write_csv, write_parquet
from emulator.campaign.spec import Campaign, PlannedRun, expand
from emulator.campaign.store import RunStore
from emulator.campaign.task import RunTask, one_line
from emulator.errors import UsageError
from emulator.runner.interrupt import SignalStop

CAMPAIGN_COPY = "campaign.toml"
OUR_FILES = ("runs", "results.csv", "results.parquet", CAMPAIGN_COPY)


@dataclass
class CampaignSummary:
    out_dir: Path
    planned: int
    skipped: int  # already done in DIR
    executed: int
    failed: int
    wall_s: float
    workers: list[str]
    interrupted: bool = False
    failed_total: int = 0  # failed rows in the table (this time's and earlier ones not run again)

    def line(self) -> str:
        return (
            f"{self.planned} runs: {self.skipped} already done, {self.executed} executed "
            f"({self.failed} failed) on {len(set(self.workers))} worker(s) in {self.wall_s:.1f} s; "
            f"results: {self.out_dir / 'results.csv'}"
        )


def prepare_out_dir(out_dir: Path, force: bool) -> None:
    """A new DIR, or one of an earlier campaign (resumed), or with ``force`` any DIR (our files cleared)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out {out_dir} exists and is not a directory")
    if force:
        for name in OUR_FILES:
            path = out_dir / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
    elif out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / CAMPAIGN_COPY).exists():
        raise UsageError(
            f"--out {out_dir} is not empty and holds no campaign; use --force to run into it anyway"
        )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create {out_dir}: {exc.strerror}") from None


def _record(run: PlannedRun, outcome: dict[str, Any]) -> dict[str, Any]:
    rec = {key: value for key, value in outcome.items() if key != "files"}
    rec.update({"seed": run.seed, "part": run.part, "point": run.point})
    return rec


class _Table:
    """The rows of the finished runs, in plan order, written after every change."""

    def __init__(self, campaign: Campaign, plan: list[PlannedRun], out_dir: Path) -> None:
        self.order = {run.run_id: i for i, run in enumerate(plan)}
        self.grid_keys = campaign.grid_keys
        self.with_part = len(campaign.parts) > 1
        self.records: dict[str, dict[str, Any]] = {}
        self.out_dir = out_dir

    def add(self, record: dict[str, Any]) -> None:
        self.records[record["run_id"]] = record

    def rows(self) -> list[dict[str, Any]]:
        ordered = sorted(self.records.values(), key=lambda r: self.order[r["run_id"]])
        return [row_of(r, self.grid_keys, self.with_part) for r in ordered]

    def write(self, parquet: bool = False) -> None:
        rows = self.rows()
        write_csv(self.out_dir / "results.csv", rows, self.grid_keys)
        if parquet:
            write_parquet(self.out_dir / "results.parquet", rows, self.grid_keys)


def run_campaign(
    campaign: Campaign,
    out_dir: Path,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    force: bool = False,
    progress: bool = False,
    keep_on_worker: str | None = None,
    connect_timeout_s: float = 20.0,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> CampaignSummary:
    """Run every planned run of ``campaign`` that ``out_dir`` does not hold finished; returns the counts."""
    from emulator.campaign.cluster import dask_client

    start = time.time()
    if campaign.one_at_a_time:
        if scheduler is not None:
            raise UsageError(f"{campaign.name}: runs on bus {campaign.bus} / clock {campaign.clock} go one at a "
                             "time on this machine; --scheduler cannot be used")  # fmt: skip
        workers = 1
    plan = expand(campaign)
    prepare_out_dir(out_dir, force)
    if campaign.source and Path(campaign.source).is_file():
        shutil.copyfile(campaign.source, out_dir / CAMPAIGN_COPY)
    else:  # built in code (sbw-hil paper): the same campaign as a file, rerunnable with sbw-hil campaign
        (out_dir / CAMPAIGN_COPY).write_text(campaign.to_toml(), encoding="utf-8")
    store = RunStore(out_dir / "runs")
    store.clear_incoming()
    table = _Table(campaign, plan, out_dir)
    todo: list[PlannedRun] = []
    for run in plan:
        done = store.done(run.run_id)
        if done is not None:
            table.add(done)
        else:
            todo.append(run)
    summary = CampaignSummary(out_dir, len(plan), len(plan) - len(todo), 0, 0, 0.0, [])
    table.write()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), initial=summary.skipped, unit="run", desc=campaign.name)
    try:
        if todo:
            with dask_client(scheduler, workers, connect_timeout_s) as client:
                _execute(client, campaign, todo, store, table, summary, keep_on_worker, bar, on_record)
    except (KeyboardInterrupt, SignalStop):  # SIGTERM / SIGINT (emulator.runner.interrupt): keep what is done
        summary.interrupted = True
        raise
    finally:
        if bar is not None:
            bar.close()
        table.write(parquet=True)
        summary.wall_s = time.time() - start
        summary.failed_total = sum(r["status"] != "done" for r in table.records.values())
    return summary


def _execute(
    client,
    campaign: Campaign,
    todo: list[PlannedRun],
    store: RunStore,
    table: _Table,
    summary: CampaignSummary,
    keep_on_worker: str | None,
    bar,
    on_record,
) -> None:
    from distributed import as_completed

    from emulator.campaign.task import execute

    by_key = {}
    futures = []
    for run in todo:
        assert run.scenario is not None
        task = RunTask(run.run_id, run.scenario, campaign.mode, campaign.bus, campaign.name, keep_on_worker)
        fut = client.submit(execute, task, key=f"sbw-run-{run.run_id}-{time.time_ns()}", pure=False)
        by_key[fut.key] = run
        futures.append(fut)
    try:
        for fut in as_completed(futures):
            run = by_key[fut.key]
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker died (KilledWorker) or the task could not be sent
                outcome = {
                    "run_id": run.run_id,
                    "status": "failed",
                    "reason": one_line(exc),
                    "metrics": {},
                    "measures": {},
                    "files": {},
                    "worker": None,
                    "mode": campaign.mode,
                }
            record = _record(run, outcome)
            store.write(record, outcome.get("files", {}))
            table.add(record)
            table.write()
            summary.executed += 1
            summary.failed += record["status"] != "done"
            if record.get("worker"):
                summary.workers.append(record["worker"])
            if bar is not None:
                bar.update(1)
            if on_record is not None:
                on_record(record)
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
