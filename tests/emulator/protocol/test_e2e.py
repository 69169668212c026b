"""AUTOSAR E2E Profile 1: reference vectors, our sender against an independent CRC, the receiver's
profile check and state machine under corrupted, repeated, skipped and missing frames, and ticks."""

import e2e
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator.protocol import (
    E2EConfig,
    E2EState,
    P01Status,
    p01_crc_ok,
    p01_protect,
    truncate_tick,
    unwrap_tick,
)

PROTECTED = (
    "SUP_MotorCmd",
    "ECU1_Status",
    "ECU2_Status",
    "ECU1_Duty",
    "ECU2_Duty",
    "ECU1_Hello",
    "ECU2_Hello",
    "SUP_Hello",
)


def crc8_j1850_p01(data_id: int, payload_after_crc: bytes) -> int:
    """Independent bitwise CRC-8 SAE J1850 (polynomial 0x1D) as P01 uses it: register starts at 0x00 and
    runs over data ID low byte, high byte, then the payload after the CRC byte (no final XOR: the
    library's 0xFF start/final XORs cancel; see AUTOSAR PRS E2E Profile 1)."""
    crc = 0
    for byte in bytes([data_id & 0xFF, data_id >> 8]) + payload_after_crc:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def test_oracle_is_crc8_sae_j1850():
    assert crc8_sae_j1850(b"123456789") == 0x4B  # the published check value of CRC-8/SAE-J1850


def test_p01_reference_vectors():
    """AUTOSAR PRS E2E protocol, Profile 1 examples (data ID 0x123, mode BOTH, 8 zero bytes): counter 0 ->
    CRC 0xCC, counter 1 -> CRC 0x91 (the same vectors as the autosar-e2e package's tests)."""
    frame = bytearray(8)
    p01_protect(frame, 0x123, 0)
    assert frame == bytearray(b"\xcc\x00\x00\x00\x00\x00\x00\x00")
    p01_protect(frame, 0x123, 1)
    assert frame == bytearray(b"\x91\x01\x00\x00\x00\x00\x00\x00")
    assert p01_crc_ok(bytes(frame), 0x123)
    assert crc8_j1850_p01(0x123, bytes(7)) == 0xCC
    assert not p01_crc_ok(b"\xcc\x10\x00\x00\x00\x00\x00\x00", 0x123)  # same CRC, other high nibble
    bad_counter = bytearray(8)
    bad_counter[1] = 15
    bad_counter[0] = crc8_j1850_p01(0x123, bytes(bad_counter[1:]))
    assert not p01_crc_ok(bytes(bad_counter), 0x123)  # counter 15 is never valid


def _values(proto, name, seed):
    codec = proto.codec(name)
    spec = proto.spec(name)
    out = {}
    for i, s in enumerate(codec.signals):
        if s.name in (spec.e2e.crc_signal, spec.e2e.counter_signal):
            continue
        span = s.maximum - s.minimum
        v = s.minimum + span * (((seed * 7919 + i * 104729) % 1000) / 1000.0)
        out[s.name] = round(v) if s.is_identity else v
    return out


@pytest.mark.parametrize("name", PROTECTED)
def test_sender_matches_independent_crc_and_counts_0_to_14(proto, name):
    tx = proto.sender(name)
    data_id = proto.data_id(name)
    counters = []
    for k in range(40):
        frame = tx.encode(_values(proto, name, k))
        counters.append(frame[1] & 0x0F)
        assert frame[0] == crc8_j1850_p01(data_id, frame[1:])
        assert e2e.p01.e2e_p01_check(bytearray(frame), data_id)  # the package accepts every frame
    assert counters == [k % 15 for k in range(40)]


def test_data_id_protects_against_masquerade(proto):
    """An ECU1_Status payload with ECU2_Status's ID fails the CRC (different data IDs)."""
    frame = proto.sender("ECU1_Status").encode(_values(proto, "ECU1_Status", 1))
    rx = proto.receiver("ECU2_Status")
    assert rx.receive(frame, 0.0).status is P01Status.WRONGCRC


class Link:
    """A sender and a receiver of one message, ticking at 1 ms."""

    def __init__(self, proto, name="SUP_MotorCmd", config=None, timeout_s=None):
        self.proto, self.name = proto, name
        self.tx = proto.sender(name)
        self.rx = proto.receiver(name, timeout_s=timeout_s, config=config)
        self.k = 0

    def frame(self, counter=None):
        return self.tx.encode(_values(self.proto, self.name, self.k), counter=counter)

    def cycle(self, *frames):
        """One tick: deliver these frames, then poll. Returns (statuses, state after poll)."""
        now = self.k * 1e-3
        statuses = [self.rx.receive(f, now).status for f in frames]
        state = self.rx.poll(now)
        self.k += 1
        return statuses, state

    def good(self, n):
        for _ in range(n):
            self.cycle(self.frame())


