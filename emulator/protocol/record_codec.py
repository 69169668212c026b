"""A `struct`-based codec of one message, from a tuple of physical values to bytes and from bytes to a
named tuple: the path of the io-rate frames (sense and duty), which every run sends 20,000 times a second
per motor.

Why: the name-keyed codec (`emulator.protocol.codec.FastCodec`) takes a dict per frame and builds one per
decoded frame, and shifts one big payload integer per signal; here a node passes its values positionally
and reads the decoded ones by attribute, and one precompiled `struct.Struct` packs and unpacks the
byte-aligned fields the signals tile into (measured by `scripts/bench_protocol.py`: see its record lines).

The values are exactly those of `FastCodec` (and so of cantools, tested on random values): the per-signal
source that rounds, range-checks and saturates is the same generated code (`codec.raw_value_source`), and
decoding uses the same expressions (`codec.physical_value_source`). Unused bits encode as 0 and are
ignored on decode, as there.

A message qualifies when its signals tile into fields of 1, 2, 4 or 8 bytes (a field holds one signal or
several whole ones, e.g. a 24-bit angle and the 8-bit voltage after it); `RecordCodec.build` returns None
for one that does not (the caller keeps the name-keyed codec).
"""

from __future__ import annotations

import struct
from collections import namedtuple
from collections.abc import Callable, Sequence
from typing import NamedTuple

from emulator.protocol.codec import (
    SignalLayout,
    codec_globals,
    physical_value_source,
    raw_value_source,
    signal_bounds_globals,
)
from emulator.protocol.errors import SignalRangeError, SignalSetError

#: struct codes of an unsigned / signed field of n bytes
_UNSIGNED = {1: "B", 2: "H", 4: "I", 8: "Q"}
_SIGNED = {1: "b", 2: "h", 4: "i", 8: "q"}


class _Field(NamedTuple):
    """One struct field: its first byte, its size in bytes and the indices of the signals in it."""

    first_byte: int
    size: int
    members: tuple[int, ...]


