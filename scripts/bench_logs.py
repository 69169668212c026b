#!/usr/bin/env python3
"""Microseconds per frame for writing and reading each log format through python-can, on a run's frames.

    .venv/bin/python scripts/bench_logs.py [--log runs/demo/can.log] [--repeats 3]

Frames: the given can.log (default: a fresh 1 s demo from `sbw-hil offline`, about 10,000 frames: 10 per
1 ms tick, half of them CAN FD). For every format the recorder accepts (.log, .asc, .blf, .mf4) the median
over `--repeats` runs of: `LogWriters.write` per frame (python-can's `can.Logger` writer plus the 100 ms
flush check), closing included; and `read_log` (python-can's `can.LogReader`) per frame. A 1 kHz bench
puts about 10 frames per ms on the bus, so 10 us per frame is 10 % of one core for the recorder.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import can

from emulator.nodes.canlog import FD_LOG_FORMATS, LogWriters, read_log


def _frames(path: Path) -> list[can.Message]:
    with can.LogReader(path) as reader:
        return list(reader)


def _demo_log(tmp: Path) -> Path:
    from emulator.cli import main

    out = tmp / "demo"
    if main(["offline", "scenarios/demo.toml", "--out", str(out), "--no-figures", "--quiet"]) != 0:
        raise SystemExit("the offline demo failed")
    return out / "can.log"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", type=Path, help="a can.log to take the frames from")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        frames = _frames(args.log or _demo_log(tmp))
        print(f"{len(frames)} frames ({sum(m.is_fd for m in frames)} CAN FD)")
        print(f"{'format':<8} {'write us/frame':>15} {'read us/frame':>14} {'file bytes/frame':>17}")
        for suffix in FD_LOG_FORMATS:
            path = tmp / f"bench{suffix}"
            writes, reads = [], []
            for _ in range(args.repeats):
                start = time.perf_counter()
                logs = LogWriters([path], "vcan0")
                for msg in frames:
                    logs.write(msg)
                logs.stop()
                writes.append((time.perf_counter() - start) / len(frames) * 1e6)
                start = time.perf_counter()
                count = sum(1 for _ in read_log(path))
                reads.append((time.perf_counter() - start) / count * 1e6)
            size = path.stat().st_size / len(frames)
            print(
                f"{suffix:<8} {statistics.median(writes):>15.1f} {statistics.median(reads):>14.1f} {size:>17.1f}"
            )


if __name__ == "__main__":
    main()
