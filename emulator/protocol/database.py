"""The protocol as loaded from `dbc/`: message specs, codecs, senders, receivers, the schedule.

`Protocol.load()` parses every `dbc/*.dbc` once with cantools in strict mode, checks the project's
rules (below) and precompiles a `FastCodec` per message. Nodes keep the one object they loaded. What it
takes from the files is kept on disk (`emulator.protocol.dbc_cache`): a later load of the same files does
not import cantools.

Rules checked at load (`DbcError`): 11-bit IDs, each defined in exactly one file; classical frames of at
most 8 bytes; every message sent by ECU1, ECU2 or SUP protected (E2EDataID set, unique, `<msg>_CRC` at
bits 0..7 and `<msg>_Counter` at bits 8..11); every cyclic message has a GenMsgCycleTime; every message
has a SbwSegment; little-endian integer signals with a range.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from emulator.protocol.busload import ScheduledMessage
from emulator.protocol.codec import FastCodec, SignalLayout, layout_from_cantools
from emulator.protocol.e2e import E2EConfig, p01_protect
from emulator.protocol.endpoints import E2EFields, Receiver, Sender
from emulator.protocol.errors import DbcError, FrameLengthError, UnknownMessageError
from emulator.protocol.record_codec import RecordCodec
from emulator.protocol.ticks import TICK_BITS, unwrap_tick

#: nodes whose every message carries AUTOSAR E2E P01 (docs/contracts.md)
PROTECTED_SENDERS = frozenset({"ECU1", "ECU2", "SUP"})
#: bus segments (message attribute SbwSegment)
SEGMENTS = ("control", "io")
#: receivers time out after this many cycle times when no timeout is given
DEFAULT_TIMEOUT_CYCLES = 5


def default_dbc_dir() -> Path:
    """`dbc/` at the repository root (editable install, or running from the repo); for a regular install
    the copy that pyproject's data-files put under `<prefix>/share/sbw-hil/dbc`."""
    repo = Path(__file__).resolve().parents[2] / "dbc"
    if repo.is_dir():
        return repo
    return Path(sys.prefix) / "share" / "sbw-hil" / "dbc"


@dataclass(frozen=True)
class MessageSpec:
    """What the bench needs to know about one message, taken from its DBC definition."""

    name: str
    frame_id: int
    sender: str
    receivers: tuple[str, ...]
    length: int
    is_fd: bool
    segment: str
    cycle_s: float | None
    e2e: E2EFields | None
    tick_signal: str | None
    tick_bits: int | None
    dbc_file: str
    comment: str

    @property
    def protected(self) -> bool:
        return self.e2e is not None

    @property
    def scheduled(self) -> ScheduledMessage:
        return ScheduledMessage(
            self.name, self.frame_id, self.sender, self.segment, self.cycle_s, self.length, self.is_fd
        )


def _enum_attribute(db, message, name: str) -> str | None:
    attribute = message.dbc.attributes.get(name) if message.dbc else None
    definition = db.dbc.attribute_definitions.get(name)
    if definition is None:
        return None
    value = attribute.value if attribute is not None else definition.default_value
    if isinstance(value, int) and definition.choices:
        return definition.choices[value]
    return value


