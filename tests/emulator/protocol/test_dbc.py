"""The DBC files themselves: two parsers agree, the layout rules hold, scaling covers what the bench needs."""

import math

import canmatrix.formats
import cantools
import pytest

from emulator.protocol import PROTECTED_SENDERS

NODES = {"PLANT", "ECU1", "ECU2", "SUP", "FI"}

#: docs/design.md's message table: message -> signals (CRC/Counter added for protected ones)
DESIGN_TABLE = {
    "SUP_MotorCmd": {"Tick", "Mode", "IqDemand1", "IqDemand2", "CouplingEnable", "LoadTransferStep"},
    "ECU1_Status": {"Tick", "IqMeas", "IdMeas", "IqRef", "FaultCode", "State", "Controller"},
    "ECU2_Status": {"Tick", "IqMeas", "IdMeas", "IqRef", "FaultCode", "State", "Controller"},
    "ECU1_Duty": {"Tick", "DutyA", "DutyB", "DutyC", "GateEnable"},
    "ECU2_Duty": {"Tick", "DutyA", "DutyB", "DutyC", "GateEnable"},
    "PLANT_M1_Sense": {"Tick", "Ia", "Ib", "Ic", "ThetaE", "OmegaM", "ThetaM"},
    "PLANT_M2_Sense": {"Tick", "Ia", "Ib", "Ic", "ThetaE", "OmegaM", "ThetaM"},
    "PLANT_Vehicle": {"Tick", "RackPos", "DeltaF", "VehicleSpeed"},
    "PLANT_SteerReq": {"Tick", "SteerAngle", "SteerRate"},
    "PLANT_Tick": {"Tick", "BenchState"},
    "FI_GateFault": {"Motor", "OpenMask", "Tick"},
    "FI_FaultNotice": {"Motor", "Kind", "Tick"},
    **{f"{n}_Hello": {"NodeState", "ProtocolVersion"} for n in ("ECU1", "ECU2", "SUP", "FI", "PLANT")},
}

#: enum signals and the value names their tables must contain
ENUMS = {
    "Mode": {0: "dual", 1: "single_ecu1", 2: "single_ecu2", 3: "safe_stop"},
    "Controller": {0: "pi", 1: "stsmc", 2: "hinf", 3: "sade_stsmc"},
    "Coupling": {0: "none", 1: "pid", 2: "fuzzy_pid"},
    "State": {0: "init", 2: "run", 3: "degraded", 5: "gates_off", 6: "fault"},
    "FaultCode": {
        0: "none",
        1: "open_S1",
        6: "open_S6",
        7: "open_phase_a",
        9: "open_phase_c",
        11: "overcurrent",
        12: "sensor_input_lost",
        13: "supervisor_lost",
    },
    "BenchState": {0: "waiting", 1: "running", 2: "stopping"},
    "NodeState": {0: "starting", 1: "ready", 2: "running"},
    "Kind": {
        1: "gate_open",
        3: "frame_drop",
        4: "frame_corrupt",
        5: "frame_delay",
        8: "node_kill",
        9: "node_freeze",
    },
}


@pytest.fixture(scope="module")
def cantools_dbs(dbc_paths):
    return {p.name: cantools.database.load_file(str(p), strict=True) for p in dbc_paths}


@pytest.fixture(scope="module")
def canmatrix_dbs(dbc_paths):
    return {p.name: canmatrix.formats.loadp_flat(str(p)) for p in dbc_paths}


def all_messages(cantools_dbs):
    return [m for db in cantools_dbs.values() for m in db.messages]


def bits_of(signal):
    """Payload bit positions of a little-endian signal."""
    return set(range(signal.start, signal.start + signal.length))


def test_nodes_are_the_five_of_the_contract(cantools_dbs):
    for db in cantools_dbs.values():
        assert {n.name for n in db.nodes} == NODES


