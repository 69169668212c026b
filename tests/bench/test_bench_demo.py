"""The showcase scenario through the real bench (threads on python-can's virtual bus, lockstep)."""

from __future__ import annotations

import math

import numpy as np

from controllers.load_transfer import log_fraction

FAULT_T = 0.4
TICK = 1e-3


def _k(t: float) -> int:
    return int(round(t / TICK))


def test_run_succeeds_and_writes_the_run_directory(demo_lockstep):
    assert demo_lockstep.returncode == 0, demo_lockstep.stderr
    for name in ("can.log", "trace.csv", "metrics.json", "nodes.json", "scenario.toml", "report.md"):
        assert (demo_lockstep.dir / name).is_file(), name


def test_motor_angle_reaches_720_deg(demo_lockstep):
    tr = demo_lockstep.trace()
    theta = np.degrees(0.5 * (tr["m1_theta_m"] + tr["m2_theta_m"]))
    # stated: within 3 deg of 720 deg from 0.3 s until the fault (load steps included)
    window = slice(_k(0.3), _k(FAULT_T))
    assert np.max(np.abs(theta[window] - 720.0)) < 3.0
    # and back within 5 deg (single motor, gear twist) by the end
    assert abs(theta[-1] - 720.0) < 5.0
    assert np.allclose(np.degrees(tr["motor_angle_ref"][5:]), 720.0)


def test_dual_mode_shares_the_load(demo_lockstep):
    tr = demo_lockstep.trace()
    window = slice(_k(0.3), _k(FAULT_T))
    assert np.all(tr["mode"][window] == 0)
    kt = 1.5 * 4 * 0.125
    iq1, iq2 = tr["m1_iq"][window].mean(), tr["m2_iq"][window].mean()
    # each motor carries its own 10 N m: iq = 10 / Kt = 13.3 A, shared equally
    assert abs(iq1 - iq2) < 0.5
    assert abs(iq1 - 10.0 / kt) < 1.5


def test_gate_fault_is_detected_and_handed_over(demo_lockstep):
    nodes = demo_lockstep.nodes()
    tr = demo_lockstep.trace()
    assert nodes["plant"]["gate_faults_applied"] == [{"tick": _k(FAULT_T), "motor": 1, "open_mask": 4}]
    ecu1 = nodes["ecu1"]
    assert ecu1["fault_code"] == 3  # open S3, the switch that was opened
    detection_ticks = ecu1["fault_tick"] - _k(FAULT_T)
    assert 0 < detection_ticks <= 20
    assert nodes["ecu2"]["fault_code"] == 0  # no false alarm on the healthy drive
    sup = nodes["supervisor"]
    assert sup["faulty_motor"] == 1
    assert sup["mode_changes"] == [{"tick": sup["fault_tick"], "mode": 2}]
    assert tr["m1_ecu_fault"][-1] == 1 and tr["m2_ecu_fault"][-1] == 0


def test_handover_follows_the_log_curve(demo_lockstep):
    """The faulty motor's share of the total demand follows eq. 10 over 11 steps in 0.05 s."""
    from emulator.nodes.canlog import read_log
    from emulator.protocol import Protocol

    proto = Protocol.load()
    nodes = demo_lockstep.nodes()
    k0 = nodes["supervisor"]["fault_tick"]
    shares = {}
    for frame in read_log(demo_lockstep.dir / "can.log"):
        if frame.frame_id != proto.frame_id("SUP_MotorCmd"):
            continue
        cmd = proto.codec("SUP_MotorCmd").decode(frame.data)
        total = cmd["IqDemand1"] + cmd["IqDemand2"]
        if cmd["Mode"] == 2 and abs(total) > 5.0:
            shares.setdefault(int(cmd["LoadTransferStep"]), []).append(cmd["IqDemand1"] / total)
    assert sorted(shares) == list(range(12))
    for step, values in shares.items():
        expected = 0.5 * (1.0 - log_fraction(step, 11))
        assert max(abs(v - expected) for v in values) < 0.01, step  # 0.01 A quantisation of the demand
    tr = demo_lockstep.trace()
    after = slice(k0 + 60, None)
    assert np.all(tr["m1_iq_ref"][after] == 0.0)
    assert np.all(tr["m1_irms"][after][20:] < 0.5)  # the faulty motor carries nothing
    kt = 1.5 * 4 * 0.125
    assert abs(tr["m2_iq"][after].mean() - 20.0 / kt) < 2.0  # the healthy one carries both 10 N m


