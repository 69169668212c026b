"""AUTOSAR E2E Profile 1 (data ID mode BOTH): sender protection, receiver check and the E2E state machine.

Layout (stable, docs/contracts.md): CRC-8 SAE J1850 in byte 0, alive counter 0..14 in the low nibble of byte 1,
the 16-bit data ID of the message (DBC attribute `E2EDataID`) in the CRC (low byte, then high byte),
CRC over bytes 1..n-1. The CRC itself is computed by the `autosar-e2e` package (`e2e.p01`); counters,
statuses and the state machine are ours, because the package only protects and checks the CRC.

Time is never read from a clock here: every call that needs it takes `now_s` (bench time of the tick),
so a lockstep run is deterministic.

Profile check (`P01Checker`, per received frame; after the AUTOSAR E2E library's E2E_P01Check, simplified)
- `WRONGCRC`: CRC wrong or counter 15 (nothing else is updated);
- `INITIAL`: the first frame with a good CRC (its counter becomes the reference);
- `REPEATED`: same counter as the last accepted frame (a stale or repeated frame);
- `OK`: counter = last + 1 (mod 15);
- `OKSOMELOST`: 1 < delta <= MaxDeltaCounter (some frames lost, counted in `lost_frames`);
- `WRONGSEQUENCE`: delta > MaxDeltaCounter. Chosen: the checker re-synchronises on this frame's counter
  at once (AUTOSAR goes through SYNC states; we report the jump once and accept the next frame in order);
- `NONEWDATA`: a receive cycle without any frame (`no_new_data()`, called by `E2EReceiver.poll`).
  MaxDeltaCounter starts at `max_delta_counter_init` and grows by one per NONEWDATA cycle (up to 14), as in
  AUTOSAR: after k silent cycles a counter jump of k + init is "some lost", not a wrong sequence.

State machine (`E2EStateMachine`, AUTOSAR E2E_SM): NODATA -> INIT -> VALID <-> INVALID over a sliding
window of the last `window_size` profile statuses, mapped to P_OK (OK, OKSOMELOST, INITIAL), P_ERROR
(WRONGCRC), and neither (REPEATED, WRONGSEQUENCE, NONEWDATA, which take a window slot and so push OKs out).
- NODATA -> INIT on the first status that is neither ERROR nor NONEWDATA (the window is cleared first);
- INIT -> VALID when errors <= max_error_init and oks >= min_ok_init; INIT -> INVALID when errors > max_error_init;
- VALID stays while errors <= max_error_valid and oks >= min_ok_valid, else INVALID;
- INVALID -> VALID when errors <= max_error_invalid and oks >= min_ok_invalid.
Defaults (one receive cycle = one 1 ms tick, `E2EConfig`): window 5, INIT needs 2 OK and <= 1 error, VALID
holds with >= 3 OK and <= 1 error, INVALID needs 3 OK and 0 errors to recover. Consequences (tested):
one corrupted, repeated or out-of-sequence frame, or two lost frames in a row, keep VALID; two corrupted
frames in the window, three repeated frames (a frozen counter), three out-of-sequence frames, or three
silent cycles make it INVALID; recovery takes 3 good frames once the last error has left the window.

Timeout (`E2EReceiver`): `timed_out` is true when no usable frame came for more than `timeout_s`
(counted from the first call if none ever came). At `poll` a timeout forces INIT/VALID to INVALID (counted
once per timeout as `TIMEOUT`); a NODATA receiver stays NODATA. Default: 5 cycle times of the message.
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass, field

import e2e.p01 as _p01

#: AUTOSAR P01 alive counter modulus (0..14)
COUNTER_MODULUS = 15
#: upper limit of MaxDeltaCounter (AUTOSAR: 14)
MAX_DELTA_COUNTER_LIMIT = 14


class P01Status(enum.Enum):
    """Result of the profile check of one receive event."""

    OK = "OK"
    OKSOMELOST = "OKSOMELOST"
    INITIAL = "INITIAL"
    REPEATED = "REPEATED"
    WRONGSEQUENCE = "WRONGSEQUENCE"
    WRONGCRC = "WRONGCRC"
    NONEWDATA = "NONEWDATA"


class E2EState(enum.IntEnum):
    """E2E state machine states; the numbers are the DBC value table `E2EState`."""

    NODATA = 0
    INIT = 1
    VALID = 2
    INVALID = 3


def _default_data_id_mode_is_both() -> bool:
    """Whether autosar-e2e's P01 functions default to data ID mode BOTH (the bench's), checked at import:
    the per-frame calls below rely on it instead of passing the mode."""
    frame = bytearray(4)
    _p01.e2e_p01_protect(frame, 0x1234, increment_counter=False)
    both = bytearray(4)
    _p01.e2e_p01_protect(both, 0x1234, data_id_mode=_p01.E2E_P01_DATAID_BOTH, increment_counter=False)
    return frame == both and _p01.e2e_p01_check(both, 0x1234) is True


if not _default_data_id_mode_is_both():  # pragma: no cover - a change of the library's default
    raise ImportError("autosar-e2e: the P01 default data ID mode is no longer BOTH")


def p01_protect(buffer: bytearray, data_id: int, counter: int) -> None:
    """Write `counter` into the low nibble of byte 1 and the P01 CRC into byte 0, in place."""
    if not 0 <= counter < COUNTER_MODULUS:
        raise ValueError(f"P01 counter must be 0..14, got {counter}")
    buffer[1] = (buffer[1] & 0xF0) | counter
    _p01.e2e_p01_protect(buffer, data_id, data_id_mode=_p01.E2E_P01_DATAID_BOTH, increment_counter=False)


def p01_protected(data: bytes, data_id: int, counter: int) -> bytes:
    """A copy of `data`, whose counter nibble and CRC byte are 0, with `counter` (0..14, not checked: the
    sender's own sequence) and the P01 CRC written in (the record encode path, once per io frame)."""
    buffer = bytearray(data)
    buffer[1] |= counter
    # data_id_mode left at its default, E2E_P01_DATAID_BOTH (checked at import, above): the keyword cost the
    # C call about 0.1 us of argument parsing, per io frame
    _p01.e2e_p01_protect(buffer, data_id, increment_counter=False)
    return bytes(buffer)


def p01_crc_ok(data: bytes | bytearray, data_id: int) -> bool:
    """True when byte 0 is the P01 CRC of the frame and the counter is 0..14."""
    if data.__class__ is not bytearray:  # autosar-e2e 1.0 wants a writable buffer even to check
        data = bytearray(data)
    return _p01.e2e_p01_check(data, data_id)  # data_id_mode: the default, BOTH (see `p01_protected`)


@dataclass(frozen=True)
class E2EConfig:
    """Receiver parameters (profile check + state machine + timeout); see the module docstring."""

    max_delta_counter_init: int = 1
    window_size: int = 5
    min_ok_init: int = 2
    max_error_init: int = 1
    min_ok_valid: int = 3
    max_error_valid: int = 1
    min_ok_invalid: int = 3
    max_error_invalid: int = 0
    #: seconds without a usable frame until `timed_out`; None: the receiver chooses (5 cycle times)
    timeout_s: float | None = None

    def __post_init__(self) -> None:
        if not 1 <= self.max_delta_counter_init <= MAX_DELTA_COUNTER_LIMIT:
            raise ValueError("max_delta_counter_init must be 1..14")
        if self.window_size < 1:
            raise ValueError("window_size must be >= 1")
        for name in ("min_ok_init", "min_ok_valid", "min_ok_invalid"):
            if not 0 <= getattr(self, name) <= self.window_size:
                raise ValueError(f"{name} must be 0..window_size")
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise ValueError("timeout_s must be > 0")


class P01Checker:
    """Counter and CRC check of one protected message (one instance per receiver)."""

    def __init__(self, data_id: int, max_delta_counter_init: int = 1) -> None:
        self.data_id = data_id
        self.max_delta_counter_init = max_delta_counter_init
        self.max_delta_counter = max_delta_counter_init
        self.last_counter: int | None = None
        self.lost_frames = 0

    def check(self, data: bytes | bytearray, crc_ok: bool | None = None) -> P01Status:
        """`crc_ok`: the CRC result when the caller has checked it already (it is then not computed again)."""
        if not (p01_crc_ok(data, self.data_id) if crc_ok is None else crc_ok):
            return P01Status.WRONGCRC
        counter = data[1] & 0x0F
        if self.last_counter is None:
            self.last_counter = counter
            self.max_delta_counter = self.max_delta_counter_init
            return P01Status.INITIAL
        delta = (counter - self.last_counter) % COUNTER_MODULUS
        if delta == 0:
            return P01Status.REPEATED
        self.last_counter = counter
        allowed = self.max_delta_counter
        self.max_delta_counter = self.max_delta_counter_init
        if delta == 1:
            return P01Status.OK
        if delta <= allowed:
            self.lost_frames += delta - 1
            return P01Status.OKSOMELOST
        return P01Status.WRONGSEQUENCE

    def no_new_data(self) -> P01Status:
        self.max_delta_counter = min(self.max_delta_counter + 1, MAX_DELTA_COUNTER_LIMIT)
        return P01Status.NONEWDATA


class E2EStateMachine:
    """AUTOSAR E2E_SM over a sliding window of profile statuses (see the module docstring)."""

    def __init__(self, config: E2EConfig = E2EConfig()) -> None:
        self.config = config
        self.state = E2EState.NODATA
        self._window: deque[int] = deque(maxlen=config.window_size)  # +1 ok, -1 error, 0 neither
        self.window_size = config.window_size
        self.ok_count = 0
        self.error_count = 0

    def _add(self, status: P01Status) -> None:
        if len(self._window) == self._window.maxlen:
            old = self._window[0]
            self.ok_count -= old == 1
            self.error_count -= old == -1
        # identity tests, not set lookups: Enum hashing is Python-level and this runs per frame
        if status is P01Status.OK or status is P01Status.OKSOMELOST or status is P01Status.INITIAL:
            mark = 1
        else:
            mark = -1 if status is P01Status.WRONGCRC else 0
        self._window.append(mark)
        self.ok_count += mark == 1
        self.error_count += mark == -1

    def clear(self) -> None:
        self._window.clear()
        self.ok_count = self.error_count = 0

    def update(self, status: P01Status) -> E2EState:
        window = self._window
        if (
            self.state is E2EState.VALID
            and self.ok_count == window.maxlen
            and (status is P01Status.OK or status is P01Status.OKSOMELOST)
        ):
            # the steady state, once per frame: a window of good marks only and one more good one leave
            # the window, the counts and VALID as they are (what `_add` and the rules below would do)
            return self.state
        c = self.config
        if self.state is E2EState.NODATA:
            if status is P01Status.WRONGCRC or status is P01Status.NONEWDATA:
                return self.state
            self.clear()
            self.state = E2EState.INIT
        self._add(status)
        ok, err = self.ok_count, self.error_count
        if self.state is E2EState.INIT:
            if err <= c.max_error_init and ok >= c.min_ok_init:
                self.state = E2EState.VALID
            elif err > c.max_error_init:
                self.state = E2EState.INVALID
        elif self.state is E2EState.VALID:
            if not (err <= c.max_error_valid and ok >= c.min_ok_valid):
                self.state = E2EState.INVALID
        elif err <= c.max_error_invalid and ok >= c.min_ok_invalid:
            self.state = E2EState.VALID
        return self.state

    def force_invalid(self) -> None:
        """Timeout: a receiver that had data goes INVALID and must earn VALID again."""
        if self.state in (E2EState.INIT, E2EState.VALID):
            self.state = E2EState.INVALID
            self.clear()


@dataclass
class E2ECounts:
    """How often each outcome happened at one receiver (for nodes.json)."""

    by_status: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in P01Status})
    out_of_range: int = 0
    timeouts: int = 0
    lost_frames: int = 0

    def as_dict(self) -> dict[str, int]:
        return {
            **self.by_status,
            "OUT_OF_RANGE": self.out_of_range,
            "TIMEOUT": self.timeouts,
            "LOST_FRAMES": self.lost_frames,
        }
