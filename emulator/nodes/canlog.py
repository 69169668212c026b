"""CAN log files through python-can: `can.Logger` writes them, `can.LogReader` reads them.

The run directory's `can.log` is exactly candump `-L`: `(1700000000.123456) vcan0 123#DEADBEEF`, CAN FD
`123##1<data>`, no trailing direction flag. It is written by `CandumpWriter`, a python-can writer (a
`can.io.BaseIOHandler`, so file handling and flushing are python-can's) whose line is our own
`emulator.protocol.candump.format_message`: python-can's `CanutilsLogWriter` appends ` R`/` T` to every
line, which strict candump -L readers refuse, and our formatter measured 5.2 us per frame against 6.3 us
for python-can's writer. Every extra `--log FILE` is written by the writer python-can picks for FILE's
extension (a `.log` extra keeps python-can's own form, flag included: the user asked for that writer);
only formats that keep a CAN FD frame whole (ID, data up to 64 bytes, FD and BRS flags) are accepted:

| extension | writer (python-can) | tool |
|---|---|---|
| `.log` | CanutilsLogWriter | candump / canplayer / cantools |
| `.asc` | ASCWriter | Vector CANalyzer / CANoe |
| `.blf` | BLFWriter | Vector CANalyzer / CANoe |
| `.mf4` | MF4Writer (needs asammdf: `pip install sbw-hil[mf4]`), from can.log at the end | asammdf, CANape |

python-can's `.csv` writer drops the FD flag, its `.trc` writer refuses CAN FD, `.db` (SQLite) stores no
FD flag and `.txt` is a printout: those are refused with one line.
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from emulator.errors import UsageError

#: extensions whose python-can writer keeps CAN FD frames intact
FD_LOG_FORMATS = (".log", ".asc", ".blf", ".mf4")
#: how often an open log is flushed to its file (s): `tail -f can.log | cantools decode ...` keeps up
FLUSH_PERIOD_S = 0.1
#: formats written from the run's candump log when the logs close, not frame by frame during the run:
#: python-can's MF4Writer took 176 us per frame here (scripts/bench_logs.py), more than the 100 us a frame
#: has at the bench's 10 frames per 1 ms tick, and asammdf writes the file only when it closes anyway
DEFERRED_FORMATS = (".mf4",)
#: wall time per frame to allow for writing a deferred log at the end (s): 176 us measured, with margin
DEFERRED_S_PER_FRAME = 400e-6
#: frames per bench tick on the bus of the CAN cycle (10 messages per tick, heartbeats aside)
FRAMES_PER_TICK = 10
#: io frames per io period on the two-rate bench (each motor's sense frame and its ECU's duty frame)
IO_FRAMES_PER_IO_PERIOD = 4


def closing_time_s(paths, n_ticks: int, io_per_tick: int = 1) -> float:
    """How long closing these logs may take after a run of `n_ticks` with `io_per_tick` io periods per tick
    (the deferred ones are written then): the CAN cycle's frames plus, on the two-rate bench, the io frames
    of the io periods after each tick's first (that one's sense and duty frames are among the 10)."""
    deferred = sum(1 for p in paths if Path(p).suffix.lower() in DEFERRED_FORMATS)
    per_tick = FRAMES_PER_TICK + IO_FRAMES_PER_IO_PERIOD * (io_per_tick - 1)
    return deferred * n_ticks * per_tick * DEFERRED_S_PER_FRAME


def skip_mf4_support(logs) -> None:
    """Keep asammdf out of this process when no log in `logs` is an MF4 file.

    python-can's `can.io` imports asammdf (and with it pandas) at `import can` whenever it is installed:
    measured, `import can` took 0.69 s of CPU with asammdf on the host and 0.14 s without, and 67 s with it
    in the TCG test VM (57 s of it asammdf), where four node processes start in parallel. Only a fresh
    process is changed (one that has not imported python-can yet), so a test process that did is left as
    it is."""
    import sys

    if any(Path(p).suffix.lower() == ".mf4" for p in logs):
        return
    if "can" not in sys.modules and "asammdf" not in sys.modules:
        sys.modules["asammdf"] = None  # type: ignore[assignment]  # `import asammdf` -> ImportError


class LogFormatError(UsageError):
    """A log file name whose format python-can cannot write with CAN FD frames intact."""


def check_log_path(path: str | Path) -> Path:
    """`path` as a Path if its extension names a format that holds CAN FD frames; LogFormatError else."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FD_LOG_FORMATS:
        raise LogFormatError(
            f"--log {path}: {suffix or 'no extension'} cannot hold CAN FD frames "
            f"(use one of {', '.join(FD_LOG_FORMATS)})"
        )
    if suffix == ".mf4":
        try:
            import asammdf  # noqa: F401
        except ImportError:
            raise LogFormatError(f"--log {path}: MF4 needs asammdf (pip install 'sbw-hil[mf4]')") from None
    return path


