"""Campaigns: a grid of scenario variants x seeds, run offline or in lockstep on Dask distributed.

- :mod:`.keys`      dotted scenario keys that reach into tables and arrays (``motor1.R``, ``faults.0.t``);
- :mod:`.spec`      CAMPAIGN.toml loading and the grid expansion into planned runs;
- :mod:`.identity`  the run id: a hash of the resolved scenario;
- :mod:`.task`      one run on a worker: scenario in, metrics and the run directory's files (bytes) out;
- :mod:`.measures`  what a row holds besides the firm metrics (detection latency from nodes.json);
- :mod:`.store`     run directories under ``DIR/runs/<run_id>/``, written atomically; what is finished;
- :mod:`.results`   ``DIR/results.csv`` (and ``results.parquet`` when pyarrow is importable);
- :mod:`.cluster`   the Dask client: a LocalCluster of worker processes on 127.0.0.1, or a scheduler;
- :mod:`.driver`    the whole campaign: skip what is done, submit the rest, store results as they come.
"""
