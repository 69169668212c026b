"""The `socketcan` test group: tests on a real SocketCAN vcan0/vcan1, wherever they can get one.

Modes, chosen once per session (SBW_HIL_SOCKETCAN=auto|native|vm|skip forces one; default auto):
  native  vcan0 and vcan1 exist (up, MTU 72), or can be created here (`ip link add ... type vcan` as
          root): the tests run in this process. This is a user's Linux box, and the inside of the VM.
  vm      no CAN in this kernel, but scripts/vcan-vm can run (qemu installed or installable): each
          test is replaced by a twin that reports the result of the same test run inside the VM (the
          whole selection runs there once; see socketcan_vm_twin.py).
  skip    neither: the tests skip, and the terminal summary says loudly that they did NOT run and why.
Tests marked `vm_host` drive scripts/vcan-vm themselves and always run on the host.

Fixtures for the tests of this folder: vcan_channel ("vcan0"), vcan_second_channel ("vcan1"),
candump_capture (factory: candump_capture("vcan0") -> started CandumpCapture), cangw_rules
(CangwRules, flushed after the test), scratch_vcan (factory: a temporary vcan device, deleted after).
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import pytest

if os.environ.get("SBW_HIL_SOCKETCAN_INNER") == "1":
    # the inner run inside the test VM writes no MF4: keep asammdf (and pandas with it) out of `import can`
    # and `import cantools` in this process, as every node process does; measured in the VM, `import can`
    # took 52 s with asammdf installed and `Protocol.load()` (cantools) 51 s
    from emulator.nodes.canlog import skip_mf4_support

    skip_mf4_support([])

from socketcan_support import CandumpCapture, CangwRules, create_vcan, delete_vcan, usable_vcan
from socketcan_vm_twin import INNER_ENV, REPORT_ENV, InnerReport, VmGroupRun, VmTwinItem

HERE = Path(__file__).resolve().parent
CHANNELS = ("vcan0", "vcan1")
MODE_ENV = "SBW_HIL_SOCKETCAN"


@dataclass
class GroupState:
    mode: str = "unused"  # native | vm | skip | unused (no socketcan test selected)
    reason: str = ""
    created: list[str] = field(default_factory=list)
    vm_group: VmGroupRun | None = None
    counted: int = 0


_STATE_KEY = pytest.StashKey[GroupState]()


def _native_vcans(state: GroupState) -> tuple[bool, str]:
    reasons = []
    for dev in CHANNELS:
        ok, why = usable_vcan(dev)
        if ok:
            continue
        if "does not exist" in why:
            ok, why = create_vcan(dev)
            if ok:
                state.created.append(dev)
                continue
        reasons.append(why)
    return (not reasons), "; ".join(reasons)


def _vm_possible(rootdir: Path) -> tuple[bool, str]:
    script = rootdir / "scripts" / "vcan-vm"
    if not script.exists():
        return False, f"{script} missing"
    done = subprocess.run([str(script), "--check"], capture_output=True, text=True)
    return done.returncode == 0, done.stdout.strip() or done.stderr.strip()


def _choose_mode(config, state: GroupState) -> None:
    forced = os.environ.get(MODE_ENV, "auto")
    if os.environ.get(INNER_ENV) == "1":
        ok, why = _native_vcans(state)
        state.mode, state.reason = "native", ("inside the vcan VM" if ok else f"inside the VM but {why}")
        return
    if forced == "skip":
        state.mode, state.reason = "skip", f"{MODE_ENV}=skip"
        return
    if forced in ("auto", "native"):
        ok, why_native = _native_vcans(state)
        if ok or forced == "native":
            state.mode, state.reason = "native", ("on this machine's vcan0/vcan1" if ok else why_native)
            return
    else:
        why_native = f"{MODE_ENV}={forced}"
    ok, why_vm = _vm_possible(Path(config.rootpath))
    if ok:
        state.mode, state.reason = "vm", why_vm
    else:
        state.mode, state.reason = "skip", f"no native vcan0 ({why_native}) and no VM ({why_vm})"


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "vm_host: drives scripts/vcan-vm itself; always runs on the host")
    config.stash[_STATE_KEY] = GroupState()
    if os.environ.get(INNER_ENV) == "1" and os.environ.get(REPORT_ENV):
        config.pluginmanager.register(InnerReport(os.environ[REPORT_ENV]), "sbw_socketcan_inner_report")


def _in_group(item) -> bool:
    return HERE in Path(str(item.path)).resolve().parents


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(session, config, items) -> None:
    ours = [item for item in items if _in_group(item)]
    if not ours:
        return
    state = config.stash[_STATE_KEY]
    for item in ours:
        item.add_marker(pytest.mark.socketcan)
    in_vm_items = [item for item in ours if item.get_closest_marker("vm_host") is None]
    if not in_vm_items:
        return
    _choose_mode(config, state)
    state.counted = len(in_vm_items)
    if state.mode == "skip":
        for item in in_vm_items:
            item.add_marker(pytest.mark.skip(reason=f"SocketCAN not available: {state.reason}"))
    elif state.mode == "vm":
        state.vm_group = VmGroupRun(
            rootdir=Path(config.rootpath), nodeids=[item.nodeid for item in in_vm_items]
        )
        twins = {
            id(item): VmTwinItem.from_parent(item.parent, name=item.name, group=state.vm_group, original=item)
            for item in in_vm_items
        }
        items[:] = [twins.get(id(item), item) for item in items]
        if not config.option.collectonly:
            state.vm_group.start()


def pytest_unconfigure(config) -> None:
    state = config.stash.get(_STATE_KEY, None)
    if state is not None:
        if state.vm_group is not None:
            state.vm_group.stop()
        for dev in state.created:
            delete_vcan(dev)


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    state = config.stash.get(_STATE_KEY, None)
    if state is None or state.mode == "unused" or os.environ.get(INNER_ENV) == "1":
        return
    write = terminalreporter.write_sep
    if state.mode == "skip":
        write(
            "!", f"SocketCAN tests did NOT run ({state.counted} skipped): {state.reason}", red=True, bold=True
        )
    elif state.mode == "vm":
        group = state.vm_group
        if group is None or group.results is None:
            write("-", "SocketCAN tests: the vcan VM was not started (no twin ran)", yellow=True)
        else:
            line = (
                f"SocketCAN tests ran inside the vcan VM ({group.timing or 'no timing'}; "
                f"wall {group.wall_s:.1f} s): {group.summary or 'no inner summary'}; log {group.log_path}"
            )
            bad = group.error is not None
            write(
                "=" if not bad else "!",
                line + (f"; VM error: {group.error}" if bad else ""),
                green=not bad,
                red=bad,
                bold=bad,
            )
    else:
        write("-", f"SocketCAN tests ran natively ({state.reason})")


def _require_native(config) -> None:
    state = config.stash[_STATE_KEY]
    if state.mode != "native":
        pytest.skip(f"SocketCAN fixtures need native vcan (mode {state.mode}: {state.reason})")


def _usable_channel(config, index: int) -> str:
    _require_native(config)
    ok, why = usable_vcan(CHANNELS[index])
    if not ok:
        pytest.fail(f"{CHANNELS[index]} unusable: {why}")
    return CHANNELS[index]


@pytest.fixture(scope="session")
def demo_offline(tmp_path_factory):
    """`sbw-hil offline` of scenarios/demo.toml for DEMO_TICKS: the reference whose trace.csv the demo runs
    on vcan0 must equal byte for byte (lockstep == offline on every bus). Made once for the folder: in the
    TCG VM every process start costs a minute or more."""
    from socketcan_bench_support import DEMO_TICKS, SINGLE_RATE, RunDir, sbw

    out = tmp_path_factory.mktemp("demo-offline") / "offline"
    done = sbw(
        "offline", "scenarios/demo.toml", "--out", str(out), "--no-figures", "--quiet",
        "--set", f"duration_s={DEMO_TICKS / 1000}", *SINGLE_RATE,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return RunDir(out)


@pytest.fixture(scope="session")
def vcan_channel(pytestconfig) -> str:
    """The main vcan device (up, CAN FD MTU), "vcan0"."""
    return _usable_channel(pytestconfig, 0)


@pytest.fixture(scope="session")
def vcan_second_channel(pytestconfig) -> str:
    """The second vcan device (up, CAN FD MTU), "vcan1": a node's own segment for cangw faults."""
    return _usable_channel(pytestconfig, 1)


@pytest.fixture
def candump_capture():
    """Factory: candump_capture("vcan0", ...) starts `candump -L` on those channels, ready to capture."""
    started: list[CandumpCapture] = []

    def start(*channels: str, extra_args: tuple[str, ...] = ()) -> CandumpCapture:
        capture = CandumpCapture(*channels, extra_args=extra_args).start()
        started.append(capture)
        return capture

    yield start
    for capture in started:
        capture.stop()


@pytest.fixture
def cangw_rules():
    """CangwRules; every cangw rule is flushed before and after the test (one global kernel table)."""
    rules = CangwRules()
    rules.flush()
    yield rules
    rules.flush()


@pytest.fixture
def scratch_vcan(pytestconfig):
    """Factory: scratch_vcan("sbwtest0") creates a vcan device for this test only (needs root)."""
    _require_native(pytestconfig)
    made: list[str] = []

    def make(name: str) -> str:
        ok, why = create_vcan(name)
        if not ok:
            pytest.skip(f"cannot create vcan device {name}: {why}")
        made.append(name)
        return name

    yield make
    for name in made:
        delete_vcan(name)