def test_every_frame_decodes_and_every_protected_frame_passes_p01(demo_lockstep):
    import subprocess
    import sys

    import e2e.p01

    from emulator.nodes.canlog import read_log
    from emulator.protocol import Protocol

    proto = Protocol.load()
    lines = (demo_lockstep.dir / "can.log").read_text().splitlines()
    frames = list(read_log(demo_lockstep.dir / "can.log"))
    assert len(frames) == len(lines) > 10 * 1000
    protected = 0
    for frame in frames:
        name, _ = proto.decode(frame.frame_id, frame.data, strict=True)
        data_id = proto.data_id(name)
        if data_id is not None:
            protected += 1
            assert e2e.p01.e2e_p01_check(
                bytearray(frame.data), data_id, data_id_mode=e2e.p01.E2E_P01_DATAID_BOTH
            ), frame
    assert protected > 5 * 1000
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "dbc/sbw.dbc"],
        input="\n".join(lines[:3000]) + "\n",
        capture_output=True,
        text=True,
        cwd=proto_repo(),
    )
    assert out.returncode == 0
    assert "Unknown frame" not in out.stdout


def proto_repo():
    from pathlib import Path

    return Path(__file__).resolve().parents[2]


def test_lockstep_is_deterministic(demo_lockstep, demo_lockstep_again):
    a, b = demo_lockstep, demo_lockstep_again
    assert b.returncode == 0, b.stderr
    assert (a.dir / "trace.csv").read_bytes() == (b.dir / "trace.csv").read_bytes()

    def payloads(run):
        per_id = {}
        for line in (run.dir / "can.log").read_text().splitlines():
            _, _, frame = line.split(" ", 2)
            ident, _, data = frame.partition("#")
            per_id.setdefault(ident, []).append(data)
        return per_id

    pa, pb = payloads(a), payloads(b)
    assert pa.keys() == pb.keys()
    # the handshake's frames repeat until every node has answered, so how often depends on start-up
    # timing: the hellos, PLANT_Tick (0A0, its handshake pings) and the injector's arms FI_GateFault /
    # FI_FaultNotice (100 / 110, sent with every ping); their distinct payloads must still agree
    handshake = ("0A0", "100", "110", "701", "702", "703", "705")
    for ident in pa:
        if ident in handshake:
            assert set(pa[ident]) == set(pb[ident]), ident
        else:
            assert pa[ident] == pb[ident], ident


def test_offline_equals_lockstep(demo_lockstep, demo_offline):
    from emulator.metrics import read_trace

    assert demo_offline.returncode == 0, demo_offline.stderr
    lock, off = read_trace(demo_lockstep.dir / "trace.csv"), read_trace(demo_offline.dir / "trace.csv")
    assert lock.keys() == off.keys()
    for name in lock:
        scale = max(1.0, float(np.max(np.abs(lock[name]))))
        assert np.max(np.abs(lock[name] - off[name])) <= 1e-9 * scale, name


def test_metrics_match_an_independent_recomputation(demo_lockstep):
    tr = demo_lockstep.trace()
    m = demo_lockstep.metrics()
    n = 20
    p = {mot: (tr[f"m{mot}_ia"] ** 2 + tr[f"m{mot}_ib"] ** 2 + tr[f"m{mot}_ic"] ** 2) / 3 for mot in (1, 2)}
    irms = {
        mot: np.array([math.sqrt(np.mean(p[mot][max(0, k - n + 1) : k + 1])) for k in range(len(p[mot]))])
        for mot in (1, 2)
    }
    for mot in (1, 2):
        assert np.allclose(irms[mot], tr[f"m{mot}_irms"], atol=1e-9)
    d = irms[1] - irms[2]
    fault = [e for e in m["events"] if e["kind"] == "fault"][0]
    k0 = _k(fault["t0"])
    window = d[k0 : k0 + 201]
    assert math.isclose(fault["peak_mismatch"], window[np.argmax(np.abs(window))], abs_tol=1e-9)
    assert math.isclose(fault["normal"]["peak_irms"], irms[2][k0:].max(), abs_tol=1e-9)
    steady = d[len(d) - 50 :]
    assert math.isclose(fault["steady_mismatch"], math.sqrt(np.mean(steady**2)), abs_tol=1e-9)