def _dbc_file() -> str | None:
    from emulator.protocol import default_dbc_dir

    files = sorted(default_dbc_dir().glob("*.dbc"))
    return str(files[0]) if len(files) == 1 else None


def _open_writer(path: Path, channel: str):
    import can

    path.parent.mkdir(parents=True, exist_ok=True)
    kwargs: dict = {}
    if path.suffix.lower() == ".log":
        kwargs["channel"] = channel  # ASC, BLF, MF4 number their channels from the frame's own
    elif path.suffix.lower() == ".mf4":
        kwargs["database"] = _dbc_file()  # attached, so asammdf decodes the file on its own
    try:
        return can.Logger(path, **kwargs)
    except (OSError, ValueError) as exc:
        raise UsageError(f"cannot write log {path}: {exc}") from None


class LogWriters:
    """Every log of a run (can.log and the `--log` extras) as python-can writers, fed one frame at a time,
    flushed at least every FLUSH_PERIOD_S. `channel` names the bus in the log when a frame carries none.
    `candump_log` (the run's can.log) is written by CandumpWriter, `paths` (the extras) by can.Logger.
    A DEFERRED_FORMATS log is written from can.log (or the first `.log` of `paths`) when the logs stop.
    `write` raises CandumpFormatError (nothing written) for a frame that has no candump line."""

    def __init__(self, paths: list[Path], channel: str, candump_log: Path | None = None) -> None:
        self.paths = [check_log_path(p) for p in paths]
        self.channel = channel
        source = candump_log or next((p for p in self.paths if p.suffix.lower() == ".log"), None)
        self.source = source
        self.deferred = [p for p in self.paths if source is not None and p.suffix.lower() in DEFERRED_FORMATS]
        self.writers: list = []
        try:
            if candump_log is not None:
                from emulator.nodes.candump_writer import CandumpWriter  # imports python-can

                candump_log.parent.mkdir(parents=True, exist_ok=True)
                try:
                    self.writers.append(CandumpWriter(candump_log, channel=channel))
                except OSError as exc:
                    raise UsageError(f"cannot write log {candump_log}: {exc}") from None
            for path in self.paths:
                if path not in self.deferred:
                    self.writers.append(_open_writer(path, channel))
        except UsageError:
            self.stop()
            raise
        self._next_flush = time.monotonic() + FLUSH_PERIOD_S

    def write(self, msg) -> None:
        for writer in self.writers:
            writer.on_message_received(msg)
        if time.monotonic() >= self._next_flush:
            self.flush()

    def flush(self) -> None:
        """Push what is buffered to the files (a BLF writer closes its current container)."""
        for writer in self.writers:
            flush_container = getattr(writer, "_flush", None)  # BLFWriter: compress the pending objects
            if flush_container is not None and getattr(writer, "_buffer_size", 0):
                flush_container()
            file = getattr(writer, "file", None)
            if file is not None and hasattr(file, "flush") and not getattr(file, "closed", False):
                file.flush()
        self._next_flush = time.monotonic() + FLUSH_PERIOD_S

    def stop(self) -> None:
        """Close every log (complete lines and containers only), then write the deferred ones from can.log."""
        for writer in self.writers:
            writer.stop()
        self.writers = []
        for path in self.deferred:
            writer = _open_writer(path, self.channel)
            try:
                for msg in _messages(self.source):
                    writer.on_message_received(msg)
            finally:
                writer.stop()
        self.deferred = []


