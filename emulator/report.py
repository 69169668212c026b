"""A run directory's human report: metrics.json, PNG figures and report.md, from trace.csv alone.

The figures are `emulator.report_figures`' (matplotlib, never imported by a node), drawn in this process
or in the run's figure process (`emulator.figure_process`).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from emulator import metrics
from emulator.outcome import RunOutcome, file_problems, reproducibility_note, unscheduled_timeouts
from emulator.report_figures import MODE_NAMES, FigureData, write_figures
from emulator.run_dir import load_trace, read_json, read_scenario, recorded_outcome

if TYPE_CHECKING:
    from emulator.figure_process import FigureProcess


def _fmt(x: Any, unit: str = "") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.3f}{unit}"
    return f"{x}{unit}"


def _node_lines(nodes: list[dict]) -> list[str]:
    lines = [
        "| node | pid | bus | exit | frames sent | frames received | late/missing | handler errors |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n in nodes:
        lom = n.get("late_or_missing")
        late = sum(v for v in lom.values() if isinstance(v, (int, float))) if isinstance(lom, dict) else 0
        lines.append(
            f"| {n['name']} | {n.get('pid')} | {n.get('bus')} | {n.get('exit_status')} | "
            f"{n.get('frames_sent', '-')} | {n.get('frames_received', '-')} | {late} | "
            f"{n.get('handler_errors', 0)} |"
        )
    for n in nodes:
        if n["name"] == "plant" and isinstance(n.get("io_link"), dict):
            lines += ["", _io_link_line(n["io_link"])]
        if n["name"] == "plant" and isinstance(n.get("tick_lateness_us"), dict):
            lat = n["tick_lateness_us"]
            lines += [
                "",
                f"Realtime clock: {n.get('ticks')} ticks, {n.get('deadline_misses')} deadline misses, "
                f"tick lateness p50 {_fmt(lat.get('p50'))} us, p99 {_fmt(lat.get('p99'))} us, max {_fmt(lat.get('max'))} us"
                + _slips_text(n.get("clock_slips")),
            ]
    return lines


def _slips_text(slips: dict | None) -> str:
    """The realtime clock's slips after host stalls (emulator.runner.clock), or the end of the sentence."""
    if not slips or not slips.get("count"):
        return "; the clock never slipped."
    return (
        f"; the clock slipped {slips['count']} time(s) after host stalls, {slips['total_ms']:g} ms in total "
        f"(the simulated time paused with the host instead of catching up)."
    )


def _io_link_line(link: dict) -> str:
    """The io rate of a two-rate run: the one actually run first, then the one asked for (and, in
    realtime, the one the start-up calibration chose)."""
    configured = link.get("current_loop_hz")
    asked = link.get("current_loop_hz_asked", configured)
    chosen = link.get("current_loop_hz_chosen")
    run = link.get("current_loop_hz_run")
    ran = f"{run:.0f} Hz" if isinstance(run, (int, float)) else "n/a"
    calibration = (
        f" The start-up calibration chose {chosen:g} Hz of the {asked:g} Hz asked "
        f"({_fmt(link.get('calibration_us_per_io_period'))} us per io period of the bench's logics)."
        if chosen is not None
        else ""
    )
    if "io_periods" not in link:  # the calibration chose the CAN rate: the single-rate bench ran
        return f"Io link (current loop): the single-rate bench ran at the CAN rate.{calibration}"
    if link.get("clock") == "realtime":
        late = link.get("io_lateness_us") or {}
        return (
            f"Io link (current loop) run at {ran} of wall time ({configured:g} Hz scheduled): "
            f"{link.get('io_periods')} io periods, {link.get('io_deadline_misses')} io deadline misses, io "
            f"lateness p50 {_fmt(late.get('p50'))} us, p99 {_fmt(late.get('p99'))} us, max "
            f"{_fmt(late.get('max'))} us.{calibration}"
        )
    return (
        f"Io link (current loop) run at {ran} of simulated time (asked {asked:g} Hz, lockstep: every io "
        f"period run): {link.get('io_periods')} io periods, {_fmt(link.get('realtime_factor'))}x real time."
    )


