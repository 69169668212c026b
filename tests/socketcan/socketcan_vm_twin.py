"""Running the socketcan group once inside the vcan VM and reporting each test's twin result.

Where no vcan0 can exist (kernel without CAN: this project's hosts and CI), conftest.py replaces
every selected test of this folder by a VmTwinItem with the same node id. The first twin to run boots
`scripts/vcan-vm` once for all of them: inside, the same pytest runs exactly those node ids on the
VM's real vcan0 and writes one JSON record per node id (conftest's InnerReport). Each host twin then
passes, fails with the inner failure text, skips or xfails as its inner twin did. A test the inner
run did not report (VM failure, timeout, crash) fails with the VM's error line.

A JSON report rather than --junitxml: it carries the exact node ids and the skip/xfail outcomes.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

INNER_ENV = "SBW_HIL_SOCKETCAN_INNER"  # "1" in the inner run: never start another VM
REPORT_ENV = "SBW_HIL_SOCKETCAN_REPORT"  # path of the inner run's JSON report
VM_TIMEOUT_ENV = "SBW_HIL_SOCKETCAN_VM_TIMEOUT"
#: host settings the inner run gets too (SBW_HIL_FORKSERVER=0: node processes as fresh interpreters)
FORWARDED_ENV = ("SBW_HIL_FORKSERVER",)
#: the project's packages byte-compiled on the host before the VM starts (`VmGroupRun.precompile`)
PRECOMPILED = ("emulator", "controllers", "tests", "scripts")
DEFAULT_VM_TIMEOUT_S = 1800.0  # the group took > 900 s under a loaded 2-core host (measured Dec 2026)


class VmTwinFailure(Exception):
    """The inner twin failed (or never reported); the message is the inner failure text."""


@dataclass
class VmGroupRun:
    """One VM run of the selected socketcan node ids. `start()` (right after collection) boots it in a
    background thread, so the VM's slow start-up over 9p overlaps the host tests that run before the
    group; the first twin waits for it (or runs it, if it was never started)."""

    rootdir: Path
    nodeids: list[str] = field(default_factory=list)
    results: dict[str, dict] | None = None
    error: str | None = None
    summary: str = ""
    timing: str = ""
    wall_s: float = 0.0
    log_path: Path | None = None
    _thread: threading.Thread | None = field(default=None, repr=False)
    _proc: subprocess.Popen | None = field(default=None, repr=False)

    def stop(self) -> None:
        """End a run still going when the session ends early (vcan-vm stops qemu on SIGTERM)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
        if self._thread is not None:
            self._thread.join(timeout=60)

    def start(self) -> None:
        """Boot the VM and run the group in the background (at most once)."""
        if self._thread is None and self.results is None:
            self._thread = threading.Thread(target=self._run_guarded, name="socketcan-vm", daemon=True)
            self._thread.start()

    def _run_guarded(self) -> None:
        try:
            self.run()
        except Exception as exc:  # reported by every twin instead of a silent thread death
            self.results = self.results or {}
            self.error = self.error or f"the VM run failed on the host: {exc!r}"

    def command(self, report_path: Path) -> list[str]:
        timeout = os.environ.get(VM_TIMEOUT_ENV, str(DEFAULT_VM_TIMEOUT_S))
        # niced: the VM runs beside the host tests, whose lockstep runs must not starve (a node that gets
        # no CPU for lockstep_timeout_s makes the plant hold its frames, and the trace is no longer the
        # deterministic one); qemu takes the CPU the host tests leave
        return [
            "nice",
            "-n",
            "19",
            str(self.rootdir / "scripts" / "vcan-vm"),
            "--timeout",
            timeout,
            "--timing",
            "--env",
            f"{INNER_ENV}=1",
            "--env",
            f"{REPORT_ENV}={report_path}",
            "--env",
            "SBW_PHYSICS_JIT=0",  # the tests' offline runs in the inner pytest: pure-Python kernels, as
            # the node processes (numba's start-up costs about 50 s per process in the VM)
            *(
                arg
                for name in FORWARDED_ENV
                if name in os.environ
                for arg in ("--env", f"{name}={os.environ[name]}")
            ),
            "--",
            sys.executable,
            "-m",
            "pytest",
            "-p",
            "no:cacheprovider",
            "-q",
            "-o",
            "addopts=-ra",
            "--durations=0",
            "--durations-min=0.5",
            "--rootdir",
            str(self.rootdir),
            *self.nodeids,
        ]

    def precompile(self) -> None:
        """Byte-compile the project's packages on the host before the VM reads them: a clean clone has
        .pyc files only for what collection imported, and the guest (TCG, over 9p) would otherwise
        compile each node module itself, in every node process that imports it before the first
        one wrote its cache. The same Python version, so the guest uses these files as they are."""
        import compileall

        for package in PRECOMPILED:
            compileall.compile_dir(self.rootdir / package, quiet=1, workers=1)

    def run(self) -> None:
        self.precompile()
        work = self.rootdir / ".vm"
        work.mkdir(exist_ok=True)
        report_path = work / f"socketcan-report-{os.getpid()}.json"
        self.log_path = work / "socketcan-inner.log"
        report_path.unlink(missing_ok=True)
        t0 = time.monotonic()
        self._proc = subprocess.Popen(
            self.command(report_path),
            cwd=self.rootdir,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        stdout, stderr = self._proc.communicate()
        done = subprocess.CompletedProcess(self._proc.args, self._proc.returncode, stdout, stderr)
        self.wall_s = time.monotonic() - t0
        self.log_path.write_text(done.stdout + "\n--- stderr ---\n" + done.stderr)
        tail = [line for line in done.stdout.splitlines() if line.strip()]
        self.summary = tail[-1].strip("= ") if tail else ""
        timing = re.search(r"vcan-vm: timing: (.*)", done.stderr)
        self.timing = timing.group(1) if timing else ""
        errors = re.findall(r"vcan-vm: error: (.*)", done.stderr)
        if errors:
            self.error = errors[0]
        try:
            self.results = json.loads(report_path.read_text())
            report_path.unlink()
        except (OSError, ValueError):
            self.results = {}
            if self.error is None:
                self.error = (
                    f"the inner pytest wrote no report (exit {done.returncode}); "
                    f"stderr: {done.stderr.strip()[-800:]}"
                )

    def result_for(self, nodeid: str) -> dict:
        if self._thread is not None:
            self._thread.join()
        if self.results is None:
            self.run()
        if nodeid in self.results:
            return self.results[nodeid]
        why = self.error or "the inner run did not report this test"
        return {
            "outcome": "failed",
            "ran": False,
            "text": f"[did not run inside the vcan VM] {why} (log: {self.log_path})",
        }


class VmTwinItem(pytest.Item):
    """Stands in, on the host, for one test that runs inside the VM."""

    def __init__(self, *, group: VmGroupRun, original: pytest.Item, **kwargs):
        super().__init__(**kwargs)
        self.group = group
        self._location = original.location
        self.own_markers.extend(original.own_markers)
        self.keywords.update(original.keywords)

    def runtest(self) -> None:
        result = self.group.result_for(self.nodeid)
        outcome, text = result["outcome"], result.get("text", "")
        if outcome == "passed":
            return
        if outcome == "skipped":
            pytest.skip(f"[inside the vcan VM] {text}")
        if outcome == "xfailed":
            pytest.xfail(f"[inside the vcan VM] {text}")
        if result.get("ran", True):
            text = f"[this test ran inside the vcan VM and failed there]\n{text}"
        raise VmTwinFailure(text)

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, VmTwinFailure):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self._location[0], self._location[1], self._location[2]


class InnerReport:
    """Plugin of the inner run: one record per node id, written as JSON at the end of the session."""

    def __init__(self, path: str):
        self.path = path
        self.records: dict[str, dict] = {}

    def pytest_runtest_logreport(self, report) -> None:
        record = self.records.setdefault(report.nodeid, {"outcome": "passed", "text": ""})
        if record["outcome"] == "failed":
            return
        if hasattr(report, "wasxfail"):
            if report.skipped:
                record.update(outcome="xfailed", text=report.wasxfail)
            return
        if report.failed:
            record.update(outcome="failed", text=f"({report.when}) {report.longreprtext}")
        elif report.skipped and record["outcome"] == "passed":
            reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
            record.update(outcome="skipped", text=reason)

    def pytest_sessionfinish(self, session) -> None:
        Path(self.path).write_text(json.dumps(self.records, indent=1))