def tile_fields(signals: Sequence[SignalLayout], length: int) -> list[_Field] | None:
    """The struct fields the signals tile into (in byte order), or None when they do not: every field
    starts on a byte, holds whole signals only and is 1, 2, 4 or 8 bytes long (a 3-byte run grows into
    the next byte, taking the signals there with it)."""
    order = sorted(range(len(signals)), key=lambda i: signals[i].start)
    fields: list[_Field] = []
    pos = 0
    while pos < len(order):
        first = signals[order[pos]]
        begin = first.start // 8
        end = -(-(first.start + first.length) // 8)
        members = [order[pos]]
        pos += 1
        while True:
            while pos < len(order) and signals[order[pos]].start < end * 8:  # shares a byte with the field
                s = signals[order[pos]]
                end = max(end, -(-(s.start + s.length) // 8))
                members.append(order[pos])
                pos += 1
            size = end - begin
            if size in _UNSIGNED:
                break
            end = begin + next((n for n in sorted(_UNSIGNED) if n > size), 0)  # grow to the next struct size
            if end <= begin or end > length:
                return None
        fields.append(_Field(begin, end - begin, tuple(members)))
    return fields


class RecordCodec:
    """Encode from / decode to a tuple of physical values of one message (see the module docstring).

    `fields`: the names of the values `encode_saturating` takes, in DBC order (the E2E CRC and counter of a
    protected message are left out: the sender fills them in); `record_type`: the named tuple `decode`
    returns, one attribute per signal of the message."""

    def __init__(
        self,
        message_name: str,
        length: int,
        signals: Sequence[SignalLayout],
        fields: list[_Field],
        zeroed: frozenset[str] = frozenset(),
    ) -> None:
        self.message_name = message_name
        self.length = length
        self.signals = tuple(signals)
        self.fields = tuple(s.name for s in self.signals if s.name not in zeroed)
        self.record_type = namedtuple(f"{message_name}_Record", [s.name for s in self.signals])  # type: ignore[misc]
        self.encode_saturating, self.decode, self.in_range = _compile(
            message_name, length, self.signals, fields, zeroed, self.record_type
        )

    @classmethod
    def build(
        cls,
        message_name: str,
        length: int,
        signals: Sequence[SignalLayout],
        zeroed: frozenset[str] = frozenset(),
    ) -> RecordCodec | None:
        """The record codec of a message, or None when its signals do not tile into struct fields."""
        fields = tile_fields(signals, length)
        if fields is None:
            return None
        return cls(message_name, length, signals, fields, zeroed)

    def check_range(self, record: tuple) -> None:
        """`SignalRangeError` for the first decoded value outside its DBC range."""
        for layout, value in zip(self.signals, record):
            if not layout.minimum <= value <= layout.maximum:
                raise SignalRangeError(self.message_name, layout.name, value, layout.minimum, layout.maximum)

    def value_error(self, values: tuple) -> SignalSetError | SignalRangeError:
        """The error `encode_saturating(*values)` stands for when it raised TypeError: the wrong number of
        values (`SignalSetError`), or a value that is not a number (`SignalRangeError` naming it)."""
        if len(values) != len(self.fields):
            return SignalSetError(
                f"{self.message_name}: expected {len(self.fields)} values ({', '.join(self.fields)}), "
                f"got {len(values)}"
            )
        by_name = {s.name: s for s in self.signals}
        name, value = next(
            ((n, v) for n, v in zip(self.fields, values) if not isinstance(v, (int, float, str))),
            (self.fields[0], values[0]),
        )
        return SignalRangeError(self.message_name, name, value, by_name[name].minimum, by_name[name].maximum)


def _struct_format(fields: list[_Field], signals: tuple[SignalLayout, ...], length: int) -> str:
    parts = ["<"]
    pos = 0
    for field in fields:
        if field.first_byte > pos:
            parts.append(f"{field.first_byte - pos}x")
        parts.append(_field_code(field, signals))
        pos = field.first_byte + field.size
    if length > pos:
        parts.append(f"{length - pos}x")
    return "".join(parts)


def _field_code(field: _Field, signals: tuple[SignalLayout, ...]) -> str:
    """A field that is exactly one signal packs it directly (signed ones with a signed code), any other
    field as one unsigned word of its signals."""
    if _is_whole(field, signals):
        s = signals[field.members[0]]
        return (_SIGNED if s.signed else _UNSIGNED)[field.size]
    return _UNSIGNED[field.size]


def _is_whole(field: _Field, signals: tuple[SignalLayout, ...]) -> bool:
    if len(field.members) != 1:
        return False
    s = signals[field.members[0]]
    return s.start == field.first_byte * 8 and s.length == field.size * 8


def _compile(
    name: str,
    length: int,
    signals: tuple[SignalLayout, ...],
    fields: list[_Field],
    zeroed: frozenset[str],
    record_type: type,
) -> tuple[Callable, Callable, Callable]:
    packer = struct.Struct(_struct_format(fields, signals, length))
    assert packer.size == length, (name, packer.format)
    env = {
        **codec_globals(),
        **signal_bounds_globals(signals),
        "_pack": packer.pack,
        "_unpack": packer.unpack,
    }
    env["_record"], env["_tuple_new"] = record_type, tuple.__new__
    given = [i for i, s in enumerate(signals) if s.name not in zeroed]
    enc = [f"def encode_saturating({', '.join(f'v{i}' for i in given)}):"]
    for i in given:
        enc.append(f"    v = v{i}")
        enc.extend(raw_value_source(i, signals[i], name, True, f"r{i}"))
    words = []
    for field in fields:
        if _is_whole(field, signals):
            i = field.members[0]
            words.append("0" if i not in given else f"r{i}")
            continue
        terms = []
        for i in field.members:
            if i not in given:
                continue  # raw 0
            s = signals[i]
            shift = s.start - field.first_byte * 8
            raw = f"(r{i} & {(1 << s.length) - 1})" if s.signed else f"r{i}"
            terms.append(f"{raw} << {shift}" if shift else raw)
        words.append(" | ".join(terms) or "0")
    enc.append(f"    return _pack({', '.join(words)})")

    word_names = [f"w{n}" for n in range(len(fields))]
    dec = [
        "def decode(data):",
        f"    {', '.join(word_names)}{',' if len(fields) == 1 else ''} = _unpack(data)",
    ]
    values: dict[int, str] = {}
    for n, field in enumerate(fields):
        if _is_whole(field, signals):
            i = field.members[0]
            values[i] = physical_value_source(signals[i], f"w{n}")
            continue
        for i in field.members:
            s = signals[i]
            shift = s.start - field.first_byte * 8
            word = f"(w{n} >> {shift})" if shift else f"w{n}"
            dec.append(f"    r{i} = {word} & {(1 << s.length) - 1}")
            if s.signed:
                dec.append(f"    if r{i} > {s.raw_max}: r{i} -= {1 << s.length}")
            values[i] = physical_value_source(s, f"r{i}")
    # tuple.__new__ directly: what the named tuple's own __new__ does, without its Python-level frame
    dec.append(f"    return _tuple_new(_record, ({', '.join(values[i] for i in range(len(signals)))},))")

    checks = " and ".join(f"_lo{i} <= v[{i}] <= _hi{i}" for i in range(len(signals))) or "True"
    rng = ["def in_range(v):", f"    return {checks}"]
    source = "\n\n".join("\n".join(part) for part in (enc, dec, rng)) + "\n"
    exec(compile(source, f"<record codec {name}>", "exec"), env)  # noqa: S102
    return env["encode_saturating"], env["decode"], env["in_range"]