def _bus_lines(run_dir: Path, strict_scan, proto) -> list[str]:
    """Frames per message and bus in can.log (read with python-can's can.LogReader); `strict_scan`: the
    report's cached `count_strict_candump`; `proto`: the report's cached Protocol.load."""
    from collections import Counter

    from emulator.errors import UsageError
    from emulator.nodes.canlog import read_log

    path = run_dir / "can.log"
    if not path.exists():
        return ["(no can.log)"]
    proto = proto()

    def message(frame_id: int) -> str:
        return proto.name_of(frame_id) if proto.knows(frame_id) else f"0x{frame_id:X}"

    counts: Counter = Counter()
    note = ""
    strict = strict_scan(path)  # what python-can would read, without its per-line cost
    if strict is not None:
        for (channel, frame_id), n in strict.items():
            counts[(channel, message(frame_id))] += n
    else:
        try:
            for frame in read_log(path):
                counts[(frame.channel, message(frame.frame_id))] += 1
        except (UsageError, ValueError) as exc:  # e.g. a run cut off in the middle of a line
            note = f"(can.log read up to a bad line: {exc})"
    lines = ["| bus | message | frames |", "|---|---|---|"]
    lines += [f"| {channel} | {name} | {n} |" for (channel, name), n in sorted(counts.items(), key=str)]
    return lines + ([note] if note else [])


