"""What a campaign row holds besides the firm metrics: the fault detection, read from nodes.json."""

from __future__ import annotations

from typing import Any

from emulator.protocol.bench import other_motor


def detection_of(nodes: list[dict], data: dict[str, Any]) -> dict[str, Any]:
    """The first gate fault: its tick vs the tick the faulty motor's ECU reported it (``fault_tick``, with
    its ``fault_code``) and the supervisor acted on it, as latencies in s; the healthy ECU's report (a
    false alarm when not null). Empty for a scenario without a gate fault."""
    gate = [f for f in data["faults"] if f["kind"] == "gate_open"]
    if not gate:
        return {}
    fault = gate[0]
    tick_s = float(data["tick_s"])
    by_name = {n["name"]: n for n in nodes}
    ecu = by_name.get(f"ecu{int(fault['motor'])}", {})
    sup = by_name.get("supervisor", {})

    def latency(tick: int | None) -> float | None:
        return None if tick is None else tick * tick_s - fault["t"]

    return {
        "fault_t": fault["t"],
        "motor": int(fault["motor"]),
        "switches": fault["switches"],
        "ecu_fault_code": ecu.get("fault_code"),
        "ecu_fault_tick": ecu.get("fault_tick"),
        "supervisor_fault_tick": sup.get("fault_tick"),
        "ecu_latency_s": latency(ecu.get("fault_tick")),
        "supervisor_latency_s": latency(sup.get("fault_tick")),
        "other_ecu_fault_tick": by_name.get(f"ecu{other_motor(int(fault['motor']))}", {}).get("fault_tick"),
    }
