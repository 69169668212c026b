"""The ECU's compiled io sample (controllers.io_kernel) against the same source run as plain Python.

The bench's bytes depend on both giving the same floats: the SocketCAN VM runs the pure-Python kernels
(no numba there), the host the compiled ones, and lockstep must equal offline.
"""

import math

import numpy as np
import pytest

from controllers import io_kernel
from controllers._jit import is_compiled, reference_io_kernel
from controllers.current_loops.plant_model import MotorNominal
from controllers.diagnosis import DetectorConfig, FaultCode, OpenSwitchDetector
from controllers.foc import FocConfig, FocCurrentControl
from tests.controllers.test_diagnosis import NOMINAL, VDC, Harness

LAWS = [
    ("pi", "explicit"),
    ("hinf", "explicit"),
    ("stsmc", "explicit"),
    ("stsmc", "implicit"),
    ("sade-stsmc", "implicit"),
]


def test_the_io_kernels_are_compiled_when_numba_is_installed():
    pytest.importorskip("numba")
    assert is_compiled(io_kernel)
    reference = reference_io_kernel()
    assert not is_compiled(reference)
    foc = FocCurrentControl(FocConfig("pi", MotorNominal(), 5e-5, vdc_v=48.0), kernels=reference)
    assert isinstance(foc.state, list) and isinstance(foc.state[0], float)


@pytest.mark.parametrize("kind,disc", LAWS)
def test_compiled_foc_equals_plain_python_bit_for_bit(kind, disc):
    """Every output of 4000 samples with the voltage limit biting and letting go (large steps)."""
    cfg = FocConfig(kind, MotorNominal(), 5e-5, vdc_v=48.0, stsmc_discretisation=disc)
    compiled = FocCurrentControl(cfg)
    plain = FocCurrentControl(cfg, kernels=reference_io_kernel())
    rng = np.random.default_rng(7)
    for n in range(4000):
        ia, ib = rng.normal(0.0, 20.0, 2)
        args = (
            float(ia),
            float(ib),
            float(-ia - ib),
            0.01 * n,
            float(rng.normal(0, 300)),
            40.0 * math.sin(n / 300),
        )
        assert compiled.step(*args) == plain.step(*args)
        if n == 2000:
            compiled.reset()
            plain.reset()


def test_a_square_root_is_computed_as_python_computes_it():
    """`abs(s) ** 0.5` of the STSMC: with a constant exponent LLVM makes a sqrt that differs from the C
    library's pow (what Python uses) in the last bit for this s."""
    s = 11.509612478497493
    assert s**0.5 != math.sqrt(s)  # the case exists on this C library
    cfg = FocConfig("stsmc", MotorNominal(), 5e-5, vdc_v=48.0)
    foc = FocCurrentControl(cfg)
    block = np.array(foc.q_loop.kernel_block())
    block[io_kernel.ST_A] = 0.0  # i_hat = 0: e = i_ref, s = i_ref at the first sample
    state = np.zeros(io_kernel.LAW_STATE_LEN)
    plain_state = [0.0] * io_kernel.LAW_STATE_LEN
    v = io_kernel.law_step(block, 0, state, 0, 0.5, s, 0.0, 0.0, 1e9)
    v_plain = reference_io_kernel().law_step(
        list(map(float, block)), 0, plain_state, 0, 0.5, s, 0.0, 0.0, 1e9
    )
    assert v == v_plain


def _detector_pair(ts_s, config):
    return OpenSwitchDetector(NOMINAL, ts_s, config), OpenSwitchDetector(
        NOMINAL, ts_s, config, reference_io_kernel()
    )


