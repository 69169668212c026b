"""A precompiled codec per message: plain integer arithmetic, checked against cantools in the tests.

Why: cantools' `Message.encode` with range checks costs about 20-40 us per message and `decode` about
10-20 us (measured by `scripts/bench_protocol.py`), and every node encodes and decodes several frames
per 1 ms tick. This codec generates, once per message at load time, one straight-line Python function
for encode and one for decode (no loops, no per-signal objects): the payload is one little-endian
integer, each signal is a shift and a mask.

Rules it shares with cantools (so that both give identical bytes and values, see the tests):
- raw = round((value - offset) / scale) (Python's round, half to even); decode = raw * scale + offset,
  and a plain int when scale is 1 and offset 0;
- unused bits are 0; signals are little-endian (Intel) only (big-endian signals are refused at load).

Where it is stricter than cantools:
- encode rejects any value outside [minimum, maximum] of the DBC (cantools allows 1e-6 of a step more),
  and any non-finite value, with a `SignalRangeError` naming message, signal, value and range;
- encode refuses missing *and* unknown signal names (`SignalSetError`), so a typo cannot pass silently;
- decode accepts exactly the DBC length (`FrameLengthError` otherwise). `decode(data, strict=True)` also
  range-checks every value (`SignalRangeError`); the default does not (decoding never fails on content).
Enumerated signals accept their value-table names (str) on encode; decode returns numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from emulator.protocol.errors import DbcError, FrameLengthError, SignalRangeError, SignalSetError


@dataclass(frozen=True)
class SignalLayout:
    """One signal as the codec sees it (little-endian; start bit = LSB position in the payload integer)."""

    name: str
    start: int
    length: int
    signed: bool
    scale: float
    offset: float
    minimum: float
    maximum: float
    choices: Mapping[str, int] | None = None

    @property
    def is_identity(self) -> bool:
        """Integer signal with scale 1 and offset 0 (decodes to int, as in cantools)."""
        return self.scale == 1 and self.offset == 0

    @property
    def raw_min(self) -> int:
        return -(1 << (self.length - 1)) if self.signed else 0

    @property
    def raw_max(self) -> int:
        return (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1


def layout_from_cantools(signal) -> SignalLayout:
    """The codec layout of a cantools signal; refuses what the fast path does not implement."""
    if signal.byte_order != "little_endian":
        raise DbcError(f"signal {signal.name}: only little-endian (Intel) signals are supported")
    if signal.is_float or signal.is_multiplexer or signal.multiplexer_ids:
        raise DbcError(f"signal {signal.name}: float and multiplexed signals are not supported")
    if signal.minimum is None or signal.maximum is None:
        raise DbcError(f"signal {signal.name}: every signal needs a [minimum|maximum] range")
    choices = None
    if signal.choices:
        choices = {str(name): int(value) for value, name in signal.choices.items()}
    return SignalLayout(
        signal.name,
        signal.start,
        signal.length,
        signal.is_signed,
        signal.conversion.scale,
        signal.conversion.offset,
        signal.minimum,
        signal.maximum,
        choices,
    )


class FastCodec:
    """Encode/decode of one message by name-keyed dicts of physical values (SI units of the DBC)."""

    def __init__(
        self, message_name: str, length: int, signals: list[SignalLayout], e2e_signals: tuple[str, ...] = ()
    ) -> None:
        """`e2e_signals`: the CRC and counter signals of a protected message (`encode_saturating` leaves
        them 0 for the sender to fill in)."""
        for signal_name in e2e_signals:
            layout = next(s for s in signals if s.name == signal_name)
            if not layout.minimum <= 0 <= layout.maximum or layout.offset != 0:
                raise DbcError(f"{message_name}.{signal_name}: an E2E field must encode 0 as raw 0")
        self.message_name = message_name
        self.length = length
        self.signals = tuple(signals)
        self.signal_names = frozenset(s.name for s in signals)
        self._by_name = {s.name: s for s in signals}
        #: signal name -> (minimum, maximum) of its DBC range, physical units
        self.bounds = {s.name: (s.minimum, s.maximum) for s in signals}
        self._e2e_signals = tuple(e2e_signals)
        self._encode, self._decode, self._in_range, self._encode_saturating = _compile(
            message_name, length, self.signals, frozenset(e2e_signals)
        )

    def encode_saturating(self, signals: Mapping[str, float | int | str]) -> bytes:
        """Like `encode`, but float values are saturated to their DBC range (non-finite -> 0.0) first, as
        a real ADC or frame field would, and the E2E CRC and counter (if any) are not given but left 0.
        One generated function: the node's fast send path (`Sender.encode(..., saturate=True)`)."""
        try:
            return self._encode_saturating(signals)
        except KeyError as exc:
            raise self._signal_set_error({**signals, **dict.fromkeys(self._e2e_signals, 0)}) from exc
        except TypeError as exc:
            bad = next((k for k, v in signals.items() if not isinstance(v, (int, float, str))), "?")
            layout = self._by_name.get(bad)
            lo, hi = (layout.minimum, layout.maximum) if layout else (math.nan, math.nan)
            raise SignalRangeError(self.message_name, bad, signals.get(bad), lo, hi) from exc

    def layout(self, name: str) -> SignalLayout:
        return self._by_name[name]

    def encode(self, signals: Mapping[str, float | int | str]) -> bytes:
        """Payload bytes of the message; every signal must be given (see the module docstring)."""
        try:
            return self._encode(signals)
        except KeyError as exc:
            raise self._signal_set_error(signals) from exc
        except TypeError as exc:  # a value that is not a number (None, a list...)
            bad = next((k for k, v in signals.items() if not isinstance(v, (int, float, str))), "?")
            layout = self._by_name.get(bad)
            lo, hi = (layout.minimum, layout.maximum) if layout else (math.nan, math.nan)
            raise SignalRangeError(self.message_name, bad, signals.get(bad), lo, hi) from exc

    def decode(self, data: bytes | bytearray | memoryview, strict: bool = False) -> dict[str, float | int]:
        """Physical values of every signal; `strict` also range-checks them."""
        if len(data) != self.length:
            raise FrameLengthError(f"{self.message_name}: {len(data)} bytes, the DBC says {self.length}")
        values = self._decode(int.from_bytes(data, "little"))
        if strict:
            self.check_range(values)
        return values

    def decode_frame(self, data: bytes | bytearray | memoryview) -> dict[str, float | int]:
        """`decode` of a payload whose length the caller has checked (`Receiver.receive_values`)."""
        return self._decode(int.from_bytes(data, "little"))

    def check_range(self, values: Mapping[str, float | int]) -> None:
        """`SignalRangeError` for the first decoded value outside its DBC range."""
        if self._in_range(values):
            return
        for layout in self.signals:
            value = values[layout.name]
            if not layout.minimum <= value <= layout.maximum:
                raise SignalRangeError(self.message_name, layout.name, value, layout.minimum, layout.maximum)

    def decode_signal(self, data: bytes | bytearray, name: str) -> float | int:
        """One signal only (cheaper than a full decode; used to read a tick without decoding the rest)."""
        if len(data) != self.length:
            raise FrameLengthError(f"{self.message_name}: {len(data)} bytes, the DBC says {self.length}")
        s = self._by_name[name]
        raw = (int.from_bytes(data, "little") >> s.start) & ((1 << s.length) - 1)
        if s.signed and raw >> (s.length - 1):
            raw -= 1 << s.length
        return raw if s.is_identity else raw * s.scale + s.offset

    def _signal_set_error(self, signals: Mapping) -> SignalSetError:
        given = set(signals)
        missing = sorted(self.signal_names - given)
        unknown = sorted(given - self.signal_names)
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if unknown:
            parts.append(f"unknown {', '.join(unknown)}")
        return SignalSetError(f"{self.message_name}: " + "; ".join(parts or ["bad signal set"]))


