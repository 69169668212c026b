"""scripts/vcan-vm itself, driven from the host: exit status, output streams, environment, failures.

Marked vm_host: these always run on the host (they boot their own VMs, about 13 s each under TCG, all
three at once).
"""

import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VCAN_VM = ROOT / "scripts" / "vcan-vm"

pytestmark = [pytest.mark.vm_host, pytest.mark.slow]


@pytest.fixture(scope="module", autouse=True)
def _vm_possible():
    done = subprocess.run([str(VCAN_VM), "--check"], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"the vcan VM cannot run here: {done.stdout.strip()}")


@dataclass
class VmRun:
    """One `scripts/vcan-vm` process started by the `vm_runs` fixture; `result()` waits for it."""

    directory: Path
    proc: subprocess.Popen
    timeout_s: float
    done: subprocess.CompletedProcess | None = None

    def result(self) -> subprocess.CompletedProcess:
        if self.done is None:
            try:
                out, err = self.proc.communicate(timeout=self.timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                out, err = self.proc.communicate()
                pytest.fail(f"vcan-vm did not end within {self.timeout_s} s: {err}")
            self.done = subprocess.CompletedProcess(self.proc.args, self.proc.returncode, out, err)
        return self.done


STATUS_SCRIPT = (
    'echo "out $SBW_TEST_PASSED ${SBW_TEST_SECRET:-unset} $VCAN_VM"; echo to-stderr >&2; pwd; '
    "cat /sys/class/net/vcan0/mtu /sys/class/net/vcan1/mtu; exit 7"
)
#: test -> (vcan-vm arguments, how long the test waits for it in s)
RUNS = {
    "test_command_status_streams_environment_and_devices": (
        ["--timing", "--env", "SBW_TEST_PASSED=yes", "--", "sh", "-c", STATUS_SCRIPT],
        300.0,
    ),
    "test_a_failure_inside_the_vm_is_one_error_line_and_status_125": (
        ["--vcan", "name-far-too-long-for-linux", "--", "true"],
        300.0,
    ),
    "test_wall_clock_timeout_kills_qemu_with_status_124": (["--timeout", "4", "--", "sleep", "600"], 60.0),
}


@pytest.fixture(scope="module")
def vm_runs(request, tmp_path_factory):
    """The three VMs of this module, started together (each test then checks its own): three boots one
    after the other kept the test process waiting three times as long. One vCPU each: what these tests
    check is the script, and they run beside the SocketCAN group's own VM on the host's two cores
    (measured, boot + a trivial command: 11.2 s of qemu CPU with --smp 1 against 14.6 s with --smp 2)."""
    selected = {item.name for item in request.session.items if item.path == request.path}
    runs = {}
    for name, (args, timeout_s) in RUNS.items():
        if name not in selected:
            continue
        directory = tmp_path_factory.mktemp(name[5:30])
        env = dict(os.environ, TMPDIR=str(directory), SBW_TEST_SECRET="kept-out")
        proc = subprocess.Popen(
            [str(VCAN_VM), "--smp", "1", *args],
            cwd=directory,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        runs[name] = VmRun(directory, proc, timeout_s)
    yield runs
    for run in runs.values():
        if run.proc.poll() is None:
            run.proc.kill()
            run.proc.communicate()


def _qemu_left_over(tmp_path) -> list[str]:
    """Command lines of running processes that mention this test's job directory (qemu's -append)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if "qemu-system" in cmdline and str(tmp_path) in cmdline:
            found.append(cmdline)
    return found


def test_command_status_streams_environment_and_devices(vm_runs, request):
    run = vm_runs[request.node.name]
    done = run.result()
    assert done.returncode == 7, done.stderr
    assert done.stdout.splitlines() == ["out yes unset 1", str(run.directory), "72", "72"]
    assert done.stderr.splitlines()[0] == "to-stderr"
    timing = re.search(r"vcan-vm: timing: boot ([\d.]+) s, command ([\d.]+) s, total ([\d.]+) s", done.stderr)
    assert timing, done.stderr
    assert 0 < float(timing.group(1)) < 120
    assert not list(run.directory.glob("vcanvm-job-*"))  # job directory removed
    assert not _qemu_left_over(run.directory)


def test_a_failure_inside_the_vm_is_one_error_line_and_status_125(vm_runs, request):
    run = vm_runs[request.node.name]
    done = run.result()
    assert done.returncode == 125
    errors = [line for line in done.stderr.splitlines() if line.startswith("vcan-vm: error:")]
    assert len(errors) == 1 and "ip link add dev name-far-too-long-for-linux" in errors[0], done.stderr
    assert not _qemu_left_over(run.directory)


def test_wall_clock_timeout_kills_qemu_with_status_124(vm_runs, request):
    run = vm_runs[request.node.name]
    done = run.result()
    assert done.returncode == 124
    assert "vcan-vm: error: timeout after 4 s" in done.stderr
    assert not _qemu_left_over(run.directory)