def test_cantools_and_canmatrix_agree_on_ids_lengths_and_layouts(cantools_dbs, canmatrix_dbs):
    for name, db in cantools_dbs.items():
        cm = canmatrix_dbs[name]
        assert {m.name for m in db.messages} == {f.name for f in cm.frames}
        for message in db.messages:
            frame = cm.frame_by_name(message.name)
            assert frame.arbitration_id.id == message.frame_id
            assert not frame.arbitration_id.extended
            assert frame.size == message.length
            assert bool(frame.is_fd) == message.is_fd
            assert {s.name for s in frame.signals} == {s.name for s in message.signals}
            for signal in message.signals:
                other = frame.signal_by_name(signal.name)
                assert other.is_little_endian and signal.byte_order == "little_endian"
                assert (other.start_bit, other.size, bool(other.is_signed)) == (
                    signal.start,
                    signal.length,
                    signal.is_signed,
                ), signal.name
                assert float(other.factor) == pytest.approx(signal.scale, rel=1e-12)
                assert float(other.offset) == pytest.approx(signal.offset, abs=1e-12)
                assert float(other.min) == pytest.approx(signal.minimum, rel=1e-9, abs=1e-12)
                assert float(other.max) == pytest.approx(signal.maximum, rel=1e-9, abs=1e-12)


def test_design_table_messages_and_signals_exist(cantools_dbs):
    by_name = {m.name: m for m in all_messages(cantools_dbs)}
    for name, signals in DESIGN_TABLE.items():
        assert name in by_name, name
        have = {s.name for s in by_name[name].signals}
        assert signals <= have, (name, signals - have)


def test_ids_unique_standard_and_priority_order(cantools_dbs):
    messages = all_messages(cantools_dbs)
    ids = [m.frame_id for m in messages]
    assert len(ids) == len(set(ids))
    assert all(0 <= i <= 0x7FF and not m.is_extended_frame for i, m in zip(ids, messages))
    by_name = {m.name: m.frame_id for m in messages}
    # safety command first, heartbeats last
    assert by_name["SUP_MotorCmd"] == min(ids)
    assert all(by_name[f"{n}_Hello"] > by_name["PLANT_Tick"] for n in NODES)


def test_no_overlap_and_every_signal_fits(cantools_dbs):
    for message in all_messages(cantools_dbs):
        used: set[int] = set()
        for signal in message.signals:
            bits = bits_of(signal)
            assert max(bits) < 8 * message.length, (message.name, signal.name)
            assert not used & bits, (message.name, signal.name)
            used |= bits


def test_frame_formats_classical_unless_more_than_8_bytes(cantools_dbs):
    for message in all_messages(cantools_dbs):
        if message.is_fd:
            used = max(max(bits_of(s)) for s in message.signals) + 1
            assert used > 64, f"{message.name} is CAN FD but its signals fit 8 bytes"
            assert message.length in (12, 16, 20, 24, 32, 48, 64)
            assert "CAN FD" in (message.comment or ""), f"{message.name}: FD needs a reason in its comment"
        else:
            assert message.length <= 8


def test_protected_messages_have_the_p01_layout_and_unique_data_ids(cantools_dbs):
    data_ids = []
    for message in all_messages(cantools_dbs):
        attrs = message.dbc.attributes
        protected = message.senders[0] in PROTECTED_SENDERS
        assert ("E2EDataID" in attrs) == protected, message.name
        if not protected:
            continue
        data_id = attrs["E2EDataID"].value
        assert 0 <= data_id <= 0xFFFF
        data_ids.append(data_id)
        crc = message.get_signal_by_name(f"{message.name}_CRC")
        counter = message.get_signal_by_name(f"{message.name}_Counter")
        assert (crc.start, crc.length, crc.is_signed) == (0, 8, False)
        assert (counter.start, counter.length, counter.is_signed) == (8, 4, False)
        assert (counter.minimum, counter.maximum) == (0, 14)
    assert len(data_ids) == len(set(data_ids)) >= 8


