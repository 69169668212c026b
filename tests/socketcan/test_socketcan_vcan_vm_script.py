"""scripts/vcan-vm itself, driven from the host: exit status, output streams, environment, failures.

Marked vm_host: these always run on the host (they boot their own VMs, about 13 s each under TCG).
"""

import os
import re
import subprocess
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


def _vcan_vm(tmp_path, *args, timeout_s=300):
    """scripts/vcan-vm ARGS with one vCPU: what these tests check is the script, and they run beside the
    SocketCAN group's own VM on the host's two cores (a second vCPU only adds the guest's SMP bring-up)."""
    env = dict(os.environ, TMPDIR=str(tmp_path), SBW_TEST_SECRET="kept-out")
    return subprocess.run(
        [str(VCAN_VM), "--smp", "1", *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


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


def test_command_status_streams_environment_and_devices(tmp_path):
    script = (
        'echo "out $SBW_TEST_PASSED ${SBW_TEST_SECRET:-unset} $VCAN_VM"; echo to-stderr >&2; pwd; '
        "cat /sys/class/net/vcan0/mtu /sys/class/net/vcan1/mtu; exit 7"
    )
    done = _vcan_vm(tmp_path, "--timing", "--env", "SBW_TEST_PASSED=yes", "--", "sh", "-c", script)
    assert done.returncode == 7, done.stderr
    assert done.stdout.splitlines() == ["out yes unset 1", str(tmp_path), "72", "72"]
    assert done.stderr.splitlines()[0] == "to-stderr"
    timing = re.search(r"vcan-vm: timing: boot ([\d.]+) s, command ([\d.]+) s, total ([\d.]+) s", done.stderr)
    assert timing, done.stderr
    assert 0 < float(timing.group(1)) < 120
    assert not list(tmp_path.glob("vcanvm-job-*"))  # job directory removed
    assert not _qemu_left_over(tmp_path)


def test_a_failure_inside_the_vm_is_one_error_line_and_status_125(tmp_path):
    done = _vcan_vm(tmp_path, "--vcan", "name-far-too-long-for-linux", "--", "true")
    assert done.returncode == 125
    errors = [line for line in done.stderr.splitlines() if line.startswith("vcan-vm: error:")]
    assert len(errors) == 1 and "ip link add dev name-far-too-long-for-linux" in errors[0], done.stderr
    assert not _qemu_left_over(tmp_path)


def test_wall_clock_timeout_kills_qemu_with_status_124(tmp_path):
    done = _vcan_vm(tmp_path, "--timeout", "4", "--", "sleep", "600", timeout_s=60)
    assert done.returncode == 124
    assert "vcan-vm: error: timeout after 4 s" in done.stderr
    assert not _qemu_left_over(tmp_path)
