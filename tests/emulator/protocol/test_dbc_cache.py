"""The parsed dbc/ on disk: the same Protocol as a cantools parse, read back without cantools, never stale."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

from emulator.protocol import Protocol, dbc_cache
from emulator.protocol.database import _load_cantools, parse_cantools


def _fingerprint(proto: Protocol):
    codecs = {n: (c.length, c.signals, c._e2e_signals) for n in proto.names for c in [proto.codec(n)]}
    return proto.version, proto.names, proto.specs(), codecs


def test_a_cached_load_is_the_parsed_protocol(tmp_path, monkeypatch, dbc_paths):
    monkeypatch.setenv("SBW_HIL_CACHE_DIR", str(tmp_path))
    parsed = Protocol(parse_cantools(files := _load_cantools(dbc_paths)), dbc_paths, files)
    first = Protocol.load(dbc_paths[0].parent)  # parses and stores
    assert [p.name for p in tmp_path.glob("dbc-*.pickle")] == [dbc_cache.CacheKey.of(dbc_paths).path.name]
    cached = Protocol.load(dbc_paths[0].parent)  # loads the file
    assert _fingerprint(first) == _fingerprint(cached) == _fingerprint(parsed)
    for name in parsed.names:  # the same codecs: a frame's values and bytes
        frame_id, frame = parsed.frame_id(name), bytes(range(parsed.spec(name).length))
        values = parsed.decode(frame_id, frame)[1]
        assert cached.decode(frame_id, frame)[1] == values
        assert cached.encode(name, values) == parsed.encode(name, values)
    # the cantools Message, parsed when first asked for after a cached load
    assert cached.message("ECU1_Status").frame_id == parsed.message("ECU1_Status").frame_id


def test_a_cached_load_imports_neither_cantools_nor_python_can(tmp_path, dbc_paths):
    code = (
        "import sys; from emulator.protocol import Protocol; Protocol.load(); "
        "print('cantools' in sys.modules, 'can' in sys.modules)"
    )
    env = dict(os.environ, SBW_HIL_CACHE_DIR=str(tmp_path))
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        for _ in range(2)
    ]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr + runs[1].stderr
    assert runs[0].stdout.split() == ["True", "True"]  # the first parses (and stores)
    assert runs[1].stdout.split() == ["False", "False"]


def test_an_edited_dbc_gets_a_new_cache_file(tmp_path, monkeypatch, dbc_paths):
    monkeypatch.setenv("SBW_HIL_CACHE_DIR", str(tmp_path / "cache"))
    copy = tmp_path / "dbc"
    copy.mkdir()
    for path in dbc_paths:
        shutil.copy(path, copy / path.name)
    before = dbc_cache.CacheKey.of(sorted(copy.glob("*.dbc")))
    Protocol.load(copy)
    edited = copy / dbc_paths[0].name
    edited.write_text(
        edited.read_text().replace('BA_ "GenMsgCycleTime" BO_ 80 1;', 'BA_ "GenMsgCycleTime" BO_ 80 2;')
    )
    after = dbc_cache.CacheKey.of(sorted(copy.glob("*.dbc")))
    assert after != before and before.path.exists() and not after.path.exists()
    assert Protocol.load(copy).spec("SUP_MotorCmd").cycle_s == 0.002
    assert Protocol.load(copy).specs() == Protocol(parse_cantools(_load_cantools([edited])), [edited]).specs()


def test_an_unusable_cache_file_is_parsed_again_and_replaced(tmp_path, monkeypatch, dbc_paths):
    monkeypatch.setenv("SBW_HIL_CACHE_DIR", str(tmp_path))
    key = dbc_cache.CacheKey.of(dbc_paths)
    key.path.write_bytes(b"not a pickle")
    assert dbc_cache.load(key) is None
    proto = Protocol.load(dbc_paths[0].parent)
    assert dbc_cache.load(key) is not None and proto.version == 1
    key.path.write_bytes(__import__("pickle").dumps({"a": "dict"}))  # a pickle, but not of a ParsedDbc
    assert dbc_cache.load(key) is None


def test_an_unwritable_cache_directory_only_costs_the_parse(tmp_path, monkeypatch, dbc_paths):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache directory would be")
    monkeypatch.setenv("SBW_HIL_CACHE_DIR", str(blocker / "cache"))
    assert Protocol.load(dbc_paths[0].parent).version == 1