def test_periodic_messages_have_cycle_times_and_segments(cantools_dbs):
    for _name, db in cantools_dbs.items():
        segment_choices = db.dbc.attribute_definitions["SbwSegment"].choices
        assert list(segment_choices) == ["control", "io"]
        for message in db.messages:
            if message.send_type == "Cyclic":
                assert message.cycle_time and message.cycle_time > 0, message.name
            else:
                assert message.send_type == "Event" and message.name.startswith("FI_"), message.name
            assert "SbwSegment" in message.dbc.attributes, message.name
            if "Tick" in {s.name for s in message.signals} and message.send_type == "Cyclic":
                assert message.cycle_time == 1, f"{message.name}: tick messages run at the 1 ms tick"


def test_value_tables_for_every_enum(cantools_dbs):
    seen = set()
    for message in all_messages(cantools_dbs):
        for signal in message.signals:
            if signal.name in ENUMS:
                seen.add(signal.name)
                choices = {int(k): str(v) for k, v in (signal.choices or {}).items()}
                for value, label in ENUMS[signal.name].items():
                    assert choices.get(value) == label, (message.name, signal.name, value)
                # every enumerated value fits the signal
                assert max(choices) < 1 << signal.length
    assert seen == set(ENUMS)


def test_every_signal_is_commented_with_range_and_resolution(cantools_dbs):
    for message in all_messages(cantools_dbs):
        assert message.comment, message.name
        for signal in message.signals:
            assert signal.comment, (message.name, signal.name)
            if not signal.choices and signal.scale != 1:
                assert "resolution" in signal.comment and "Range" in signal.comment, signal.name


def _by_signal(cantools_dbs, name):
    return [(m, s) for m in all_messages(cantools_dbs) for s in m.signals if s.name == name]


def test_currents_cover_100_a_at_10_ma(cantools_dbs):
    names = ("Ia", "Ib", "Ic", "IqMeas", "IdMeas", "IqRef", "IqDemand1", "IqDemand2")
    for name in names:
        pairs = _by_signal(cantools_dbs, name)
        assert pairs, name
        for message, signal in pairs:
            assert signal.scale <= 0.01 + 1e-15
            assert signal.minimum <= -100.0 and signal.maximum >= 100.0, (message.name, name)


def test_angles_do_not_wrap_ambiguously(cantools_dbs):
    five_turns_beyond_720 = math.radians(720) + 5 * 2 * math.pi
    for name in ("ThetaM", "MotorAngleRef"):
        for _message, signal in _by_signal(cantools_dbs, name):
            assert signal.minimum <= -five_turns_beyond_720 and signal.maximum >= five_turns_beyond_720
    for _message, signal in _by_signal(cantools_dbs, "ThetaE"):
        assert signal.minimum == 0 and 2 * math.pi - 1e-3 < signal.maximum < 2 * math.pi
        assert signal.scale == pytest.approx(2 * math.pi / 65536)
    # a full steering-wheel lock (540 deg) is representable
    for _message, signal in _by_signal(cantools_dbs, "SteerAngle"):
        assert signal.maximum >= math.radians(540) and signal.minimum <= -math.radians(540)


def test_tick_counters(cantools_dbs):
    for message, signal in _by_signal(cantools_dbs, "Tick"):
        assert not signal.is_signed and signal.scale == 1 and signal.offset == 0
        assert signal.length == (32 if message.name == "PLANT_Tick" else 16), message.name


def test_protocol_loader_agrees_with_cantools(proto, cantools_dbs):
    messages = all_messages(cantools_dbs)
    assert set(proto.names) == {m.name for m in messages}
    for m in messages:
        spec = proto.spec(m.name)
        assert (spec.frame_id, spec.length, spec.is_fd, spec.sender) == (
            m.frame_id,
            m.length,
            m.is_fd,
            m.senders[0],
        )
        assert proto.name_of(m.frame_id) == m.name
        assert (spec.e2e is not None) == (m.senders[0] in PROTECTED_SENDERS)
        assert spec.segment in ("control", "io")
    assert proto.version == 1
    # the io segment is exactly the plant I/O
    io = {s.name for s in proto.specs() if s.segment == "io"}
    assert io == {
        "ECU1_Duty",
        "ECU2_Duty",
        "PLANT_M1_Sense",
        "PLANT_M2_Sense",
        "PLANT_Vehicle",
        "FI_GateFault",
    }