def test_start_up_goes_nodata_init_valid(proto):
    link = Link(proto)
    assert link.rx.state is E2EState.NODATA
    assert link.cycle() == ([], E2EState.NODATA)  # nothing yet: NONEWDATA keeps NODATA
    assert link.cycle(link.frame()) == ([P01Status.INITIAL], E2EState.INIT)
    assert link.cycle(link.frame()) == ([P01Status.OK], E2EState.VALID)  # min_ok_init = 2


def test_one_corrupted_byte_is_wrongcrc_and_two_make_invalid(proto):
    link = Link(proto)
    link.good(6)
    bad = bytearray(link.frame())
    bad[5] ^= 0x01
    statuses, state = link.cycle(bytes(bad))
    assert statuses == [P01Status.WRONGCRC] and state is E2EState.VALID  # 1 error <= max_error_valid
    bad = bytearray(link.frame())
    bad[3] ^= 0x80
    statuses, state = link.cycle(bytes(bad))
    assert statuses == [P01Status.WRONGCRC] and state is E2EState.INVALID  # 2 errors in the window
    # recovery: 3 OK and the errors out of the 5-slot window
    states = [link.cycle(link.frame())[1] for _ in range(5)]
    assert states[:2] == [E2EState.INVALID] * 2 and states[-1] is E2EState.VALID
    assert link.rx.counts.by_status["WRONGCRC"] == 2
    assert link.rx.counts.as_dict()["WRONGCRC"] == 2


def test_corrupted_frames_never_deliver_signals(proto):
    link = Link(proto)
    link.good(3)
    bad = bytearray(link.frame())
    bad[0] ^= 0xFF
    result = link.rx.receive(bytes(bad), 0.01)
    assert result.signals is None and not result.usable and not result.valid


def test_repeated_counter(proto):
    link = Link(proto)
    link.good(6)
    frame = link.frame()
    assert link.cycle(frame)[0] == [P01Status.OK]
    statuses, state = link.cycle(frame)  # the same frame again (stale)
    assert statuses == [P01Status.REPEATED] and state is E2EState.VALID
    assert not link.rx.receive(frame, 0.1).usable
    # a frozen sender: the same frame every cycle -> INVALID after 3 repeats in the window
    link2 = Link(proto)
    link2.good(6)
    frozen = link2.frame()
    link2.cycle(frozen)
    states = [link2.cycle(frozen)[1] for _ in range(3)]
    assert states == [E2EState.VALID, E2EState.VALID, E2EState.INVALID]


def test_skipped_counter_is_wrongsequence_then_resyncs(proto):
    link = Link(proto)
    link.good(6)
    link.tx.counter = (link.tx.counter + 4) % 15  # the sender skips 4 counter values
    statuses, state = link.cycle(link.frame())
    assert statuses == [P01Status.WRONGSEQUENCE] and state is E2EState.VALID
    assert link.cycle(link.frame())[0] == [P01Status.OK]  # re-synchronised on the new counter
    # a sender that keeps jumping goes INVALID after 3 jumps in the window
    link2 = Link(proto)
    link2.good(6)
    states = []
    for _ in range(3):
        link2.tx.counter = (link2.tx.counter + 3) % 15
        states.append(link2.cycle(link2.frame())[1])
    assert states == [E2EState.VALID, E2EState.VALID, E2EState.INVALID]


def test_lost_frame_after_a_silent_cycle_is_oksomelost(proto):
    link = Link(proto)
    link.good(6)
    link.frame()  # sent but lost on the wire
    assert link.cycle() == ([], E2EState.VALID)  # NONEWDATA widens MaxDeltaCounter to 2
    statuses, state = link.cycle(link.frame())
    assert statuses == [P01Status.OKSOMELOST] and state is E2EState.VALID
    assert link.rx.counts.lost_frames == 1
    assert link.rx.counts.by_status["NONEWDATA"] == 1


def test_silent_sender_goes_invalid_then_times_out(proto):
    link = Link(proto, timeout_s=0.005)
    link.good(6)
    states = [link.cycle()[1] for _ in range(7)]
    # window 5 with >= 3 OK needed: the third silent cycle leaves 2 OK -> INVALID
    assert states[:3] == [E2EState.VALID, E2EState.VALID, E2EState.INVALID]
    last_ok = 5e-3
    rx = link.rx
    assert not rx.timed_out(last_ok + 0.005) and rx.timed_out(last_ok + 0.0051)
    assert rx.counts.timeouts == 1
    # the sender comes back: counter far ahead is accepted as some lost (MaxDeltaCounter grew), and
    # VALID needs 3 OK with no error in the window
    states = [link.cycle(link.frame())[1] for _ in range(3)]
    assert states == [E2EState.INVALID, E2EState.INVALID, E2EState.VALID]
    assert not rx.timed_out(link.k * 1e-3)


