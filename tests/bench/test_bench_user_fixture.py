"""The `sbw_bench` fixture as a user would use it (README shows this file)."""

from controllers.steering import Mode


def test_supervisor_hands_over_within_20_ms_of_the_gate_fault(sbw_bench):
    run = sbw_bench("scenarios/demo.toml", set=["duration_s=0.6"]).run()
    fault_tick = run.node("plant")["gate_faults_applied"][0]["tick"]
    modes = [mode for _, mode in run.signal("SUP_MotorCmd", "Mode")]
    first_single = modes.index(Mode.SINGLE_ECU2)
    assert first_single - fault_tick <= 20  # one SUP_MotorCmd per 1 ms tick
    assert run.trace["m1_irms"][-1] < 0.5  # the faulty motor carries nothing at the end


def test_my_own_supervisor_logic_runs_in_the_bench(sbw_bench):
    from emulator.nodes.factory import build_supervisor

    class AuditingSupervisor:
        """The user's logic under test: the bench's supervisor plus a check on every command it sends."""

        def __init__(self, scenario, proto, control):
            self.inner = build_supervisor(scenario, proto)

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def step(self, k, realtime=False):
            frames = self.inner.step(k, realtime)
            cmd = self.inner.proto.codec("SUP_MotorCmd").decode(frames[0].data)
            assert cmd["Mode"] == Mode.DUAL
            return frames

    run = sbw_bench(
        "scenarios/demo.toml", set=["duration_s=0.3", "faults=[]"], logic={"supervisor": AuditingSupervisor}
    ).run()
    assert run.node("supervisor")["handler_errors"] == 0
    assert abs(run.trace["m1_theta_m"][-1] - run.trace["motor_angle_ref"][-1]) < 0.1