def _messages(path: Path):
    import can

    with can.LogReader(path) as reader:
        yield from reader


@dataclass(frozen=True)
class LoggedFrame:
    """One frame of a log, as `can.LogReader` gives it."""

    timestamp_s: float
    channel: str | None
    frame_id: int
    data: bytes
    is_extended: bool
    is_fd: bool
    bitrate_switch: bool
    is_error: bool
    is_remote: bool


#: one can.log line in the strict form this bench writes (candump -L data frame, classical `ID#HEX` or FD
#: `ID##<flags>HEX`, upper-case hex, an ID below the error flag, a printable channel): python-can's
#: `CanutilsLogReader` reads every such line as exactly one frame of that channel and ID, so a file made
#: only of them needs no per-line parse; any other line is left to python-can to judge
#: (possessive quantifiers where what follows cannot be matched by what they repeat: the same lines, no
#: backtracking state; measured 0.075 s instead of 0.12 s for the 86,000 lines of a 1 s two-rate run)
_STRICT_CANDUMP_LINE = re.compile(
    rb"\(\d++\.\d++\) ([\x21-\x7e]++) ([0-9A-F]{3}|[01][0-9A-F]{7})#(?:#[0-9])?(?:[0-9A-F][0-9A-F])*+\n"
)
#: the same line, anchored at a line start in a block of many (`count_strict_candump`)
_STRICT_CANDUMP_LINES = re.compile(b"(?m)^" + _STRICT_CANDUMP_LINE.pattern)
_READ_BLOCK_BYTES = 1 << 22


def count_strict_candump(path: str | Path) -> Counter[tuple[str, int]] | None:
    """Frames per (channel as `read_log` names it, frame ID) of a can.log whose every line has the strict
    form above, or None as soon as one line has not (the caller then reads it with python-can).

    Why: python-can's reader costs 12 us a line and the per-line check of a run's can.log 43 us; the
    two-rate bench writes 86,000 lines per simulated second (20 kHz io frames), so reading its can.log
    back after the run cost more than the run. A regular-expression match is about 1 us a line; one
    `findall` per 4 MiB block (no Python loop per line) is 0.9 us a line."""
    counts: Counter[tuple[bytes, bytes]] = Counter()
    find = _STRICT_CANDUMP_LINES.findall
    with open(path, "rb") as fh:
        rest = b""
        while True:
            block = fh.read(_READ_BLOCK_BYTES)
            if not block:
                if rest:  # a last line without its newline is not in the strict form
                    return None
                break
            block = rest + block
            end = block.rfind(b"\n") + 1
            rest = block[end:]
            found = find(block, 0, end)
            # each match is one whole line (no part of the pattern matches a newline but its last one), so
            # as many matches as lines means that every line has the strict form
            if len(found) != block.count(b"\n", 0, end):
                return None
            counts.update(found)
    out: Counter[tuple[str, int]] = Counter()
    for (channel, frame_id), n in counts.items():
        name = channel.decode("ascii")
        out[(str(int(name)) if name.isdigit() else name, int(frame_id, 16))] += n  # python-can: "01" -> 1
    return out


def read_log(path: str | Path) -> Iterator[LoggedFrame]:
    """Every frame of a log file in any format python-can reads (can.LogReader), in file order."""
    import can

    path = Path(path)
    if not path.is_file():
        raise UsageError(f"no log file {path}")
    try:
        with can.LogReader(path) as reader:
            for msg in reader:
                yield LoggedFrame(
                    msg.timestamp,
                    None if msg.channel is None else str(msg.channel),
                    msg.arbitration_id,
                    bytes(msg.data),
                    msg.is_extended_id,
                    msg.is_fd,
                    msg.bitrate_switch,
                    msg.is_error_frame,
                    msg.is_remote_frame,
                )
    except (ValueError, OSError, NotImplementedError) as exc:
        raise UsageError(f"cannot read log {path}: {exc}") from None
