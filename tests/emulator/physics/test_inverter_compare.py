"""Averaged leg model against the switch-level reference (same duty sequence, imposed speed).

Tolerances: iq RMS difference <= 1 % of the rated current (issue 3); with S1 open the averaged phase-a
current never exceeds max(0, reference maximum) + 0.01 A, and its half-wave signature (DC, fundamental,
2nd harmonic) matches the reference within 5 % of the reference fundamental (the averaged model ignores
the ripple around the zero crossings; measured worst case 2.5 %).
"""

import numpy as np
import pytest

from tests.emulator.physics.physics_harness import constant_speed_params, harmonics, run_open_loop

RATED = constant_speed_params().motor1.rated_current_a
CASES = [(speed, iq, mask) for speed in (20.0, 80.0) for iq in (20.0, -20.0) for mask in (0, 1)]


@pytest.mark.parametrize(
    "speed,iq,mask",
    CASES,
    ids=[
        f"{'low' if s < 50 else 'high'}-{'motoring' if i > 0 else 'generating'}-"
        f"{'S1open' if m else 'healthy'}"
        for s, i, m in CASES
    ],
)
def test_averaged_matches_switch_level(speed, iq, mask):
    avg = run_open_loop(constant_speed_params("averaged"), speed, iq, 0.2, mask)
    ref = run_open_loop(constant_speed_params("switching"), speed, iq, 0.2, mask)
    iq_rms_error = np.sqrt(np.mean((avg["iq"] - ref["iq"]) ** 2))
    assert iq_rms_error <= 0.01 * RATED
    if mask:
        # the fault really changes the currents (so the comparison is not between two healthy runs)
        assert abs(np.mean(ref["iq"]) - iq) > 0.1 * abs(iq)
        assert avg["ia"].max() <= max(0.0, ref["ia"].max()) + 0.01
        dc_a, h1_a, h2_a = harmonics(avg["ia"], avg["theta_e"])
        dc_r, h1_r, h2_r = harmonics(ref["ia"], ref["theta_e"])
        assert dc_r < -0.25 * h1_r  # half-wave: a large negative DC part
        assert h2_r > 0.25 * h1_r  # and a strong second harmonic
        tol = 0.05 * h1_r
        assert abs(dc_a - dc_r) <= tol and abs(h1_a - h1_r) <= tol and abs(h2_a - h2_r) <= tol
    else:
        assert abs(np.mean(ref["iq"]) - iq) < 0.01 * abs(iq)


def test_s1_open_motoring_phase_a_never_positive():
    """Upper switch of phase a open while motoring: phase a can only sink current (i_a <= 0)."""
    avg = run_open_loop(constant_speed_params("averaged"), 80.0, 20.0, 0.1, open_mask=0b000001)
    assert avg["ia"].max() <= 1e-6
    # and the other phases still carry the full-size currents (ib + ic = -ia)
    assert np.max(np.abs(avg["ib"] + avg["ic"] + avg["ia"])) < 1e-9
    assert avg["ib"].max() > 10.0


def test_s2_open_is_the_mirror_image_of_s1_open():
    """Lower switch open: phase a can only source current; its DC part mirrors the S1 case."""
    s1 = run_open_loop(constant_speed_params("averaged"), 80.0, 20.0, 0.1, open_mask=0b000001)
    s2 = run_open_loop(constant_speed_params("averaged"), 80.0, 20.0, 0.1, open_mask=0b000010)
    assert s2["ia"].min() >= -1e-6
    dc1, h11, _ = harmonics(s1["ia"], s1["theta_e"])
    dc2, h12, _ = harmonics(s2["ia"], s2["theta_e"])
    assert dc2 == pytest.approx(-dc1, rel=0.02)
    assert h12 == pytest.approx(h11, rel=0.02)
