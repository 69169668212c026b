"""The outcome a run's node records tell (emulator.outcome.from_nodes), and the signal outcomes."""

from __future__ import annotations

import signal

from emulator.outcome import RunOutcome, from_nodes, interrupted

PLANT = {"name": "plant", "exit_status": 0, "trace_rows": 100}


def test_a_clean_run_is_complete_and_a_node_killed_on_purpose_does_not_count():
    killed = {"name": "ecu2", "exit_status": -9, "killed_on_purpose": True}
    assert from_nodes([PLANT, killed], 100) == RunOutcome.done()


def test_each_way_a_run_can_fail_has_its_reason():
    cases = [
        (
            [{**PLANT, "end_reason": "plant diverged at tick 7: rack_x = 0.3 (beyond +-0.25)"}],
            "plant diverged at tick 7",
        ),
        ([PLANT, {"name": "ecu1", "exit_status": -9}], "node ecu1 killed by SIGKILL (the plant at tick 100)"),
        ([PLANT, {"name": "supervisor", "exit_status": 3}], "node supervisor ended with status 3"),
        (
            [PLANT, {"name": "ecu2", "handler_errors": 2, "first_error": "Traceback\n  x\nKeyError: 'y'\n"}],
            "node ecu2 had 2 handler errors (first: KeyError: 'y')",
        ),
        ([PLANT, {"name": "gateway", "error": "OSError(5)"}], "node gateway failed: OSError(5)"),
        ([{**PLANT, "trace_rows": 40}], "the plant stopped at tick 40 of 100"),
    ]
    for records, reason in cases:
        outcome = from_nodes(records, 100)
        assert not outcome.complete and outcome.exit_status == 1 and outcome.reason.startswith(reason), reason


def test_signals_give_130_and_143_and_say_at_which_tick():
    assert interrupted(signal.SIGINT, 12) == RunOutcome(False, "interrupted by SIGINT at tick 12", 130)
    assert interrupted(signal.SIGTERM, None) == RunOutcome(False, "interrupted by SIGTERM before tick 0", 143)
    assert RunOutcome.incomplete("two\nlines").as_json() == {"complete": False, "reason": "two lines"}


def test_an_unscheduled_lockstep_timeout_makes_the_run_not_reproducible():
    from emulator.outcome import reproducibility_note, unscheduled_timeouts

    clean = [PLANT, {"name": "ecu1", "lockstep_unscheduled_timeouts": 0}]
    assert unscheduled_timeouts(clean) == {} and reproducibility_note(clean) is None
    timed_out = [
        {**PLANT, "lockstep_unscheduled_timeouts": 2},
        {"name": "ecu1", "lockstep_unscheduled_timeouts": 1},
    ]
    assert unscheduled_timeouts(timed_out) == {"plant": 2, "ecu1": 1}
    note = reproducibility_note(timed_out)
    assert (
        note is not None
        and note.startswith("NOT REPRODUCIBLE: 3 lockstep wait(s)")
        and "ecu1 1, plant 2" in note
    )
    assert from_nodes(timed_out, 100) == RunOutcome.done()  # still complete: every tick ran