def _spec(db, message, path: Path) -> MessageSpec:
    name = message.name
    if message.is_extended_frame or message.frame_id > 0x7FF:
        raise DbcError(f"{path.name}: {name} must have an 11-bit ID")
    if not message.is_fd and message.length > 8:
        raise DbcError(f"{path.name}: classical message {name} has {message.length} bytes")
    if len(message.senders) != 1:
        raise DbcError(f"{path.name}: {name} must have exactly one sender")
    sender = message.senders[0]
    segment = _enum_attribute(db, message, "SbwSegment")
    if segment not in SEGMENTS:
        raise DbcError(f"{path.name}: {name} has SbwSegment {segment!r}, expected one of {SEGMENTS}")
    send_type = message.send_type or "Cyclic"
    if send_type == "Cyclic" and not message.cycle_time:
        raise DbcError(f"{path.name}: cyclic message {name} has no GenMsgCycleTime")
    cycle_s = message.cycle_time / 1000.0 if send_type == "Cyclic" else None
    attrs = message.dbc.attributes if message.dbc else {}
    e2e = None
    if sender in PROTECTED_SENDERS:
        if "E2EDataID" not in attrs:
            raise DbcError(f"{path.name}: {name} is sent by {sender} and needs an E2EDataID")
        crc, counter = f"{name}_CRC", f"{name}_Counter"
        signals = {s.name: s for s in message.signals}
        if crc not in signals or (signals[crc].start, signals[crc].length) != (0, 8):
            raise DbcError(f"{path.name}: {name} needs {crc} at bits 0..7")
        if counter not in signals or (signals[counter].start, signals[counter].length) != (8, 4):
            raise DbcError(f"{path.name}: {name} needs {counter} at bits 8..11")
        e2e = E2EFields(int(attrs["E2EDataID"].value), crc, counter)
    tick_signal = "Tick" if any(s.name == "Tick" for s in message.signals) else None
    tick_bits = message.get_signal_by_name("Tick").length if tick_signal else None
    return MessageSpec(
        name=name,
        frame_id=message.frame_id,
        sender=sender,
        receivers=tuple(message.receivers),
        length=message.length,
        is_fd=message.is_fd,
        segment=segment,
        cycle_s=cycle_s,
        e2e=e2e,
        tick_signal=tick_signal,
        tick_bits=tick_bits,
        dbc_file=path.name,
        comment=message.comment or "",
    )


@dataclass(frozen=True)
class ParsedMessage:
    """One message as the bench keeps it: its spec and its signals' codec layouts."""

    spec: MessageSpec
    signals: tuple[SignalLayout, ...]


@dataclass(frozen=True)
class ParsedDbc:
    """What `Protocol` takes from the DBC files (the form `emulator.protocol.dbc_cache` keeps on disk)."""

    version: int | None
    messages: tuple[ParsedMessage, ...]


def parse_cantools(files: Mapping[Path, Any]) -> ParsedDbc:
    """`files` (each DBC file and its cantools database) as a `ParsedDbc`; `DbcError` on a broken rule."""
    version = None
    messages = []
    for path, db in files.items():
        file_version = db.dbc.attributes.get("SbwProtocolVersion") if db.dbc else None
        if file_version is not None:
            version = int(file_version.value)
        for message in db.messages:
            signals = tuple(layout_from_cantools(s) for s in message.signals)
            messages.append(ParsedMessage(_spec(db, message, path), signals))
    return ParsedDbc(version, tuple(messages))


def _load_cantools(paths: Sequence[Path]) -> dict[Path, Any]:
    """Every DBC file parsed by cantools, strict."""
    import cantools  # here, not at import time: only a parse needs it (it imports python-can)

    files = {}
    for path in paths:
        try:
            files[path] = cantools.database.load_file(str(path), database_format="dbc", strict=True)
        except Exception as exc:  # cantools raises several parse/overlap error types
            raise DbcError(f"{path}: {exc}") from exc
    return files