def write_report(
    run_dir: str | Path,
    figures: bool | FigureProcess = True,
    outcome: RunOutcome | None = None,
    proto=None,
) -> dict[str, Any]:
    """metrics.json, the figures and report.md of a run directory; returns metrics.json's content.

    ``figures``: draw them here (True), not at all (False), or in the run's started figure process
    (which draws them while this writes the rest).

    ``outcome`` is the run's own (from the command that ran it); without it, an incomplete outcome the run
    recorded in metrics.json is kept. Either way the files are checked, and a missing or cut one makes the
    run incomplete with the problem as its reason. Raises UsageError (one line) only when there is no
    usable scenario.toml. ``proto``: the run's loaded Protocol, if the caller has one (else loaded here,
    once, when the report needs the DBC's names: 0.17 s of cantools)."""
    run_dir = Path(run_dir)
    protocol = (lambda: proto) if proto is not None else functools.cache(_load_protocol)
    scenario = read_scenario(run_dir)
    n_ticks = int(round(scenario["duration_s"] / scenario["tick_s"]))
    trace, cut, trace_problem = load_trace(run_dir)
    rows = None if trace is None else len(trace["t"])
    from emulator.nodes.canlog import count_strict_candump

    # can.log read once for the file check and the report's frame table (1.3 us a line, 86,000 lines per
    # simulated second at a 20 kHz current loop): cached for this report only
    strict_scan = functools.cache(count_strict_candump)
    problems = file_problems(run_dir, n_ticks, rows, cut, strict_scan=strict_scan)
    if trace_problem and trace_problem not in problems:
        problems.insert(0, trace_problem)
    outcome = outcome or recorded_outcome(run_dir)
    if outcome is None or outcome.complete:
        outcome = RunOutcome.incomplete("; ".join(problems)) if problems else RunOutcome.done()
    result: dict[str, Any] = {"scenario": scenario.get("name"), **outcome.as_json()}
    if trace is not None and rows:
        result.update(metrics.compute(trace, scenario))
        result.update(outcome.as_json())
    else:
        result.update({"rms_window_s": metrics.RMS_WINDOW_S, "events": []})
    (run_dir / "metrics.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    nodes = read_json(run_dir / "nodes.json")
    nodes = [n for n in nodes if isinstance(n, dict) and "name" in n] if isinstance(nodes, list) else []
    unscheduled = unscheduled_timeouts(nodes)
    if unscheduled:  # an addition to metrics.json: which nodes' lockstep waits timed out
        result["lockstep_unscheduled_timeouts"] = unscheduled
        (run_dir / "metrics.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    lines = _header_lines(scenario, rows, outcome)
    note = reproducibility_note(nodes)
    if note:
        lines = [note, "", *lines]
    if problems:
        lines += ["", "## Missing or partial files", ""] + [f"- {p}" for p in problems]
    made: list[str] = []
    drawing = None
    if trace is not None and rows:
        if figures is True:
            made = write_figures(run_dir, FigureData.of(trace, scenario))
        elif figures:
            figures.submit(run_dir, FigureData.of(trace, scenario))
            drawing = figures
        lines += _state_lines(trace, nodes, protocol)
        lines += _event_table(result)
    if result.get("events_after_end"):
        lines += [
            "",
            "Events after the end of the run (no metrics): " + ", ".join(result["events_after_end"]),
        ]
    lines += ["", "## Nodes", ""] + _node_lines(nodes)
    lines += (
        ["", "## Frames on the bus (can.log)", ""]
        + _bus_lines(run_dir, strict_scan, protocol)
        + ["", "## Figures", ""]
    )
    if drawing is not None:
        made = drawing.result()
    lines += [f"![{name}]({name})" for name in made]
    (run_dir / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return result


def _header_lines(scenario: dict[str, Any], rows: int | None, outcome: RunOutcome) -> list[str]:
    """The first lines: INCOMPLETE and why (when it is), the title, what was run and how much of it."""
    lines = [f"INCOMPLETE: {outcome.reason}", ""] if not outcome.complete else []
    return lines + [
        f"# Run report: {scenario['name']}",
        "",
        scenario.get("description", "") or "",
        "",
        f"- duration {scenario['duration_s']} s (run: {_fmt_rows(rows, scenario['tick_s'])}), "
        f"tick {scenario['tick_s'] * 1e3:g} ms, seed {scenario.get('seed')}",
        f"- controller `{scenario.get('controller')}`, coupling `{scenario.get('coupling')}`, "
        f"isolation `{scenario.get('isolation')}`, clock `{scenario.get('clock')}`",
    ]


def _load_protocol():
    from emulator.protocol import Protocol

    return Protocol.load()


def _fault_name(code: int, proto) -> str:
    """The DBC's name of an ECUx_Status.FaultCode value (from the codec's value table: a Protocol loaded
    from the DBC cache would parse the DBC with cantools for its `message`, 0.1 s)."""
    choices = proto().codec("ECU1_Status").layout("FaultCode").choices or {}
    return next((name for name, value in choices.items() if value == code), "?")


def _fmt_rows(rows: int | None, tick_s: float) -> str:
    if not rows:
        return "no trace rows"
    return f"{rows} ticks, {rows * tick_s:.3f} s of data"


def _state_lines(trace: dict[str, np.ndarray], nodes: list[dict], proto) -> list[str]:
    ref = trace["motor_angle_ref"]
    err = np.degrees(np.abs(ref - 0.5 * (trace["m1_theta_m"] + trace["m2_theta_m"])))
    lines = [
        f"- final motor angle {np.degrees(trace['m1_theta_m'][-1]):.1f} deg / "
        f"{np.degrees(trace['m2_theta_m'][-1]):.1f} deg (reference {np.degrees(ref[-1]):.1f} deg, "
        f"error {float(err[-1]):.2f} deg)",
        f"- final mode: {MODE_NAMES.get(int(trace['mode'][-1]), '?')}",
    ]
    plant = next((n for n in nodes if n.get("name") == "plant"), {})
    for trip in plant.get("overcurrent_trips") or []:
        lines.append(
            f"- protection: motor {trip.get('motor')}'s gate driver tripped on overcurrent at tick "
            f"{trip.get('tick')} (phase current {_fmt(trip.get('peak_phase_current_a'), ' A')}); "
            "all its gates off from then on"
        )
    for n in nodes:
        if n.get("name") in ("ecu1", "ecu2") and n.get("fault_code"):
            lines.append(
                f"- {n['name']} reported FaultCode {n['fault_code']} ({_fault_name(n['fault_code'], proto)}) "
                f"at tick {n.get('fault_tick')}"
            )
    return lines


def _event_table(result: dict[str, Any]) -> list[str]:
    lines = [
        "",
        "## Events (metric definitions: docs/contracts.md)",
        "",
        "| event | t0 (s) | kind | peak mismatch (A) | steady mismatch (A) | normal peak irms (A) | normal settling (s) | faulty peak irms (A) | faulty settling (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for ev in result["events"]:
        nm, fy = ev.get("normal", {}), ev.get("faulty", {})
        lines.append(
            f"| {ev['name']} | {ev['t0']:.3f} | {ev['kind']} | {_fmt(ev['peak_mismatch'])} | "
            f"{_fmt(ev['steady_mismatch'])} | {_fmt(nm.get('peak_irms'))} | {_fmt(nm.get('settling_time'))} | "
            f"{_fmt(fy.get('peak_irms'))} | {_fmt(fy.get('settling_time'))} |"
        )
    return lines
