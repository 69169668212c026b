"""Node and frame faults, floods, handler bugs: the bench degrades as specified and never crashes."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tests.bench.conftest import REPO, run_cli
from tests.cli import SINGLE_RATE_SETTING


@pytest.fixture(scope="module")
def ecu_kill(runs_dir):
    return run_cli(
        runs_dir / "ecu_kill", "run", "scenarios/faults/ecu_kill.toml", "--bus", "virtual:test-kill"
    )


@pytest.fixture(scope="module")
def frame_loss(runs_dir):
    return run_cli(
        runs_dir / "frame_loss", "run", "scenarios/faults/frame_loss.toml", "--bus", "virtual:test-loss"
    )


def test_ecu_kill_enters_single_mode_at_offlines_tick(ecu_kill, runs_dir):
    assert ecu_kill.returncode == 0, ecu_kill.stderr  # killed on purpose: not a failure
    nodes = ecu_kill.nodes()
    assert nodes["ecu2"]["killed_on_purpose"] is True
    assert all(n["exit_status"] == 0 for name, n in nodes.items() if name != "ecu2")
    kill_tick = 400
    timeout = 10  # supervisor.status_timeout_ticks
    # ECU2 stops before its tick 400 (its last status is tagged 399), from the fault schedule, not when a
    # wall-clock signal lands: the supervisor's status timeout runs out at 400 + 10 and it switches one tick
    # later, exactly as offline
    assert nodes["ecu2"]["killed_at_tick"] == kill_tick
    changes = nodes["supervisor"]["mode_changes"]
    offline = run_cli(runs_dir / "ecu_kill_offline", "offline", "scenarios/faults/ecu_kill.toml")
    assert offline.returncode == 0, offline.stderr
    assert (
        changes
        == offline.nodes()["supervisor"]["mode_changes"]
        == [{"tick": kill_tick + timeout + 1, "mode": 1}]
    )
    assert nodes["supervisor"]["e2e"]["ECU2_Status"]["TIMEOUT"] == 1
    tr = ecu_kill.trace()
    after = slice(changes[0]["tick"] + 50, None)
    assert np.all(tr["mode"][after] == 1)
    assert np.all(tr["m2_irms"][after] < 0.5)  # the plant's gate-driver watchdog: motor 2 off
    assert nodes["plant"]["watchdog_trips"]["2"] == 1
    theta = np.degrees(tr["m1_theta_m"][-1])
    assert abs(theta - 720) < 8.0  # the rack still tracks on one motor


def test_frame_loss_is_counted_held_then_degraded(frame_loss):
    assert frame_loss.returncode == 0, frame_loss.stderr
    nodes = frame_loss.nodes()
    gw = nodes["gateway"]
    assert gw["dropped"] == 5 + 20 + 0 or gw["dropped"] in (26, 27)  # 5 ms and 20 ms windows at 1 kHz
    assert gw["corrupted"] in (5, 6)
    for ecu in ("ecu1", "ecu2"):
        e2e = nodes[ecu]["e2e"]["SUP_MotorCmd"]
        assert e2e["WRONGCRC"] == gw["corrupted"]  # every corrupted frame was caught by the CRC
        assert e2e["TIMEOUT"] == 1  # only the 20 ms gap exceeds the 10-tick command timeout
        # the 4-bit alive counter (0..14) sees the 5-frame gap whole and the 20-frame gap modulo 15
        assert e2e["LOST_FRAMES"] >= 5 + 20 % 15
    tr = frame_loss.trace()
    # during the 20 ms gap: held for 10 ticks, then all gates off (no current), then recovery
    k0 = 500
    assert np.all(np.abs(tr["m1_iq"][k0 + 15 : k0 + 20]) < 1.0)
    assert abs(tr["m1_iq"][k0 + 120 : k0 + 200].mean() - 13.3) < 2.0
    # corrupted frames never reached a control law: the references stay sane around 0.7 s
    assert np.all(np.abs(tr["m1_iq_ref"][695:720]) < 40.0)


def test_flood_of_bad_frames_changes_nothing(sbw_bench):
    """10,000 frames/s of unknown IDs, wrong lengths and random payloads from the plant's handshake until
    the plant says it stops: lockstep completes, the recorder logs every flood frame (single-rate: the
    flood is on the CAN side; the io frames' own faults are tests/bench/test_two_rates.py's)."""
    import can

    bench = sbw_bench(REPO / "scenarios/demo.toml", set=["duration_s=2.0", SINGLE_RATE_SETTING])
    flooder = bench.open_bus()
    tick_id = bench.protocol.frame_id("PLANT_Tick")
    tick_codec = bench.protocol.codec("PLANT_Tick")
    rng = np.random.default_rng(7)
    known = sorted(bench.protocol.spec(n).frame_id for n in bench.protocol.names)
    stop = threading.Event()
    sent = [0]

    def flood():
        import time

        t_end = time.monotonic() + 300.0
        first = flooder.recv(60)  # the plant's first PLANT_Tick: the recorder (opened first) listens by now
        while first is not None and first.arbitration_id != tick_id:
            first = flooder.recv(60)
        period = 1e-4
        next_t = time.monotonic()
        while time.monotonic() < t_end and not stop.is_set():
            seen = flooder.recv(0)
            while seen is not None:  # the plant's stopping tick ends the flood (the recorder still runs)
                if (
                    seen.arbitration_id == tick_id
                    and len(seen.data) == tick_codec.length
                    and tick_codec.decode(bytes(seen.data))["BenchState"] == 2
                ):
                    return
                seen = flooder.recv(0)
            kind = sent[0] % 3
            if kind == 0:
                frame_id = int(rng.integers(0x200, 0x700))  # unknown IDs
            else:
                frame_id = int(rng.choice(known))
            length = int(rng.choice([0, 1, 3, 7, 8]))  # wrong lengths for every known message
            data = bytes(rng.integers(0, 256, size=length, dtype=np.uint8))
            flooder.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            sent[0] += 1
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    th = threading.Thread(target=flood)
    th.start()
    bench.start()
    result = bench.wait(timeout_s=600)
    stop.set()
    th.join()
    # more flood frames than the run has ticks (2000): at least one bad frame per tick on average; the flood's
    # count is wall-rate bound (10,000/s), so a faster lockstep sends fewer (about 4,400-4,900 at ~2,000 ticks/s)
    assert sent[0] > 2000
    plant = result.node("plant")
    assert plant["trace_rows"] == 2000
    total_bad = sum(
        result.node(n)["unknown_id"] + result.node(n)["bad_length"]
        for n in ("ecu1", "ecu2", "supervisor", "plant")
    )
    assert total_bad > 0
    for name in ("ecu1", "ecu2", "supervisor", "plant", "injector"):
        assert result.node(name)["handler_errors"] == 0, name
    assert result.node("recorder")["frames_received"] >= sent[0]
    # the unknown IDs never reached a node (bus filters) but the recorder logged and counted them
    assert result.node("recorder")["foreign_frames"] >= (sent[0] - 2) // 3
    assert sum(result.node(n)["unknown_id"] for n in ("ecu1", "ecu2", "supervisor", "plant")) == 0


def test_a_handler_exception_is_reported_not_silent(sbw_bench):
    from emulator.nodes.factory import build_logic

    class BuggyEcu:
        """ECU2 whose control law raises on tick 100."""

        def __init__(self, logic):
            self.__dict__["_logic"] = logic

        def __getattr__(self, name):
            return getattr(self._logic, name)

        def __setattr__(self, name, value):
            setattr(self._logic, name, value)

        def step(self, k, realtime=False):
            if k == 100:
                raise ZeroDivisionError("bug in the user's control law")
            return self._logic.step(k, realtime)

    def buggy(scenario, proto, control):
        return BuggyEcu(build_logic("ecu2", scenario, proto, control=control))

    # single-rate: the wrapper raises in `step`, the ECU's tick on the single-rate bench
    demo = REPO / "scenarios/demo.toml"
    result = sbw_bench(demo, set=["duration_s=0.2", SINGLE_RATE_SETTING], logic={"ecu2": buggy}).run()
    ecu2 = result.node("ecu2")
    assert ecu2["handler_errors"] == 1
    assert "ZeroDivisionError" in ecu2["first_error"]
    assert ecu2["exit_status"] == 1
    assert result.node("plant")["trace_rows"] == 200  # the bench went on
    assert result.metrics["complete"] is False  # but the run is not one to trust: its outcome says why
    assert result.metrics["reason"] == (
        "node ecu2 had 1 handler error (first: ZeroDivisionError: bug in the user's control law)"
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "no/such/file.toml"], "scenario file not found"),
        (["run", "scenarios/demo.toml", "--bus", "socketcan:vcan99"], "no network interface 'vcan99'"),
        (["run", "scenarios/demo.toml", "--bus", "nonsense:x"], "unknown interface 'nonsense'"),
        (["run", "scenarios/demo.toml", "--set", "controller=pid2"], "controller = 'pid2' is not allowed"),
        (["run", "scenarios/demo.toml", "--set", "motor1.Rx=1"], "unknown key 'Rx'"),
        (["run", "scenarios/demo.toml", "--set", "tick_s=1"], "tick_s = 1 is outside"),
        (
            [
                "offline",
                "scenarios/demo.toml",
                "--set",
                "faults=[{t=0.1,kind='gate_open',motor=3,switch='S1'}]",
            ],
            "motor = 3 is not allowed",
        ),
        (["node", "ecu3", "--scenario", "scenarios/demo.toml"], "invalid choice"),
        (["report", "/nonexistent"], "is not a run directory"),
    ],
)
def test_bad_input_gives_one_line_and_exit_2(args, message, tmp_path):
    from tests.bench.conftest import sbw

    proc = sbw(*args, "--out", str(tmp_path / "o")) if args[0] in ("run", "offline") else sbw(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 or lines[0].startswith("usage:"), proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_scenario_file_contents(tmp_path):
    from tests.bench.conftest import sbw

    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration_s = 1\nwhatever = 3\n')
    proc = sbw("run", str(bad), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "unknown key 'whatever'" in proc.stderr
    bad.write_text("name = [\n")
    proc = sbw("run", str(bad), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "not valid TOML" in proc.stderr


def test_lockstep_with_frame_faults_equals_offline(frame_loss, runs_dir):
    """Dropped and corrupted frames on the wire keep lockstep deterministic: a sender that went silent is
    waited for again only from a tick fixed by its frames' own tags (NodeLogic.take)."""
    offline = run_cli(runs_dir / "frame_loss_offline", "offline", "scenarios/faults/frame_loss.toml")
    assert offline.returncode == 0, offline.stderr
    assert (frame_loss.dir / "trace.csv").read_bytes() == (offline.dir / "trace.csv").read_bytes()
