"""Run directories of a campaign, ``DIR/runs/<run_id>/``: written whole or not at all.

Each holds the run's files as the worker made them plus ``campaign_run.json`` (status, reason, seed,
grid point, metrics, measures, which worker ran it, when). A run directory appears by one rename after
every file is written, so a campaign killed at any moment leaves only complete ones; a rerun treats a
run as finished exactly when its ``campaign_run.json`` says ``"status": "done"``.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

RECORD_FILE = "campaign_run.json"
INCOMING_PREFIX = ".incoming-"


class RunStore:
    def __init__(self, runs_dir: Path) -> None:
        self.runs_dir = runs_dir

    def path(self, run_id: str) -> Path:
        return self.runs_dir / run_id

    def record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of ``run_id``, or None when there is none (or it cannot be read)."""
        try:
            return json.loads((self.path(run_id) / RECORD_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def done(self, run_id: str) -> dict[str, Any] | None:
        rec = self.record(run_id)
        return rec if rec is not None and rec.get("status") == "done" else None

    def write(self, record: dict[str, Any], files: dict[str, bytes]) -> Path:
        """Write ``files`` and the record into a hidden directory, then rename it into place."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        run_id = record["run_id"]
        incoming = self.runs_dir / f"{INCOMING_PREFIX}{run_id}"
        shutil.rmtree(incoming, ignore_errors=True)
        incoming.mkdir()
        for name, data in files.items():
            target = (incoming / name).resolve()
            if incoming.resolve() not in target.parents:  # a file name from a worker never leaves the run
                raise ValueError(f"run {run_id}: file name {name!r} leaves the run directory")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        (incoming / RECORD_FILE).write_text(
            json.dumps(record, indent=1, allow_nan=True) + "\n", encoding="utf-8"
        )
        final = self.path(run_id)
        if final.exists():
            shutil.rmtree(final)
        os.replace(incoming, final)
        return final

    def clear_incoming(self) -> None:
        if self.runs_dir.is_dir():
            for leftover in self.runs_dir.glob(f"{INCOMING_PREFIX}*"):
                shutil.rmtree(leftover, ignore_errors=True)