def test_timeout_forces_invalid_even_when_polled_rarely(proto):
    """A receiver polled only every 10 ms still goes INVALID on the timeout, not on the window."""
    link = Link(proto, timeout_s=0.005)
    for k in range(3):
        link.rx.receive(link.frame(), k * 0.01)
        link.rx.poll(k * 0.01)
    assert link.rx.state is E2EState.VALID
    assert link.rx.poll(0.026) is E2EState.INVALID
    assert link.rx.counts.timeouts == 1


def test_never_heard_sender_stays_nodata_and_times_out(proto):
    rx = proto.receiver("ECU2_Status")
    assert rx.timeout_s == pytest.approx(0.005)  # default: 5 cycle times
    for k in range(10):
        rx.poll(k * 1e-3)
    assert rx.state is E2EState.NODATA and rx.timed_out(0.009)


def test_unprotected_receiver_has_the_same_state_machine(proto):
    tx, rx = proto.sender("PLANT_M1_Sense"), proto.receiver("PLANT_M1_Sense")
    values = {
        "Tick": 1,
        "Ia": 1.0,
        "Ib": -0.5,
        "Ic": -0.5,
        "ThetaE": 1.0,
        "OmegaM": 3.0,
        "ThetaM": 12.0,
        "Vdc": 150,
        "DriverFault": 0,
    }
    assert rx.receive(tx.encode(values), 0.0).status is P01Status.OK
    rx.poll(0.0)
    rx.receive(tx.encode(values), 0.001)
    assert rx.poll(0.001) is E2EState.VALID


def test_out_of_range_value_with_valid_crc_is_counted_not_used(proto):
    """Motor must be 1..2: a CRC-valid frame with raw 0 is counted and not usable (FI is unprotected)."""
    rx = proto.receiver("FI_GateFault")
    frame = proto.encode("FI_GateFault", {"Tick": 1, "Motor": 1, "OpenMask": 1})
    bad = bytes([frame[0], frame[1], frame[2] & ~0x03])  # Motor = 0
    result = rx.receive(bad, 0.0)
    assert not result.usable and result.signals is None and rx.counts.out_of_range == 1


def test_with_signal_keeps_counter_and_makes_a_valid_crc(proto):
    link = Link(proto)
    link.good(4)
    frame = link.frame()
    forged = proto.with_signal("SUP_MotorCmd", frame, "IqDemand1", 55.5)
    assert forged[1] & 0x0F == frame[1] & 0x0F and forged != frame
    result = link.rx.receive(forged, 0.01)
    assert result.status is P01Status.OK and result.signals["IqDemand1"] == pytest.approx(55.5, abs=0.005)


def test_state_machine_parameters_are_validated():
    with pytest.raises(ValueError):
        E2EConfig(window_size=3, min_ok_valid=4)
    with pytest.raises(ValueError):
        E2EConfig(max_delta_counter_init=15)


@settings(max_examples=500, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(-32767, 32767))
def test_unwrap_tick_recovers_ticks_within_half_the_range(reference, offset):
    true = reference + offset
    if true < 0:
        return
    assert unwrap_tick(truncate_tick(true), reference) == true


def test_peek_tick(proto):
    frame = proto.sender("ECU1_Duty").encode(
        {"GateEnable": 1, "Tick": truncate_tick(70000), "DutyA": 0.1, "DutyB": 0.2, "DutyC": 0.3}
    )
    assert proto.peek_tick("ECU1_Duty", frame, reference_tick=69990) == 70000
    tick32 = proto.encode("PLANT_Tick", {"Tick": 4_000_000_000, "BenchState": "running"})
    assert proto.peek_tick("PLANT_Tick", tick32, reference_tick=0) == 4_000_000_000
    assert (
        proto.peek_tick("PLANT_Hello", proto.encode("PLANT_Hello", {"NodeState": 1, "ProtocolVersion": 1}), 0)
        is None
    )


def test_a_crc_checked_on_arrival_is_not_checked_again(proto):
    """`Receiver.receive(data, now, crc_ok)`: the node's receive path checks the CRC once, on arrival, and
    hands the result on; the receiver trusts it (so a wrong result is visible: here, it says WRONGCRC)."""
    tx, rx = proto.sender("SUP_MotorCmd"), proto.receiver("SUP_MotorCmd")
    values = {n: 0 for n in proto.codec("SUP_MotorCmd").signal_names if not n.startswith("SUP_MotorCmd_")}
    frame = tx.encode(values)
    assert rx.receive(frame, 0.0, crc_ok=False).status is P01Status.WRONGCRC
    assert rx.receive(frame, 0.001, crc_ok=True).status is P01Status.INITIAL
