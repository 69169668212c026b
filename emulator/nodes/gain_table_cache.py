"""The fuzzy-PID lookup table, kept on disk between processes (like numba's kernel cache).

Building `controllers.fuzzy.FuzzyGainTable` runs the exact Mamdani inference on 61 x 61 points: 0.4-0.6 s
of CPU measured here, paid by each ECU process at start-up. The grid depends only on the source of
`controllers/fuzzy.py` and the number of points, so it is stored once under the cache directory
(`$SBW_HIL_CACHE_DIR`, else `$XDG_CACHE_HOME/sbw-hil`, else `~/.cache/sbw-hil`) in a file named by a hash of
both; any edit of that module gives a new name, so a stale table is never used. Loading it takes about a
millisecond. An unwritable cache directory only costs the build.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np


def cache_dir() -> Path:
    explicit = os.environ.get("SBW_HIL_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sbw-hil"


def table_file(points: int) -> Path:
    import controllers.fuzzy as fuzzy

    digest = hashlib.sha256(Path(fuzzy.__file__).read_bytes() + f"|points={points}".encode()).hexdigest()
    return cache_dir() / f"fuzzy-gain-table-{points}-{digest[:20]}.npy"


@lru_cache(maxsize=4)
def cached_gain_table(points: int = 61):
    """The default `FuzzyGainTable` of `points` x `points`, from the disk cache when it is there."""
    from controllers.fuzzy import FuzzyGainTable, default_gain_table

    path = table_file(points)
    try:
        return FuzzyGainTable(points=points, values=np.load(path, allow_pickle=False))
    except (OSError, ValueError):  # not cached yet, or unreadable: build and store it
        pass
    table = default_gain_table(points)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as fh:
            np.save(fh, table.grid_values(), allow_pickle=False)
        os.replace(fh.name, path)  # atomic: a concurrent reader sees the whole file or none
    except OSError:
        pass
    return table
