"""The one interface through which the injector kills or freezes a node, whatever runs the nodes.

Three runners implement it: threads (`emulator.runner.threads.ThreadNodeControl`: the host stops or
sleeps), processes (`emulator.runner.processes.ProcessNodeControl`: SIGKILL, SIGSTOP/SIGCONT) and offline
(`emulator.runner.offline.OfflineNodeControl`: the node is no longer called, or skipped for the freeze).
"""

from __future__ import annotations

from typing import Protocol


class NodeControl(Protocol):
    #: nodes killed so far (nodes.json marks them `killed_on_purpose`)
    killed: set[str]

    def kill(self, node: str) -> None:
        """Stop `node` for good, at once."""

    def freeze(self, node: str, duration_s: float) -> None:
        """Suspend `node` for `duration_s` (wall time on a bus, bench time offline)."""
