"""Random frames into every node's receive path: each one counted, none ever crashes a node, nothing
non-finite reaches the plant or the duty frames."""

from __future__ import annotations

import math
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from emulator.nodes.factory import build_logic
from emulator.protocol import Protocol
from emulator.scenario import load

REPO = Path(__file__).resolve().parents[3]
PROTO = Protocol.load()
SCENARIO = load(REPO / "scenarios/demo.toml", ["duration_s=0.05"])
KNOWN_IDS = sorted(PROTO.spec(n).frame_id for n in PROTO.names)
VALID = {PROTO.spec(n).frame_id: n for n in PROTO.names}

frame_ids = st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, 0x7FF))
payloads = st.binary(min_size=0, max_size=64)
frames = st.lists(st.tuples(frame_ids, payloads, st.integers(-5, 70_000)), min_size=1, max_size=40)


def _outcome_counts(logic) -> int:
    rx = logic.rx
    return (
        rx.unknown_id
        + rx.ignored
        + rx.bad_length
        + rx.bad_payload
        + sum(len(q) for q in logic.pending.values())
    )


def _valid_frames(k: int) -> list[tuple[int, bytes]]:
    """One well-formed frame of each message, so random frames are mixed into real traffic."""
    plant = build_logic("plant", SCENARIO, PROTO)
    return [(out.frame_id, out.data) for out in plant.publish(k)]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(garbage=frames, node=st.sampled_from(["ecu1", "ecu2", "supervisor", "injector"]))
def test_random_frames_are_counted_and_never_crash_a_node(garbage, node):
    logic = build_logic(node, SCENARIO, PROTO, control=None)
    for k in range(3):
        before = _outcome_counts(logic)
        received = logic.rx.frames
        batch = [(fid, data) for fid, data, _ in garbage] + _valid_frames(k)
        for frame_id, data in batch:
            logic.receive(frame_id, data, k)
        assert logic.rx.frames == received + len(batch)
        assert _outcome_counts(logic) == before + len(batch)  # every frame counted once, or queued
        out = logic.step(k)
        for frame in out:
            signals = PROTO.codec(frame.name).decode(frame.data)
            assert all(math.isfinite(float(v)) for v in signals.values())
            if frame.name.endswith("_Duty"):
                assert all(0.0 <= signals[f"Duty{p}"] <= 1.0 for p in "ABC")


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(garbage=frames)
def test_random_frames_never_put_nan_into_the_plant(garbage):
    plant = build_logic("plant", SCENARIO, PROTO)
    for k in range(4):
        for frame_id, data, tick in garbage:
            plant.receive(frame_id, data, tick if frame_id not in VALID else k)
        plant.publish(k)
        plant.advance(k)
        assert plant.end_reason is None
        state = plant.plant.trace_values()
        assert all(math.isfinite(v) for v in state.values())
