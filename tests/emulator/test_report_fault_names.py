"""report.md names an ECU's FaultCode by the DBC's value table, from the codec (no cantools parse)."""

from emulator.protocol import Protocol
from emulator.report import _fault_name


def test_every_fault_code_has_the_dbc_name_and_an_unknown_one_a_question_mark():
    proto = Protocol.load()
    choices = proto.message("ECU1_Status").get_signal_by_name("FaultCode").choices
    assert choices
    for value, name in choices.items():
        assert _fault_name(int(value), lambda: proto) == str(name)
    assert _fault_name(max(int(v) for v in choices) + 1, lambda: proto) == "?"