class Protocol:
    """Every message of `dbc/`, by name and by frame ID."""

    def __init__(
        self,
        parsed: ParsedDbc,
        dbc_paths: Sequence[Path],
        cantools_files: Mapping[Path, Any] | None = None,
    ) -> None:
        """`parsed`: the messages of the DBC files `dbc_paths`; `cantools_files`: their cantools
        databases, if parsed already (else `message` parses them when first asked)."""
        self._dbc_paths = tuple(dbc_paths)
        self._messages: dict[str, Any] | None = None
        if cantools_files is not None:
            self._messages = {m.name: m for db in cantools_files.values() for m in db.messages}
        self._specs: dict[str, MessageSpec] = {}
        self._by_id: dict[int, str] = {}
        self._codecs: dict[str, FastCodec] = {}
        self._records: dict[str, RecordCodec | None] = {}
        self.version = parsed.version
        data_ids: dict[int, str] = {}
        for message in parsed.messages:
            spec = message.spec
            if spec.frame_id in self._by_id or spec.name in self._specs:
                raise DbcError(
                    f"{spec.dbc_file}: {spec.name} (0x{spec.frame_id:03X}) is defined twice in dbc/"
                )
            if spec.e2e is not None:
                if spec.e2e.data_id in data_ids:
                    raise DbcError(
                        f"E2EDataID 0x{spec.e2e.data_id:04X} of {spec.name} is also "
                        f"{data_ids[spec.e2e.data_id]}'s"
                    )
                data_ids[spec.e2e.data_id] = spec.name
            self._specs[spec.name] = spec
            self._by_id[spec.frame_id] = spec.name
            self._codecs[spec.name] = FastCodec(
                spec.name,
                spec.length,
                list(message.signals),
                (spec.e2e.crc_signal, spec.e2e.counter_signal) if spec.e2e else (),
            )
        self.names = tuple(sorted(self._specs, key=lambda n: self._specs[n].frame_id))

    @classmethod
    def load(cls, dbc_dir: str | Path | None = None) -> Protocol:
        """Every `*.dbc` of `dbc_dir` (default: the repo's `dbc/`), parsed with cantools, strict, and
        checked; kept in the disk cache of `emulator.protocol.dbc_cache` (keyed by the files' bytes), so
        that a later load of the same files takes neither cantools' import nor its parse."""
        from emulator.protocol import dbc_cache

        directory = Path(dbc_dir) if dbc_dir is not None else default_dbc_dir()
        paths = sorted(directory.glob("*.dbc"))
        if not paths:
            raise DbcError(f"no *.dbc file in {directory}")
        key = dbc_cache.CacheKey.of(paths)
        parsed = dbc_cache.load(key)
        if parsed is not None:
            return cls(parsed, paths)
        files = _load_cantools(paths)
        parsed = parse_cantools(files)
        protocol = cls(parsed, paths, files)  # checked before it is kept
        dbc_cache.store(key, parsed)
        return protocol

    # --------------------------------------------------------------------------- lookups
    def _name(self, name: str) -> str:
        if name not in self._specs:
            raise UnknownMessageError(f"no message named {name!r} in dbc/")
        return name

    def spec(self, name: str) -> MessageSpec:
        return self._specs[self._name(name)]

    def specs(self) -> tuple[MessageSpec, ...]:
        """All messages, by frame ID (= priority order)."""
        return tuple(self._specs[n] for n in self.names)

    def message(self, name: str):
        """The cantools `Message` (the DBC files parsed by cantools at the first call after a cached load)."""
        name = self._name(name)
        if self._messages is None:
            files = _load_cantools(self._dbc_paths)
            self._messages = {m.name: m for db in files.values() for m in db.messages}
        return self._messages[name]

    def codec(self, name: str) -> FastCodec:
        return self._codecs[self._name(name)]

    def frame_id(self, name: str) -> int:
        return self.spec(name).frame_id

    def name_of(self, frame_id: int) -> str:
        try:
            return self._by_id[frame_id]
        except (KeyError, TypeError):
            raise UnknownMessageError(f"no message with frame ID {frame_id!r} in dbc/") from None

    def knows(self, frame_id: int) -> bool:
        return frame_id in self._by_id

    def is_fd(self, name: str) -> bool:
        return self.spec(name).is_fd

    def segment(self, name: str) -> str:
        return self.spec(name).segment

    def sender_of(self, name: str) -> str:
        return self.spec(name).sender

    def tick_signal(self, name: str) -> str | None:
        return self.spec(name).tick_signal

    def data_id(self, name: str) -> int | None:
        e2e = self.spec(name).e2e
        return e2e.data_id if e2e else None

    def schedule(self) -> list[ScheduledMessage]:
        return [s.scheduled for s in self.specs()]

    # --------------------------------------------------------------------------- frames
    def decode(self, frame_id: int, data: bytes | bytearray, strict: bool = False) -> tuple[str, dict]:
        """(name, values) of any frame. Raises only `UnknownMessageError`, `FrameLengthError` and, with
        `strict`, `SignalRangeError` (all `ProtocolError`)."""
        name = self.name_of(frame_id)
        return name, self._codecs[name].decode(data, strict=strict)

    def encode(self, name: str, signals: Mapping[str, float | int | str]) -> bytes:
        """Plain encode, no E2E (CRC and counter are taken as given): for tools and tests; nodes use `sender`."""
        return self.codec(name).encode(signals)

    def record_codec(self, name: str) -> RecordCodec:
        """The tuple codec of a message (`emulator.protocol.record_codec`), built once; `DbcError` when its
        signals do not tile into byte-aligned struct fields."""
        spec = self.spec(name)
        if spec.name not in self._records:
            codec = self._codecs[spec.name]
            zeroed = frozenset((spec.e2e.crc_signal, spec.e2e.counter_signal)) if spec.e2e else frozenset()
            self._records[spec.name] = RecordCodec.build(spec.name, codec.length, codec.signals, zeroed)
        record = self._records[spec.name]
        if record is None:
            raise DbcError(f"{spec.name}: its signals do not tile into byte-aligned fields (no record codec)")
        return record

    def has_record_codec(self, name: str) -> bool:
        try:
            self.record_codec(name)
        except DbcError:
            return False
        return True

    def sender(self, name: str, first_counter: int = 0, record: bool = False) -> Sender:
        """Send endpoint. `record`: also encode from tuples (`Sender.encode_record`) where the message has a
        record codec."""
        spec = self.spec(name)
        tuple_codec = self.record_codec(name) if record and self.has_record_codec(name) else None
        return Sender(self._codecs[spec.name], spec.e2e, first_counter, tuple_codec)

    def receiver(
        self, name: str, timeout_s: float | None = None, config: E2EConfig | None = None, record: bool = False
    ) -> Receiver:
        """Receive endpoint. Timeout: `timeout_s`, else `config.timeout_s`, else 5 cycle times (None for
        event messages). `record`: the decoded values are the message's record (a named tuple, see
        `record_codec`) instead of a dict."""
        spec = self.spec(name)
        config = config or E2EConfig()
        if timeout_s is None:
            timeout_s = config.timeout_s
        if timeout_s is None and spec.cycle_s is not None:
            timeout_s = DEFAULT_TIMEOUT_CYCLES * spec.cycle_s
        tuple_codec = self.record_codec(name) if record else None
        return Receiver(self._codecs[spec.name], spec.e2e, config, timeout_s, tuple_codec)

    def peek_tick(self, name: str, data: bytes | bytearray, reference_tick: int) -> int | None:
        """The full tick a frame carries (16-bit ticks unwrapped against `reference_tick`), None if it has
        no Tick signal. `FrameLengthError` for a wrong length."""
        spec = self.spec(name)
        if spec.tick_signal is None:
            if len(data) != spec.length:
                raise FrameLengthError(f"{name}: {len(data)} bytes, the DBC says {spec.length}")
            return None
        raw = self._codecs[name].decode_signal(data, spec.tick_signal)
        if spec.tick_bits is not None and spec.tick_bits >= 32:
            return int(raw)
        return unwrap_tick(int(raw), reference_tick, spec.tick_bits or TICK_BITS)

    def with_signal(self, name: str, data: bytes | bytearray, signal: str, value: float | int | str) -> bytes:
        """The frame with one signal replaced; a protected frame keeps its counter and gets a valid CRC
        (the injector's "valid CRC, wrong value" fault)."""
        codec = self.codec(name)
        values: dict[str, float | int | str] = dict(codec.decode(data))
        if signal not in values:
            raise UnknownMessageError(f"{name} has no signal {signal!r}")
        values[signal] = value
        e2e = self._specs[name].e2e
        if e2e is None:
            return codec.encode(values)
        buffer = bytearray(codec.encode(values))
        p01_protect(buffer, e2e.data_id, buffer[1] & 0x0F if buffer[1] & 0x0F < 15 else 0)
        return bytes(buffer)
