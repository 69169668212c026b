"""SocketCAN helpers for the `socketcan` test group: vcan devices, candump captures, cangw rules.

Everything here talks to the real kernel (ip, tc, candump, cangw, /sys, /proc); nothing is imitated.
Used by conftest.py's fixtures, importable by the bench tests in this folder.
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ARPHRD_CAN = 280  # /sys/class/net/DEV/type of a CAN device
IFF_UP = 0x1
IFF_ECHO = 0x40000  # the driver loops sent frames back (after the qdisc); vcan's echo=1
CANFD_MTU = 72
READY_WAIT_S = 20.0  # how long a started candump may take to bind (TCG VM: exec over 9p is slow)


def _sysfs(dev: str, name: str) -> str | None:
    try:
        return Path(f"/sys/class/net/{dev}/{name}").read_text().strip()
    except OSError:
        return None


@dataclass(frozen=True)
class VcanState:
    exists: bool
    is_can: bool = False
    up: bool = False
    mtu: int = 0
    echo: bool = False


def vcan_state(dev: str) -> VcanState:
    """What /sys says about network device DEV."""
    dev_type = _sysfs(dev, "type")
    if dev_type is None:
        return VcanState(exists=False)
    flags = int(_sysfs(dev, "flags") or "0", 16)
    return VcanState(
        exists=True,
        is_can=int(dev_type) == ARPHRD_CAN,
        up=bool(flags & IFF_UP),
        mtu=int(_sysfs(dev, "mtu") or "0"),
        echo=bool(flags & IFF_ECHO),
    )


def usable_vcan(dev: str) -> tuple[bool, str]:
    """Whether DEV is an up CAN device with the CAN FD MTU; the reason if not."""
    state = vcan_state(dev)
    if not state.exists:
        return False, f"{dev} does not exist"
    if not state.is_can:
        return False, f"{dev} is not a CAN device"
    if not state.up:
        return False, f"{dev} is down"
    if state.mtu != CANFD_MTU:
        return False, f"{dev} has MTU {state.mtu}, not {CANFD_MTU} (CAN FD)"
    return True, ""


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True)


def create_vcan(dev: str, mtu: int = CANFD_MTU) -> tuple[bool, str]:
    """`ip link add dev DEV type vcan`, MTU, up (after `modprobe vcan`, which may fail harmlessly)."""
    if shutil.which("ip") is None:
        return False, "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return False, "not root (creating a vcan device needs CAP_NET_ADMIN)"
    if shutil.which("modprobe"):
        _run(["modprobe", "vcan"])
    for argv in (
        ["ip", "link", "add", "dev", dev, "type", "vcan"],
        ["ip", "link", "set", dev, "mtu", str(mtu)],
        ["ip", "link", "set", dev, "up"],
    ):
        done = _run(argv)
        if done.returncode != 0:
            if argv[2] != "add":
                _run(["ip", "link", "del", dev])
            return False, f"`{' '.join(argv)}`: {done.stderr.strip() or done.returncode}"
    return True, ""


def delete_vcan(dev: str) -> None:
    _run(["ip", "link", "del", dev])


def _waiting_in_select(pid: int) -> bool:
    try:
        wchan = Path(f"/proc/{pid}/wchan").read_text().strip()
    except OSError:
        return False
    return "select" in wchan or "poll" in wchan


class CandumpCapture:
    """`candump -L CHANNEL...` as a child process, started by the test itself.

    Ready when candump waits in select(): it only gets there after binding its socket, so no frame
    sent after start() returns is missed. Its stdout is line-buffered (stdbuf -oL) and read by a
    thread, so wait_for(n) can tell when n frames have been logged: frames reach candump after
    send() returns (netif_rx backlog, gateways), so a test that knows its count waits for it before
    stop(). The socket receive buffer is raised (-r) because a slow (TCG) candump otherwise loses
    frames of a burst. messages() parses the lines with python-can's CanutilsLogReader.
    """

    RCVBUF_BYTES = 8 * 1024 * 1024

    def __init__(self, *channels: str, extra_args: tuple[str, ...] = ()):
        self.channels = channels
        prefix = ["stdbuf", "-oL"] if shutil.which("stdbuf") else []
        self._argv = [*prefix, "candump", "-L", "-r", str(self.RCVBUF_BYTES), *extra_args, *channels]
        self._process: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._grew = threading.Condition()
        self.lines: list[str] = []
        self.stderr = ""

    def start(self) -> CandumpCapture:
        self._process = subprocess.Popen(
            self._argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self._reader = threading.Thread(target=self._read, args=(self._process.stdout,), daemon=True)
        self._reader.start()
        deadline = time.monotonic() + READY_WAIT_S
        while not _waiting_in_select(self._process.pid):
            if self._process.poll() is not None:
                raise RuntimeError(
                    f"candump exited with {self._process.returncode}: {self._process.stderr.read()}"
                )
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"candump did not bind within {READY_WAIT_S} s")
            time.sleep(0.005)
        return self

    def _read(self, stream) -> None:
        for line in stream:
            if line.strip():
                with self._grew:
                    self.lines.append(line.rstrip("\n"))
                    self._grew.notify_all()

    def wait_for(self, count: int, timeout_s: float = 20.0) -> bool:
        """Wait until at least COUNT frames are logged; False on timeout."""
        with self._grew:
            return self._grew.wait_for(lambda: len(self.lines) >= count, timeout_s)

    def stop(self, expect: int | None = None, timeout_s: float = 20.0) -> list[str]:
        """Stop candump (after waiting for EXPECT frames, if given) and return the logged lines."""
        if self._process is None:
            return self.lines
        if expect is not None:
            self.wait_for(expect, timeout_s)
        if self._process.poll() is None:
            self._process.send_signal(signal.SIGINT)
        try:
            self._process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._reader.join(10)
        self.stderr = self._process.stderr.read()
        self._process = None
        return self.lines

    def messages(self):
        import can  # python-can; imported lazily so the conftest stays light

        return list(can.io.CanutilsLogReader(io.StringIO("\n".join(self.lines) + "\n")))

    def __enter__(self) -> CandumpCapture:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


@dataclass
class CangwRules:
    """Adds cangw rules; flush() removes every rule (the kernel has one global rule table)."""

    added: list[list[str]] = field(default_factory=list)

    def add(self, *args: str) -> None:
        done = _run(["cangw", "-A", *args])
        if done.returncode != 0:
            raise RuntimeError(
                f"cangw -A {' '.join(args)} failed: {done.stderr.strip() or done.stdout.strip()}"
            )
        self.added.append(list(args))

    def listing(self) -> str:
        return _run(["cangw", "-L"]).stdout

    def flush(self) -> None:
        _run(["cangw", "-F"])
        self.added.clear()


def crc8_table(polynomial: int) -> list[int]:
    """The 256-entry MSB-first table of an 8-bit CRC (what cangw -c takes)."""
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ polynomial) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table
