"""Boot the VM with qemu (TCG), stream the job's output, enforce a wall-clock timeout.

The console (ttyS0) is qemu's stdout (`-nographic`, stdin /dev/null): it carries the kernel's
errors and the guest's VCANVM_READY / VCANVM_EXIT / VCANVM_ERROR lines. The job's stdout and stderr
travel on two virtio serial ports that qemu writes into the job directory's files; they are not
ttys (a program inside sees a pipe-like file, as with subprocess). qemu never outlives run_vm().
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from vcanvm.job import Job
from vcanvm.kernel import Kernel

EXIT_TIMEOUT = 124  # like timeout(1)
EXIT_VM_FAILURE = 125  # the VM could not run the command (boot, module, qemu); one error line says why
POWEROFF_GRACE_S = 15.0  # after VCANVM_EXIT/ERROR, how long qemu may take to power off before it is killed


#: the guest CPU model. Nehalem (x86-64-v2: SSE4.2 and POPCNT, numpy's baseline) rather than "max": the
#: guest's libraries then take their SSE code paths instead of AVX2 / AVX-512 ones, which TCG emulates at a
#: higher cost. Measured (loaded host, the same job: numpy + cantools + python-can + the DBC, then two
#: 100-tick `sbw-hil offline` runs): qemu CPU 91 s with Nehalem against 122 s with max; a first pair 105 s
#: against 122 s
DEFAULT_CPU = "Nehalem"


@dataclass(frozen=True)
class QemuSettings:
    memory: str = "3G"
    smp: int = 2
    cpu: str = DEFAULT_CPU
    timeout_s: float = 1800.0
    verbose: bool = False  # copy the VM console to stderr as it arrives


@dataclass
class VmResult:
    exit_status: int
    error: str | None = None  # one line when the VM failed (exit_status 124 or 125)
    boot_s: float | None = None  # qemu start -> VCANVM_READY (command about to start)
    command_s: float | None = None  # VCANVM_READY -> VCANVM_EXIT
    total_s: float = 0.0  # qemu start -> qemu gone
    warnings: list[str] = field(default_factory=list)


def qemu_command(kernel: Kernel, initramfs: Path, job: Job, settings: QemuSettings) -> list[str]:
    cmdline = f"console=ttyS0 quiet panic=-1 VCANVM_JOBDIR={job.directory}"
    return [
        "qemu-system-x86_64",
        "-machine",
        "accel=tcg",
        "-cpu",
        settings.cpu,
        "-m",
        settings.memory,
        "-smp",
        str(settings.smp),
        "-nographic",
        "-no-reboot",
        "-net",
        "none",
        "-kernel",
        kernel.image_path,
        "-initrd",
        str(initramfs),
        "-append",
        cmdline,
        "-virtfs",
        "local,path=/,mount_tag=hostroot,security_model=passthrough,id=hostroot,multidevs=remap",
        "-device",
        "virtio-serial-pci,id=vcanvmser",
        "-chardev",
        f"file,id=jobout,path={job.stdout_path}",
        "-device",
        "virtserialport,bus=vcanvmser.0,chardev=jobout,name=stdout",
        "-chardev",
        f"file,id=joberr,path={job.stderr_path}",
        "-device",
        "virtserialport,bus=vcanvmser.0,chardev=joberr,name=stderr",
    ]


class _Console:
    """Reads qemu's stdout (the guest console) in a thread and notes the guest's marker lines."""

    def __init__(self, stream, nonce: str, verbose: bool, t0: float):
        self.lines: list[str] = []
        self.ready_at: float | None = None
        self.exit_at: float | None = None
        self.exit_status: int | None = None
        self.error: str | None = None
        self.panic: str | None = None
        self.warnings: list[str] = []
        self._nonce, self._verbose, self._t0 = nonce, verbose, t0
        self._exit_re = re.compile(rf"VCANVM_EXIT {nonce} (\d+)")
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\r\n")
            self.lines.append(line)
            if self._verbose:
                sys.stderr.write(f"[vm {time.monotonic() - self._t0:7.2f}] {line}\n")
                sys.stderr.flush()
            if f"VCANVM_READY {self._nonce}" in line:
                self.ready_at = time.monotonic()
            elif match := self._exit_re.search(line):
                self.exit_at, self.exit_status = time.monotonic(), int(match.group(1))
            elif "VCANVM_ERROR:" in line and self.error is None:
                self.error = line.split("VCANVM_ERROR:", 1)[1].strip()
            elif "VCANVM_WARNING:" in line:
                self.warnings.append(line.split("VCANVM_WARNING:", 1)[1].strip())
            elif "Kernel panic" in line and self.panic is None:
                self.panic = line.strip()

    def join(self, timeout_s: float) -> None:
        self._thread.join(timeout_s)

    @property
    def finished(self) -> bool:
        return self.exit_status is not None or self.error is not None

    def tail(self, count: int = 8) -> str:
        return " | ".join(line for line in self.lines[-count:] if line.strip())


class _FileStreamer:
    """Copies what qemu appends to a file (a guest serial port) to one of our output streams."""

    def __init__(self, path: Path, sink):
        self._path, self._sink, self._offset = path, sink, 0

    def pump(self) -> None:
        try:
            with open(self._path, "rb") as handle:
                handle.seek(self._offset)
                data = handle.read()
        except FileNotFoundError:
            return
        if data:
            self._offset += len(data)
            self._sink.write(data)
            self._sink.flush()


def _interrupt(signum, frame):
    """SIGTERM while qemu runs: unwind through run_vm's `finally`, which stops qemu."""
    raise KeyboardInterrupt(f"signal {signum}")


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run_vm(
    kernel: Kernel, initramfs: Path, job: Job, settings: QemuSettings, stdout_sink=None, stderr_sink=None
) -> VmResult:
    """Boot, run the job, and return its exit status; qemu is gone when this returns."""
    stdout_sink = stdout_sink or sys.stdout.buffer
    stderr_sink = stderr_sink or sys.stderr.buffer
    streams = [_FileStreamer(job.stdout_path, stdout_sink), _FileStreamer(job.stderr_path, stderr_sink)]
    t0 = time.monotonic()
    deadline = t0 + settings.timeout_s
    process = subprocess.Popen(
        qemu_command(kernel, initramfs, job, settings),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    qemu_stderr: list[bytes] = []
    stderr_thread = threading.Thread(target=lambda: qemu_stderr.append(process.stderr.read()), daemon=True)
    stderr_thread.start()
    console = _Console(process.stdout, job.nonce, settings.verbose, t0)
    timed_out = False
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous_handler = signal.signal(signal.SIGTERM, _interrupt) if in_main_thread else None
    try:
        finished_at = None
        while process.poll() is None:
            for stream in streams:
                stream.pump()
            now = time.monotonic()
            if console.finished and finished_at is None:
                finished_at = now
            if finished_at is not None and now - finished_at > POWEROFF_GRACE_S:
                break
            if now > deadline:
                timed_out = True
                break
            time.sleep(0.05)
    finally:
        _stop(process)
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous_handler)
    console.join(5)
    stderr_thread.join(5)
    for stream in streams:
        stream.pump()
    result = VmResult(
        exit_status=EXIT_VM_FAILURE, total_s=time.monotonic() - t0, warnings=list(console.warnings)
    )
    if console.ready_at is not None:
        result.boot_s = console.ready_at - t0
        if console.exit_at is not None:
            result.command_s = console.exit_at - console.ready_at
    if console.exit_status is not None:
        result.exit_status = console.exit_status
    elif timed_out:
        result.exit_status = EXIT_TIMEOUT
        stage = "the command" if console.ready_at is not None else "the boot"
        result.error = f"timeout after {settings.timeout_s:g} s during {stage}; qemu killed"
    elif console.error is not None:
        result.error = console.error
    elif console.panic is not None:
        result.error = f"kernel panic in the VM: {console.panic}"
    else:
        qemu_err = b"".join(qemu_stderr).decode("utf-8", "replace").strip().replace("\n", " | ")
        result.error = (
            f"qemu exited with status {process.returncode} before the command finished"
            + (f"; qemu: {qemu_err}" if qemu_err else "")
            + (f"; console: {console.tail()}" if console.lines else "")
        )
    return result
