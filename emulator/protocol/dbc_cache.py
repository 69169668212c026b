"""What `Protocol.load` takes from `dbc/`, kept on disk between processes (like numba's kernel cache).

Without it every process parsed the DBC files with cantools: its import (which imports python-can) and
the strict parse cost 0.10 s of the 0.41 s a 0.01 s `sbw-hil offline` took with plain-Python kernels
(measured in-process, `Protocol.load` alone); a process that loads this file instead imports neither.
The file (a pickle of `ParsedDbc`: our own dataclasses, no cantools object) is named by a hash of the DBC
files' names and bytes, of the code that turns cantools' parse into it (`database.py`, `codec.py`) and of
cantools' version, so an edit of any of them gives a new name and a stale parse is never used. It lives in
the project's cache directory (`$SBW_HIL_CACHE_DIR`, else `$XDG_CACHE_HOME/sbw-hil`, else
`~/.cache/sbw-hil`); an unwritable or unreadable cache only costs the parse. Only a parse that passed every
check of `Protocol` is stored.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from emulator.nodes.gain_table_cache import cache_dir  # the project's one cache directory
from emulator.protocol import codec, database

#: bump when ParsedDbc's pickled form changes in a way the source hash would not show
FORMAT = 1


@dataclass(frozen=True)
class CacheKey:
    """The cache file of one set of DBC files."""

    path: Path

    @classmethod
    def of(cls, dbc_paths: Sequence[Path]) -> CacheKey:
        digest = hashlib.sha256(f"format={FORMAT}|cantools={_cantools_version()}".encode())
        for module in (database, codec):
            digest.update(Path(module.__file__ or "").read_bytes())
        for path in dbc_paths:
            data = path.read_bytes()
            digest.update(f"|{path.name}|{len(data)}|".encode())
            digest.update(data)
        return cls(cache_dir() / f"dbc-{digest.hexdigest()[:24]}.pickle")


def _cantools_version() -> str:
    """cantools' version from its installed metadata's directory name, without importing it (its import
    is what the cache saves); '' when that is not found (the DBC bytes still key the file)."""
    spec = importlib.util.find_spec("cantools")
    if spec is None or spec.origin is None:
        return ""
    site = Path(spec.origin).parent.parent
    return ",".join(sorted(p.name for p in site.glob("cantools-*.dist-info")))


def load(key: CacheKey) -> database.ParsedDbc | None:
    """The cached parse, or None (not cached yet, unreadable, or not a ParsedDbc)."""
    try:
        with open(key.path, "rb") as fh:
            parsed = pickle.load(fh)
    except Exception:  # noqa: BLE001 - a missing, cut or foreign file is a cache miss, never an error
        return None
    return parsed if isinstance(parsed, database.ParsedDbc) else None


def store(key: CacheKey, parsed: database.ParsedDbc) -> None:
    """Keep `parsed` under `key`, atomically (a concurrent reader sees the whole file or none)."""
    try:
        key.path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=key.path.parent, suffix=".tmp", delete=False) as fh:
            pickle.dump(parsed, fh, protocol=pickle.HIGHEST_PROTOCOL)
    except OSError:
        return
    try:
        os.replace(fh.name, key.path)
    except OSError:
        Path(fh.name).unlink(missing_ok=True)
