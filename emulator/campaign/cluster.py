"""The Dask client a campaign submits to: a LocalCluster of worker processes on 127.0.0.1, or an
existing scheduler (``tcp://HOST:PORT``) with workers on any machine that has sbw-hil installed."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

from emulator.errors import UsageError

#: how long to wait for an existing scheduler to answer, s
CONNECT_TIMEOUT_S = 20


@contextlib.contextmanager
def dask_client(
    scheduler: str | None, workers: int, connect_timeout_s: float = CONNECT_TIMEOUT_S
) -> Iterator:
    """``distributed.Client`` for the campaign; the local cluster (when one is made) is closed on exit.

    Local workers: ``workers`` processes of one thread each (a run is single-threaded numerics, and the
    GIL would serialise threads); the scheduler, the workers and their HTTP endpoints all listen on
    free ports of 127.0.0.1 only."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=connect_timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsageError(
                f"cannot reach the Dask scheduler at {scheduler}: {' '.join(str(exc).split())}"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address="127.0.0.1:0",
        silence_logs=logging.CRITICAL,  # shutdown races (a heartbeat to a closed scheduler) are not the user's business
    )
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def worker_count(client) -> int:
    return len(client.scheduler_info().get("workers", {}))
