"""Each current law on the reference plant (R = 0.958 ohm, L = 3.95e-4 H, ZOH, one-sample delay)."""

import math

import pytest

from controllers.current_loops import MotorNominal, make_current_loop
from controllers.current_loops.reference_plant import simulate_axis
from controllers.current_loops.stsmc import st_gain_bounds
from controllers.design_targets import current_loop_bandwidth_rad_s

MOTOR = MotorNominal()
PLANT = MOTOR.axis("q")
V_LIMIT = 48.0 / math.sqrt(3.0)
LAWS = [
    ("pi", "explicit"),
    ("hinf", "explicit"),
    ("stsmc", "explicit"),
    ("stsmc", "implicit"),
    ("sade-stsmc", "explicit"),
    ("sade-stsmc", "implicit"),
]


def law(kind, disc, ts):
    return make_current_loop(kind, "q", MOTOR, ts, stsmc_discretisation=disc)


def sine_gain(loop, ts, w, amplitude=1.0, bias=5.0, periods=12):
    """Measured |T(jw)| from a sinusoidal reference (fundamental of the last half of the run)."""
    loop.reset()
    n = int(periods * 2 * math.pi / w / ts)
    run = simulate_axis(loop, PLANT, ts, n, lambda t: bias + amplitude * math.sin(w * t), v_limit_v=V_LIMIT)
    k0 = n // 2
    c = s = 0.0
    for t, i in zip(run.t_s[k0:], run.i_a[k0:]):
        c += (i - bias) * math.cos(w * t)
        s += (i - bias) * math.sin(w * t)
    return 2.0 * math.hypot(c, s) / (n - k0) / amplitude


def measured_bandwidth(loop, ts):
    """-3 dB frequency (rad/s) by bisection on log w of the measured sine gain (amplitude 1 A)."""
    wb = current_loop_bandwidth_rad_s(ts)
    lo, hi = 0.1 * wb, min(8.0 * wb, 0.9 * math.pi / ts)
    for _ in range(14):
        mid = math.sqrt(lo * hi)
        if sine_gain(loop, ts, mid) >= 1.0 / math.sqrt(2.0):
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


@pytest.mark.parametrize("ts", [1e-4, 1e-3])
@pytest.mark.parametrize("kind", ["pi", "hinf"])
def test_linear_laws_meet_the_common_bandwidth(kind, ts):
    """Fairness: PI and H-inf measured -3 dB bandwidth within +-10 % of the one target."""
    bw = measured_bandwidth(law(kind, "explicit", ts), ts)
    assert bw == pytest.approx(current_loop_bandwidth_rad_s(ts), rel=0.10)


@pytest.mark.parametrize("ts", [1e-4, 1e-3])
@pytest.mark.parametrize("disc", ["explicit", "implicit"])
def test_stsmc_is_at_least_as_fast_as_the_target(disc, ts):
    """alpha = target; the super-twisting term only adds gain at small errors: bandwidth >= 0.9 target."""
    bw = measured_bandwidth(law("stsmc", disc, ts), ts)
    assert bw >= 0.9 * current_loop_bandwidth_rad_s(ts)


def step_run(kind, disc, ts, dist=lambda t: 0.0, ref=10.0, duration_ticks=None, v_limit=V_LIMIT):
    n = duration_ticks or int(60.0 / (current_loop_bandwidth_rad_s(ts) * ts))
    return simulate_axis(
        law(kind, disc, ts), PLANT, ts, n, lambda t: ref if t >= ts else 0.0, dist, v_limit_v=v_limit
    )


# measured steady-state peak-to-peak ripple allowed per law at ts = 1 ms (A): the explicit STSMC
# chatters (the finding the implicit form fixes); the others must be flat.
RIPPLE_1MS = {
    "pi": 1e-6,
    "hinf": 1e-6,
    ("stsmc", "implicit"): 1e-3,
    ("sade-stsmc", "implicit"): 1e-3,
    ("stsmc", "explicit"): 7.0,
    ("sade-stsmc", "explicit"): 7.0,
}  # measured 6.2 and 5.5 A
# overshoot of a 10 A step allowed (measured at 1 ms: implicit STSMC 13-19 % from its surface integral, explicit 96 % while it chatters; PI/H-inf 0)
OVERSHOOT = {"pi": 1.01, "hinf": 1.05, "stsmc": 2.0, "sade-stsmc": 2.0}  # explicit at 1 ms: 1.96


