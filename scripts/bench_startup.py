#!/usr/bin/env python3
"""Start-up figures: how long a node process takes from its launch to `ready` (its bus open, the moment
before it answers the plant's handshake with its hello), started as a fresh interpreter
(`python -m emulator node NAME`) and forked from the node fork server; and the wall time of whole
commands (`sbw-hil offline` of a 0.01 s demo, a 0.01 s bench run with six node processes).

Node processes need a bus between processes: udp_multicast inside a private network namespace, so the
script re-runs itself under scripts/netns-run (root). Medians of --repeat runs.

    .venv/bin/python scripts/bench_startup.py [--repeat 5] [--nodes ecu1,plant]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUS = "udp_multicast:239.74.163.9"
SCENARIO = ROOT / "scenarios" / "demo.toml"


def _node_argv(name: str, out: Path) -> list[str]:
    return [
        "node", name, "--scenario", str(SCENARIO), "--bus", BUS, "--clock", "lockstep",
        "--out", str(out), "--announce-ready",
    ]  # fmt: skip


def _time_to_ready(start, name: str, out: Path) -> float:
    t0 = time.perf_counter()
    proc = start(_node_argv(name, out))
    line = proc.stdout.readline().strip()
    elapsed = time.perf_counter() - t0
    proc.terminate()
    proc.wait(30)
    proc.stdout.close()
    if line != "ready":
        raise SystemExit(f"bench_startup: node {name} said {line!r}, not 'ready'")
    return elapsed


def node_startup(names: list[str], repeat: int) -> None:
    from emulator.runner.forkserver import ForkServer

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    out = Path(tempfile.mkdtemp(prefix="bench-startup-"))

    def fresh(argv):
        return subprocess.Popen(
            [sys.executable, "-m", "emulator", *argv], stdout=subprocess.PIPE, env=env, text=True
        )

    for name in names:
        _time_to_ready(fresh, name, out)  # warm the disk caches (numba, fuzzy table, .pyc)
        plain = [_time_to_ready(fresh, name, out) for _ in range(repeat)]
        cold = []
        for _ in range(repeat):  # a new server each time: its start-up is part of the first node's
            server = ForkServer(env, os.getcwd())
            cold.append(_time_to_ready(lambda argv: server.launch(argv, os.getcwd()), name, out))
            server.close()
        server = ForkServer(env, os.getcwd())
        warm = [
            _time_to_ready(lambda argv: server.launch(argv, os.getcwd()), name, out) for _ in range(repeat)
        ]
        server.close()
        print(
            f"node {name:10s} launch -> ready: fresh interpreter {statistics.median(plain):.3f} s, "
            f"forked (server started with it) {statistics.median(cold):.3f} s, "
            f"forked (server running) {statistics.median(warm):.3f} s  (medians of {repeat})"
        )
    shutil.rmtree(out, ignore_errors=True)


def command_wall(label: str, argv: list[str], repeat: int, env_extra: dict[str, str] | None = None) -> None:
    env = dict(os.environ, **(env_extra or {}))
    walls = []
    for i in range(repeat + 1):
        out = Path(tempfile.mkdtemp(prefix="bench-startup-")) / "run"
        t0 = time.perf_counter()
        done = subprocess.run([*argv, "--out", str(out)], env=env, capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
        shutil.rmtree(out.parent, ignore_errors=True)
        if done.returncode != 0:
            raise SystemExit(f"bench_startup: {' '.join(argv)} failed: {done.stderr.strip()[-400:]}")
        if i:  # the first run warms the caches
            walls.append(wall)
    print(f"{label}: {statistics.median(walls):.3f} s wall (median of {repeat}; {' '.join(argv[1:])})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--nodes", default="ecu1,plant,recorder")
    args = parser.parse_args()
    if os.environ.get("NETNS_RUN") != "1":
        return subprocess.call([str(ROOT / "scripts" / "netns-run"), "--", sys.executable, *sys.argv])
    sbw = [sys.executable, "-m", "emulator"]
    node_startup([n for n in args.nodes.split(",") if n], args.repeat)
    short = ["scenarios/demo.toml", "--set", "duration_s=0.01", "--quiet"]
    command_wall("offline 0.01 s demo with figures", [*sbw, "offline", *short], args.repeat)
    command_wall("offline 0.01 s demo --no-figures", [*sbw, "offline", *short, "--no-figures"], args.repeat)
    run = [*sbw, "run", *short, "--bus", BUS, "--no-figures"]
    command_wall("bench run 0.01 s, six node processes, forked", run, args.repeat)
    command_wall(
        "bench run 0.01 s, six node processes, fresh interpreters",
        run,
        args.repeat,
        {"SBW_HIL_FORKSERVER": "0"},
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