def _encode_source(
    fn: str, name: str, signals: tuple[SignalLayout, ...], length: int, saturate: bool, zeroed: frozenset[str]
) -> list[str]:
    """Source of one straight-line encode function of a name-keyed mapping. `saturate`: float values (numpy
    floats too) are clipped to the DBC range first, non-finite ones become 0.0 (what
    `emulator.nodes.signals.clip_all` does, in the same function); `zeroed`: signals not taken from the
    mapping but encoded as 0 (the E2E CRC and counter, which the sender fills in afterwards)."""
    given = [s for s in signals if s.name not in zeroed]
    lines = [
        f"def {fn}(s):",
        f"    if len(s) != {len(given)}:",
        "        raise KeyError('signal set')",
        "    x = 0",
    ]
    for i, s in enumerate(signals):
        if s.name in zeroed:
            continue  # raw 0 (every signal's range holds 0 here: checked when the codec is built)
        mask = (1 << s.length) - 1
        lines.append(f"    v = s[{s.name!r}]")
        lines.extend(raw_value_source(i, s, name, saturate, "r"))
        lines.append(f"    x |= (r & {mask}) << {s.start}" if s.signed else f"    x |= r << {s.start}")
    lines.append(f"    return x.to_bytes({length}, 'little')")
    return lines