@pytest.mark.parametrize("ts", [1e-4, 1e-3])
@pytest.mark.parametrize("kind,disc", LAWS)
def test_step_zero_steady_state_error_and_bounded_effort(kind, disc, ts):
    run = step_run(kind, disc, ts)
    tail = run.i_a[-len(run.i_a) // 5 :]
    assert sum(tail) / len(tail) == pytest.approx(10.0, abs=0.05)
    assert max(abs(v) for v in run.v_v) <= V_LIMIT + 1e-9
    ripple = max(tail) - min(tail)
    allowed = RIPPLE_1MS.get(kind, RIPPLE_1MS.get((kind, disc)))
    if ts == 1e-3:
        assert ripple <= allowed
    else:
        assert ripple <= max(allowed / 20.0, 1e-6)
    assert max(run.i_a) <= 10.0 * OVERSHOOT[kind]


@pytest.mark.parametrize("kind,disc", LAWS)
def test_recovery_from_saturation(kind, disc):
    """30 A needs 28.7 V > 27.7 V: saturate for 20 ms, then ask for 5 A. Without anti-windup the
    integrators would hold the output at the limit for many ticks; here the current must be back within
    5 % of 5 A after 10 target time constants (PI, H-inf) or 20 (STSMC: its surface integral keeps
    integrating through the reaching phase after the drop, measured undershoot to 0.7 A / -2.6 A for
    the floor / SADE gains) and stay above -4 A."""
    ts = 1e-4
    wb = current_loop_bandwidth_rad_s(ts)
    n_sat = int(0.02 / ts)
    n = n_sat + int(20.0 / (wb * ts))
    run = simulate_axis(
        law(kind, disc, ts), PLANT, ts, n, lambda t: 30.0 if t < 0.02 else 5.0, v_limit_v=V_LIMIT
    )
    assert max(abs(v) for v in run.v_v[:n_sat]) == pytest.approx(V_LIMIT)  # it did saturate
    after = run.i_a[n_sat:]
    k_settle = int((20.0 if "stsmc" in kind else 10.0) / (wb * ts))
    assert all(abs(i - 5.0) <= 0.25 for i in after[k_settle:])
    assert min(after) >= (0.0 if "stsmc" not in kind else -4.0)


def test_implicit_stsmc_converges_in_finite_time_against_a_bounded_disturbance():
    """Disturbance 2 V sin(150 t) (exactly the stated bound). After the step, the implicit STSMC holds
    |e| below 0.06 A from a finite time on (measured 0.045 A, a few D ts^2 = 7.6e-3 A: the prediction
    over the delay ignores the disturbance), while the PI, at the same bandwidth, leaves more than three
    times that (measured 0.16 A)."""
    ts = 1e-4

    def dist(t):
        return 2.0 * math.sin(150.0 * t)

    n = int(0.1 / ts)
    errs = {}
    for kind, disc in (("stsmc", "implicit"), ("pi", "explicit")):
        run = step_run(kind, disc, ts, dist=dist, duration_ticks=n)
        errs[kind] = [abs(r - i) for r, i in zip(run.i_ref_a, run.i_a)]
    e = errs["stsmc"]
    k_conv = next(k for k in range(n) if max(e[k:]) < 0.06)
    assert k_conv * ts < 0.01  # reached within 10 ms of the step
    assert max(errs["pi"][n // 2 :]) > 3.0 * max(e[n // 2 :])


def test_explicit_chatters_and_implicit_does_not_at_1ms():
    """Limit cycle with no disturbance at ts = 1 ms (theta floor gains): the implicit form is flat
    (< 1e-3 A peak-to-peak), the explicit one is not (measured about 3.3 A)."""
    ts = 1e-3
    pp = {}
    for disc in ("explicit", "implicit"):
        run = step_run("stsmc", disc, ts, duration_ticks=200)
        tail = run.i_a[100:]
        pp[disc] = max(tail) - min(tail)
    assert pp["implicit"] < 1e-3
    assert pp["explicit"] > 0.5


def test_gain_bounds_follow_the_disturbance_bound():
    b = st_gain_bounds(PLANT.l_h)
    d = 2.0 * 150.0 / PLANT.l_h
    assert b.beta_min == pytest.approx(2 * d)
    assert b.gamma_min**2 >= 4 * d * (b.beta_min + d) / (b.beta_min - d) - 1e-6
    assert b.gamma_max > b.gamma_min and b.beta_max > b.beta_min


def test_sade_stsmc_reads_tuned_gains():
    from controllers.current_loops.sade_gains import load_sade_gains

    g = load_sade_gains(1e-3, "implicit")
    loop = law("sade-stsmc", "implicit", 1e-3)
    assert loop.config.gamma == g["gamma"] and loop.config.beta == g["beta"]
    b = st_gain_bounds(PLANT.l_h)
    assert b.gamma_min <= g["gamma"] <= b.gamma_max and b.beta_min <= g["beta"] <= b.beta_max


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown current-loop kind"):
        make_current_loop("lqr", "q", MOTOR, 1e-3)


@pytest.mark.parametrize(
    "kind, disc",
    [("pi", "explicit"), ("hinf", "explicit"), ("stsmc", "implicit"), ("sade-stsmc", "implicit")],
)
def test_leaves_the_limit_after_a_back_emf_ramp_filled_it(kind, disc):
    """As in the bench's 720 deg slew: the back-EMF feedforward ramps 0 -> 25 V over 10 ms while 20 A are
    asked (the loop saturates once the feedforward passes ~8 V, with its integral part already built up),
    then the reference drops to -10 A. Found in the bench: an H-inf anti-windup that froze the state
    whenever the limit bit, whatever the error's sign, stayed locked at the limit for the rest of the run."""
    ts = 1e-3
    wb = current_loop_bandwidth_rad_s(ts)
    loop = law(kind, disc, ts)
    d = PLANT.discrete(ts)
    i, v_fb_prev, currents, volts = 0.0, 0.0, [], []
    n_drop, n = 40, 40 + int(20.0 / (wb * ts))
    for k in range(n):
        v_ff = min(25.0, 2.5 * k)
        ref = 20.0 if k < n_drop else -10.0
        v = loop.step(ref, i, v_ff, V_LIMIT)
        currents.append(i)
        volts.append(v)
        i = d.a * i + d.b_a_per_v * v_fb_prev  # the plant sees what is left after the back-EMF
        v_fb_prev = v - v_ff
    assert max(volts[:n_drop]) == pytest.approx(V_LIMIT)  # it did saturate
    assert all(abs(c + 10.0) <= 0.5 for c in currents[n_drop + int(10.0 / (wb * ts)) :])
