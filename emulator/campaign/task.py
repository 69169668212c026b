"""One campaign run, executed where a Dask worker runs it: scenario in, results and files out.

The worker writes the run directory into a temporary directory of its own, reads every file back as
bytes and returns them with the metrics, so that a worker on another machine needs no shared file
system: the driver writes ``DIR/runs/<run_id>/`` from what comes back. With ``keep_dir`` the run
directory stays on the worker's machine (``keep_dir/<run_id>/``) and only its small files travel
(``SMALL_FILES``). Nothing raised here escapes: a run that fails is an outcome with status "failed" and
a one-line reason.
"""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from emulator.scenario import Scenario

#: the files shipped back when the run directory stays on the worker
SMALL_FILES = ("scenario.toml", "metrics.json", "nodes.json", "report.md")


@dataclass(frozen=True)
class RunTask:
    """What a worker needs: the resolved scenario, how to run it, where its files go."""

    run_id: str
    scenario: Scenario
    mode: str = "offline"  # "offline" or "lockstep" (then on ``bus``)
    bus: str = "virtual"
    channel_prefix: str = "campaign"  # a virtual bus gets the channel <prefix>-<run_id>-<pid>
    keep_dir: str | None = None


def worker_address() -> str:
    """The Dask worker's address, or "local" outside a worker."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _run_offline(task: RunTask, out: Path) -> list[dict]:
    from emulator.runner.offline import OfflineBench
    from emulator.runner.records import offline_records

    start = time.time()
    bench = OfflineBench(task.scenario, out)
    bench.run()
    return [record.as_json() for record in offline_records(bench, start, time.time())]


def _run_lockstep(task: RunTask, out: Path) -> list[dict]:
    from emulator.runner import busspec
    from emulator.runner.processes import run_processes
    from emulator.runner.threads import run_threads

    bus = busspec.parse(task.bus)
    if bus.interface == "virtual":
        bus = bus.with_channel(f"{task.channel_prefix}-{task.run_id}-{os.getpid()}")
    runner = run_processes if bus.multiprocess else run_threads
    records = runner(task.scenario, bus, task.scenario.clock == "realtime", out)
    return [r.as_json() for r in records]


def _failure(nodes: list[dict], metrics: dict) -> str | None:
    if metrics.get("complete") is False:
        return str(metrics.get("reason") or "the run did not complete")
    bad = [n for n in nodes if n.get("exit_status") not in (0, None) and not n.get("killed_on_purpose")]
    if bad:
        return f"node {bad[0]['name']} ended with status {bad[0]['exit_status']}"
    return None


def _read_files(run_dir: Path, names: tuple[str, ...] | None) -> dict[str, bytes]:
    paths = sorted(p for p in run_dir.rglob("*") if p.is_file())
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in paths if names is None or p.name in names}


def execute(task: RunTask) -> dict[str, Any]:
    """Run ``task``; returns ``{"run_id", "status", "reason", "metrics", "measures", "files",
    "worker", "host", "pid", "started", "wall_s", "files_on"}``."""
    import json

    from emulator.campaign.measures import detection_of
    from emulator.outcome import from_nodes
    from emulator.report import write_report

    started = time.time()
    outcome: dict[str, Any] = {
        "run_id": task.run_id,
        "status": "failed",
        "reason": "",
        "metrics": {},
        "measures": {},
        "files": {},
        "worker": worker_address(),
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "started": started,
        "mode": task.mode,
        "files_on": "driver",
    }
    if task.keep_dir:
        out = Path(task.keep_dir) / task.run_id
        shutil.rmtree(out, ignore_errors=True)
        scratch = None
        outcome["files_on"] = f"{socket.gethostname()}:{out.resolve()}"
    else:
        scratch = tempfile.TemporaryDirectory(prefix=f"sbw-campaign-{task.run_id}-")
        out = Path(scratch.name)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "scenario.toml").write_text(task.scenario.to_toml(), encoding="utf-8")
        run = _run_offline if task.mode == "offline" else _run_lockstep
        try:
            nodes = run(task, out)
        except EOFError:  # numba's on-disk cache read while another process rewrites it: once more
            nodes = run(task, out)
        (out / "nodes.json").write_text(json.dumps(nodes, indent=2) + "\n", encoding="utf-8")
        metrics = write_report(out, figures=False, outcome=from_nodes(nodes, task.scenario.n_ticks))
        outcome["metrics"] = metrics
        outcome["measures"] = {"detection": detection_of(nodes, task.scenario.data)}
        reason = _failure(nodes, metrics)
        outcome["status"], outcome["reason"] = ("failed", reason) if reason else ("done", "")
    except Exception as exc:  # a failed run is a row with its reason, never the end of the campaign
        outcome["reason"] = one_line(exc)
        outcome["traceback"] = traceback.format_exc(limit=8)
    finally:
        try:
            outcome["files"] = (
                _read_files(out, SMALL_FILES if task.keep_dir else None) if out.exists() else {}
            )
        finally:
            if scratch is not None:
                scratch.cleanup()
    outcome["wall_s"] = time.time() - started
    return outcome