def raw_value_source(i: int, s: SignalLayout, name: str, saturate: bool, raw: str) -> list[str]:
    """Source lines (indented for a function body) that turn the physical value in local `v` of signal
    number `i` into its raw integer in local `raw`, with the checks (and with `saturate` the clipping) of
    the module docstring. Shared by this codec and `emulator.protocol.record_codec`, so both round and
    saturate alike. The generated function's globals must hold `codec_globals()` and `_lo{i}`, `_hi{i}`
    (and `_ch{i}` for a signal with a value table)."""
    lines = []
    if s.choices:
        lines.append("    if v.__class__ is _str:")
        lines.append(
            f"        if v not in _ch{i}: raise _range_error({name!r}, {s.name!r}, v, _lo{i}, _hi{i})"
        )
        lines.append(f"        v = _ch{i}[v]")
    clip = (
        f"v = _float(_lo{i} if v < _lo{i} else _hi{i} if v > _hi{i} else v) "
        "if -_inf < v < _inf else 0.0  # false for NaN and +-inf"
    )
    check = [
        f"if not (_lo{i} <= v <= _hi{i}):  # also false for NaN",
        f"    raise _range_error({name!r}, {s.name!r}, v, _lo{i}, _hi{i})",
    ]
    if saturate:
        # a plain float in range (nearly every value) passes one test; the same result as clipping it
        lines.append("    if v.__class__ is _float:")
        lines.append(f"        if not (_lo{i} <= v <= _hi{i}):")
        lines.append(f"            {clip}")
        lines.extend(f"            {line}" for line in check)
        lines.append("    else:")
        lines.append("        if _isinstance(v, _float):")
        lines.append(f"            {clip}")
        lines.extend(f"        {line}" for line in check)
    else:
        lines.extend(f"    {line}" for line in check)
    if s.is_identity:
        lines.append(f"    {raw} = _round(v)")
    elif s.offset == 0:
        lines.append(f"    {raw} = _round(v / {s.scale!r})")
    else:
        lines.append(f"    {raw} = _round((v - {s.offset!r}) / {s.scale!r})")
    lines.append(f"    if {raw} < {s.raw_min} or {raw} > {s.raw_max}:")
    lines.append(f"        raise _range_error({name!r}, {s.name!r}, v, _lo{i}, _hi{i})")
    return lines


def physical_value_source(s: SignalLayout, raw: str) -> str:
    """The expression of a signal's physical value from its raw integer `raw` (as cantools decodes)."""
    if s.is_identity:
        return raw
    if s.offset == 0:
        return f"{raw} * {s.scale!r}"
    return f"{raw} * {s.scale!r} + {s.offset!r}"


def codec_globals() -> dict:
    """The names every generated encode function uses besides its per-signal bounds."""
    return {
        "_range_error": SignalRangeError,
        "_set_error": SignalSetError,
        "_round": round,
        "_str": str,
        "_float": float,
        "_isinstance": isinstance,
        "_inf": math.inf,
    }


def signal_bounds_globals(signals: tuple[SignalLayout, ...]) -> dict:
    """`_lo{i}`, `_hi{i}` and `_ch{i}` of every signal, for a generated function's globals."""
    env: dict = {}
    for i, s in enumerate(signals):
        env[f"_lo{i}"], env[f"_hi{i}"] = s.minimum, s.maximum
        if s.choices:
            env[f"_ch{i}"] = s.choices
    return env


def _compile(
    name: str, length: int, signals: tuple[SignalLayout, ...], zeroed: frozenset[str] = frozenset()
) -> tuple[Callable, Callable, Callable, Callable]:
    """Generate the straight-line encode, decode, in-range and saturating encode functions of one message."""
    env = {**codec_globals(), **signal_bounds_globals(signals)}
    dec = ["def decode(x):"]
    values = []
    for i, s in enumerate(signals):
        mask = (1 << s.length) - 1
        dec.append(f"    r{i} = (x >> {s.start}) & {mask}" if s.start else f"    r{i} = x & {mask}")
        if s.signed:
            dec.append(f"    if r{i} > {s.raw_max}: r{i} -= {1 << s.length}")
        values.append(f"{s.name!r}: {physical_value_source(s, f'r{i}')}")
    dec.append("    return {" + ", ".join(values) + "}")
    enc = _encode_source("encode", name, signals, length, False, frozenset())
    sat = _encode_source("encode_saturating", name, signals, length, True, zeroed)
    checks = " and ".join(f"_lo{i} <= v[{s.name!r}] <= _hi{i}" for i, s in enumerate(signals)) or "True"
    rng = ["def in_range(v):", f"    return {checks}"]
    source = "\n\n".join("\n".join(part) for part in (enc, dec, rng, sat)) + "\n"
    exec(compile(source, f"<codec {name}>", "exec"), env)  # noqa: S102
    return env["encode"], env["decode"], env["in_range"], env["encode_saturating"]
