"""Start every node of a scenario on a bus and collect the records (a facade over the runner's parts).

- `virtual`, `local`: the nodes are threads of this process (`emulator.runner.threads`);
- `socketcan`, `udp_multicast`: every node is its own OS process (`emulator.runner.processes`).
The records of nodes.json are built in `emulator.runner.records`.
"""

from __future__ import annotations

from emulator.runner.processes import run_processes
from emulator.runner.records import NodeRecord, host_stats, write_lateness
from emulator.runner.threads import run_threads

__all__ = ["NodeRecord", "host_stats", "run_processes", "run_threads", "write_lateness"]
