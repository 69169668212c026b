"""The fuzzy-PID lookup table's disk cache: the same table as a fresh build, bit for bit, read back later."""

import numpy as np

from controllers.fuzzy import default_gain_table
from emulator.nodes import gain_table_cache


def test_the_cached_table_is_the_built_one_and_is_read_back(tmp_path, monkeypatch):
    monkeypatch.setenv("SBW_HIL_CACHE_DIR", str(tmp_path))
    gain_table_cache.cached_gain_table.cache_clear()
    first = gain_table_cache.cached_gain_table(61)
    path = gain_table_cache.table_file(61)
    assert path.parent == tmp_path and path.exists()
    assert np.array_equal(first.grid_values(), default_gain_table(61).grid_values())
    # a second process (here: a cleared in-process cache) loads the file instead of building
    gain_table_cache.cached_gain_table.cache_clear()
    np.save(path, first.grid_values() * 0 + 0.25)  # a marker only a load can return
    assert gain_table_cache.cached_gain_table(61).gains(0.3, -1.2) == (0.25, 0.25, 0.25)
    gain_table_cache.cached_gain_table.cache_clear()


def test_an_unusable_cache_file_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("SBW_HIL_CACHE_DIR", str(tmp_path))
    gain_table_cache.cached_gain_table.cache_clear()
    path = gain_table_cache.table_file(61)
    path.write_bytes(b"not a table")
    table = gain_table_cache.cached_gain_table(61)
    assert np.array_equal(table.grid_values(), default_gain_table(61).grid_values())
    assert np.array_equal(np.load(path), table.grid_values())
    gain_table_cache.cached_gain_table.cache_clear()
