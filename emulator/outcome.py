"""A run's outcome: complete, or incomplete with a one-line reason (what, at which tick).

Every command that runs a scenario ends with a :class:`RunOutcome`; `metrics.json` carries its
`complete` and `reason`, `report.md` starts with `INCOMPLETE` when it is not complete, and the command's
exit status says the same (0 complete, 1 incomplete, 130 SIGINT, 143 SIGTERM).

The run directory itself is checked too (:func:`file_problems`), so that `sbw-hil report` on a directory
left by a killed run (no nodes.json, a trace cut mid-row, a can.log with garbage) says what is missing
instead of presenting the cut data as a complete run.
"""

from __future__ import annotations

import io
import signal
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

#: exit status of a run stopped by a signal: 128 + the signal number, as a shell reports it
SIGNAL_EXIT_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}
EXIT_INCOMPLETE = 1


@dataclass(frozen=True)
class RunOutcome:
    complete: bool
    reason: str | None = None
    exit_status: int = 0

    @classmethod
    def done(cls) -> RunOutcome:
        return cls(True, None, 0)

    @classmethod
    def incomplete(cls, reason: str, exit_status: int = EXIT_INCOMPLETE) -> RunOutcome:
        return cls(False, " ".join(reason.split()), exit_status)

    def as_json(self) -> dict:
        out: dict = {"complete": self.complete}
        if not self.complete:
            out["reason"] = self.reason
        return out


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def interrupted(signum: int, tick: int | None) -> RunOutcome:
    at = f" at tick {tick}" if tick is not None else " before tick 0"
    return RunOutcome.incomplete(
        f"interrupted by {signal_name(signum)}{at}", SIGNAL_EXIT_STATUS.get(signum, 128 + int(signum))
    )


def from_nodes(records: list[dict], n_ticks: int) -> RunOutcome:
    """The outcome a finished bench run's nodes.json entries tell: the plant's end reason (divergence), a
    node that died or failed (not one a node_kill fault killed on purpose), a node stopped by a signal, or
    a plant that did not reach its last tick."""
    by_name = {r.get("name"): r for r in records}
    plant = by_name.get("plant", {})
    if plant.get("end_reason"):
        return RunOutcome.incomplete(plant["end_reason"])
    ticks = plant.get("trace_rows")
    for rec in records:
        if rec.get("killed_on_purpose"):
            continue
        name, status = rec.get("name"), rec.get("exit_status")
        if rec.get("handler_errors"):
            count = rec["handler_errors"]
            return RunOutcome.incomplete(
                f"node {name} had {count} handler error{'s' if count != 1 else ''} "
                f"(first: {_first_line(rec.get('first_error'))})"
            )
        if rec.get("error"):
            return RunOutcome.incomplete(f"node {name} failed: {rec['error']}")
        if status not in (0, None):
            what = (
                f"killed by {signal_name(-status)}"
                if isinstance(status, int) and status < 0
                else f"ended with status {status}"
            )
            return RunOutcome.incomplete(f"node {name} {what} (the plant at tick {ticks})")
    if ticks is not None and ticks < n_ticks:
        return RunOutcome.incomplete(f"the plant stopped at tick {ticks} of {n_ticks}")
    return RunOutcome.done()


def unscheduled_timeouts(records: list[dict]) -> dict[str, int]:
    """Per node, the lockstep waits that ended on the wall-clock timeout (`lockstep_unscheduled_timeouts`
    in nodes.json): an absence no fault scheduled, after which the run depends on timing. {} when none."""
    out = {}
    for rec in records:
        count = rec.get("lockstep_unscheduled_timeouts")
        if isinstance(count, int) and count > 0:
            out[str(rec.get("name"))] = count
    return out


def reproducibility_note(records: list[dict]) -> str | None:
    """One line when the lockstep run is not reproducible (an unscheduled timeout happened), else None."""
    counts = unscheduled_timeouts(records)
    if not counts:
        return None
    where = ", ".join(f"{name} {n}" for name, n in sorted(counts.items()))
    return (
        f"NOT REPRODUCIBLE: {sum(counts.values())} lockstep wait(s) ended on the wall-clock timeout "
        f"({where}): a frame no fault scheduled did not come (a crashed or stalled node?); this run may "
        "differ from a rerun and from `sbw-hil offline`"
    )


def _first_line(text: str | None) -> str:
    lines = [ln.strip() for ln in (text or "").strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "?"


def last_line_complete(path: Path) -> bool:
    """True when the file is empty or ends with a newline (no row cut in the middle)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            if fh.tell() == 0:
                return True
            fh.seek(-1, 2)
            return fh.read(1) == b"\n"
    except OSError:
        return False


def can_log_problems(
    path: Path, max_lines: int = 2_000_000, strict_scan: Callable | None = None
) -> list[str]:
    """What is wrong with a can.log: missing, a cut last line, lines that are no candump -L frame
    (python-can's `CanutilsLogReader` reads each line; it skips comments and blank lines, so they count too).
    `strict_scan`: `count_strict_candump` or a caller's cached one (the report reads the same file)."""
    if not path.is_file():
        return ["can.log is missing"]
    if strict_scan is None:
        from emulator.nodes.canlog import count_strict_candump as strict_scan

    problems = []
    if not last_line_complete(path):
        problems.append("can.log's last line is cut (no newline)")
    elif strict_scan(path) is not None:  # every line one frame: python-can's verdict, known
        return problems
    from can.io.canutils import CanutilsLogReader

    bad, first_bad, total = 0, None, 0
    reader = CanutilsLogReader(io.StringIO(""))  # fed one line at a time: a bad line is counted, not fatal
    with open(path, "rb") as fh:
        for number, raw in enumerate(fh, start=1):
            if number > max_lines:
                break
            total += 1
            try:
                reader.file = io.StringIO(raw.decode("ascii"))
                frames = list(reader)
            except (UnicodeDecodeError, ValueError, IndexError, KeyError):
                frames = []
            if len(frames) != 1:
                bad += 1
                first_bad = first_bad or number
    if bad:
        problems.append(
            f"can.log: {bad} of {total} lines are not candump -L frames (first: line {first_bad})"
        )
    return problems


def nodes_json_problems(path: Path) -> list[str]:
    """nodes.json must be a JSON list of node objects, the plant's among them."""
    import json

    if not path.is_file():
        return ["nodes.json is missing"]
    try:
        nodes = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return ["nodes.json is not valid JSON"]
    if not isinstance(nodes, list) or not all(isinstance(n, dict) and "name" in n for n in nodes):
        return ["nodes.json is not a list of node entries"]
    if not any(n["name"] == "plant" for n in nodes):
        return ["nodes.json has no entry for the plant"]
    return []


def file_problems(
    run_dir: Path, n_ticks: int, trace_rows: int | None, trace_cut: bool, strict_scan: Callable | None = None
) -> list[str]:
    """Every file of a run directory a complete run has, checked; one short phrase per problem
    (`strict_scan`: see `can_log_problems`)."""
    problems = []
    if trace_rows is None:
        problems.append("trace.csv is missing or unreadable")
    else:
        if trace_cut:
            problems.append("trace.csv's last row is cut")
        if trace_rows < n_ticks:
            problems.append(f"trace.csv has {trace_rows} of {n_ticks} rows")
    problems += nodes_json_problems(run_dir / "nodes.json")
    problems += can_log_problems(run_dir / "can.log", strict_scan=strict_scan)
    return problems