@pytest.mark.parametrize(
    "law,omega_e,open_switches,handover_s",
    [("pi", 0.0, (2,), 5e-3), ("stsmc", 300.0, (0,), None), ("pi", -200.0, (4, 5), None)],
)
def test_compiled_detector_equals_plain_python_bit_for_bit(law, omega_e, open_switches, handover_s):
    """The closed-loop harness of test_diagnosis (a floating phase, the average method while turning, the
    leg test after a handover): both kernels see the same samples, every state float stays equal."""
    ts = 5e-5
    config = DetectorConfig(test_current_a=5.0 if handover_s else 0.0)
    h = Harness(ts, law=law, omega_e=omega_e, open_switches=open_switches, fault_s=0.01, config=config)
    compiled, plain = _detector_pair(ts, config)
    h.detector = compiled
    steps = 0
    original_step = compiled.step

    def both(*args):
        nonlocal steps
        steps += 1
        code = original_step(*args)
        assert plain.step(*args) == code
        assert [float(x) for x in compiled.state] == plain.state
        assert [float(x) for x in compiled.window] == plain.window
        return code

    compiled.step = both  # type: ignore[method-assign]
    original_start = compiled.start_leg_test

    def start_both():
        started = original_start()
        assert plain.start_leg_test() == started
        return started

    compiled.start_leg_test = start_both  # type: ignore[method-assign]
    h.run(0.06, handover_s=handover_s)
    assert steps == 1200
    assert compiled.code != FaultCode.NONE and compiled.code == plain.code
    assert compiled.latched_tick == plain.latched_tick and compiled.detected_by == plain.detected_by


def test_the_ecu_io_sample_is_foc_then_detector():
    """ecu_io_sample = the FOC's step (gates on) or reset (gates off), then the detector on its duties."""
    ts = 5e-5
    cfg = FocConfig("pi", NOMINAL, ts, vdc_v=VDC)
    foc, foc_alone = FocCurrentControl(cfg), FocCurrentControl(cfg)
    detector, detector_alone = _detector_pair(ts, DetectorConfig())
    sample = foc.io_sample_function(detector)
    rng = np.random.default_rng(3)
    for n in range(600):
        ia, ib = (float(x) for x in rng.normal(0.0, 5.0, 2))
        gates_on = n % 200 < 150
        fresh = n % 37 != 0
        args = (ia, ib, -ia - ib, 0.02 * n, 100.0)
        da, db, dc, code = sample(*args, 10.0, VDC, gates_on, fresh)
        if gates_on:
            out = foc_alone.step(*args, 10.0)
            duties = (out.duty_a, out.duty_b, out.duty_c)
        else:
            foc_alone.reset()
            duties = (0.5, 0.5, 0.5)
        assert (da, db, dc) == duties
        assert code == detector_alone.step(*args, VDC, duties, gates_on, fresh)
    assert [float(x) for x in detector.state] == [float(x) for x in detector_alone.state]
    assert sample(math.nan, 0.0, 0.0, 0.0, 0.0, 1.0, VDC, True, True)[3] == -1  # not finite: refused


def test_without_a_detector_the_io_sample_reports_no_code():
    foc = FocCurrentControl(FocConfig("hinf", NOMINAL, 5e-5, vdc_v=VDC))
    sample = foc.io_sample_function(None)
    for n in range(50):
        assert sample(10.0, -5.0, -5.0, 0.1 * n, 50.0, 30.0, VDC, True, True)[3] == 0


def test_compiled_detector_equals_plain_python_on_random_samples():
    """Random currents, angles, speeds, duties and DC links (the complex prediction: exp, multiply,
    divide, abs on arbitrary values), held samples and gate-offs: every state float stays equal."""
    ts = 5e-5
    compiled, plain = _detector_pair(ts, DetectorConfig(test_current_a=4.0))
    rng = np.random.default_rng(11)
    for n in range(20000):
        ia, ib = (float(x) for x in rng.normal(0.0, 30.0, 2))
        theta, omega = float(rng.uniform(-10.0, 10.0)), float(rng.normal(0.0, 800.0))
        duties = tuple(float(x) for x in rng.uniform(0.0, 1.0, 3))
        vdc = float(rng.uniform(10.0, 60.0))
        gates_on, fresh = n % 500 < 480, n % 97 != 0
        args = (ia, ib, -ia - ib, theta, omega, vdc, duties, gates_on, fresh)
        assert compiled.step(*args) == plain.step(*args)
        assert [float(x) for x in compiled.state] == plain.state
        if n == 10000:
            assert compiled.start_leg_test() == plain.start_leg_test()
    assert compiled.predicted == plain.predicted and compiled.residual == plain.residual
