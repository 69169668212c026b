"""`sbw-hil node NAME` by hand on vcan0: each node a separate command, as a user would in six terminals.

The recorder first (it must listen before the first frame), then the ECUs, the supervisor and the
injector, each started on its own and reporting `ready`, then the plant, which waits for every hello it
`--expect`s. A second run leaves the injector out (`--expect ecu1,ecu2,supervisor`) and still completes.
"""

from __future__ import annotations

from socketcan_bench_support import REPO, SINGLE_RATE, RunDir, frame_of, start_node

#: the injector's frames (dbc/sbw.dbc): FI_GateFault, FI_FaultNotice, FI_Hello
INJECTOR_IDS = {0x100, 0x110, 0x705}
TICKS = 60  # what these tests check is the start-up by hand; the ticks after it only have to run
SCENARIO = REPO / "scenarios" / "demo.toml"
READY_TIMEOUT_S = 300.0


def _ready(proc) -> None:
    line = proc.stdout.readline().strip()
    assert line == "ready", proc.stderr.read() if proc.poll() is not None else line


def _run_by_hand(vcan: str, out, nodes: list[str]) -> RunDir:
    (out / "nodes").mkdir(parents=True, exist_ok=True)
    common = ("--set", f"duration_s={TICKS / 1000}", *SINGLE_RATE)
    procs = {}
    try:
        procs["recorder"] = start_node("recorder", SCENARIO, f"socketcan:{vcan}", out, *common)
        _ready(procs["recorder"])
        for name in nodes:
            procs[name] = start_node(name, SCENARIO, f"socketcan:{vcan}", out, *common)
        for name in nodes:
            _ready(procs[name])
        procs["plant"] = start_node(
            "plant", SCENARIO, f"socketcan:{vcan}", out, *common, f"--expect={','.join(nodes)}"
        )
        _ready(procs["plant"])
        codes = {name: proc.wait(timeout=READY_TIMEOUT_S) for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert codes == {name: 0 for name in procs}, {n: p.stderr.read()[-2000:] for n, p in procs.items()}
    return RunDir(out)


def _stats(run: RunDir, name: str) -> dict:
    import json

    return json.loads((run.path / "nodes" / f"{name}.json").read_text())


def test_six_commands_run_the_demo(vcan_channel, tmp_path):
    run = _run_by_hand(vcan_channel, tmp_path, ["ecu1", "ecu2", "supervisor", "injector"])
    assert len(run.trace_rows()) == TICKS
    assert _stats(run, "plant")["late_or_missing"] == {}
    assert _stats(run, "recorder")["frames_received"] == len(run.log_lines()) > 10 * TICKS
    assert 0x705 in {frame_of(line)[0] for line in run.log_lines()}  # the injector said hello


def test_leaving_the_injector_out_still_completes(vcan_channel, tmp_path):
    run = _run_by_hand(vcan_channel, tmp_path, ["ecu1", "ecu2", "supervisor"])
    assert len(run.trace_rows()) == TICKS
    assert not (run.path / "nodes" / "injector.json").exists()
    # nobody armed the demo's gate fault (at 0.4 s, past these runs' end): the bus shows no injector at all
    assert not INJECTOR_IDS & {frame_of(line)[0] for line in run.log_lines()}
