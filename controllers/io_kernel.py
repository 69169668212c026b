"""The ECU's numerics of one current sample as compiled kernels: FOC with its current law, SVPWM and the
open-switch detector, in one call per io sample (:func:`ecu_io_sample`).

The Python objects own the numbers: :class:`controllers.foc.FocCurrentControl` a parameter array
(``FOC_*`` and a law block per axis, ``LAW_*``) and a state array (one ``LAW_STATE_LEN`` block per
axis), :class:`controllers.diagnosis.OpenSwitchDetector` a parameter array (``DP_*``), a state array
(``DS_*``) and the averaging window (a ring of ``WIN_ENTRY`` floats per sample). Integers (counts, codes,
flags) are stored as floats; -1 means "none". The arithmetic is the one the plain-Python classes did
before, operation for operation (same order, same complex arithmetic), so the bench's bytes are the same
compiled or not. One deliberate detail: ``x ** 0.5`` uses an exponent read from the parameters
(``FOC_HALF``): with a constant exponent LLVM turns ``pow`` into ``sqrt``, which differs from the C
library's ``pow`` that Python uses in the last bit (1695 of 2e6 random arguments on this machine).

Measured (scripts/bench_controllers.py, thread CPU on the shared machine): 1.1-1.3 us per io sample
compiled, about 0.8 us of it numba's dispatch of the 14 arguments; 9-13 us as plain Python. More in
docs/design.md, "Two rates: the CAN cycle and the current loop".
"""

from __future__ import annotations

import cmath
import math

from controllers._jit import kernel_decorator

kernel = kernel_decorator(__name__)

# ---------------------------------------------------------------- the FOC's parameter array
FOC_FF_ON = 0  #: 1.0: decoupling/back-EMF feedforward on
FOC_LQ = 1  #: H
FOC_LD = 2  #: H
FOC_PSI = 3  #: Wb
FOC_V_MAX = 4  #: V, the d axis's limit (modulation_limit * vdc / sqrt 3)
FOC_ADVANCE = 5  #: angle advance, samples
FOC_TICK = 6  #: sample period, s
FOC_VDC = 7  #: DC link the duties are computed for, V
FOC_HALF = 8  #: 0.5, the exponent of a square root as Python computes it (see the module docstring)
FOC_D_LAW = 16  #: offset of the d axis's law block
FOC_Q_LAW = 32  #: offset of the q axis's law block
FOC_PARAMS_LEN = 48
LAW_BLOCK_LEN = 16
LAW_STATE_LEN = 8  #: state floats per axis; the q axis's start at LAW_STATE_LEN
FOC_STATE_LEN = 2 * LAW_STATE_LEN

# ---------------------------------------------------------------- a law block (offsets in the block)
LAW_KIND = 0
KIND_PI = 0.0
KIND_STSMC = 1.0
KIND_HINF = 2.0
PI_KP = 1  #: V/A
PI_ZERO = 2
PI_ANTI_WINDUP = 3  #: 1.0 on
ST_A = 1
ST_B = 2  #: A/V
ST_R = 3  #: ohm
ST_L_EFF = 4  #: H
ST_TS = 5  #: s
ST_ALPHA = 6  #: 1/s
ST_GAMMA = 7  #: A^0.5/s
ST_BETA = 8  #: A/s^2
ST_PHI = 9  #: A
ST_IMPLICIT = 10  #: 1.0 implicit
ST_REF_FF = 11  #: 1.0 reference-derivative feedforward
HINF_ORDER = 1
HINF_D = 2
HINF_COEFFS = 3  #: b[0..n-1], then a[0..n-1]
HINF_MAX_ORDER = (LAW_BLOCK_LEN - HINF_COEFFS) // 2

_TWO_THIRDS = 2.0 / 3.0
_SQRT3 = 3.0**0.5
_INV_SQRT3_FOC = 1.0 / _SQRT3


@kernel
def law_step(par, o, st, s, half, i_ref, i_meas, v_ff, v_limit):
    """One sample of the law whose block starts at ``par[o]``, state at ``st[s]``: the axis voltage (V)."""
    kind = par[o + LAW_KIND]
    if kind == KIND_PI:
        e = i_ref - i_meas
        u_fb = st[s] + par[o + PI_KP] * (e - par[o + PI_ZERO] * st[s + 1])
        v = v_ff + u_fb
        v = -v_limit if v < -v_limit else v_limit if v > v_limit else v
        st[s] = v - v_ff if par[o + PI_ANTI_WINDUP] != 0.0 else u_fb
        st[s + 1] = e
        return v
    if kind == KIND_STSMC:
        sigma = st[s]
        nu = st[s + 1]
        ts = par[o + ST_TS]
        alpha = par[o + ST_ALPHA]
        gamma = par[o + ST_GAMMA]
        beta = par[o + ST_BETA]
        i_hat = par[o + ST_A] * i_meas + par[o + ST_B] * st[s + 2]
        e = i_ref - i_hat
        sv = e + alpha * sigma
        if par[o + ST_IMPLICIT] != 0.0:
            thr = ts * ts * beta
            z = sv - ts * nu
            hg = ts * gamma
            excess = abs(z) - thr
            excess = 0.0 if excess < 0.0 else excess  # clip to [0, inf]: inf never exceeded
            r = 0.5 * (-hg + (hg * hg + 4.0 * excess) ** half)
            sgn = z / thr
            sgn = -1.0 if sgn < -1.0 else 1.0 if sgn > 1.0 else sgn
            s_next = sgn * r * r
            w = (sv - s_next) / ts
            nu_next = nu + ts * beta * sgn
        else:
            sat = sv / par[o + ST_PHI]
            sat = -1.0 if sat < -1.0 else 1.0 if sat > 1.0 else sat
            w = gamma * abs(sv) ** half * sat + nu
            nu_next = nu + ts * beta * sat
        rate = alpha * e + w
        if par[o + ST_REF_FF] != 0.0:
            rate = rate + (i_ref - st[s + 3]) / ts
        v_wanted = v_ff + par[o + ST_R] * i_hat + par[o + ST_L_EFF] * rate
        v = -v_limit if v_wanted < -v_limit else v_limit if v_wanted > v_limit else v_wanted
        if v == v_wanted:
            st[s] = sigma + ts * (i_ref - i_meas)
            st[s + 1] = nu_next
        st[s + 2] = v - v_ff
        st[s + 3] = i_ref
        return v
    # H-infinity: DF-II-transposed state space, state frozen while the limit bites and e pushes into it
    n = int(par[o + HINF_ORDER])
    e = i_ref - i_meas
    y_lin = st[s] if n else 0.0
    v_wanted = v_ff + (y_lin + par[o + HINF_D] * e)
    v = -v_limit if v_wanted < -v_limit else v_limit if v_wanted > v_limit else v_wanted
    if v == v_wanted or (v_wanted > v and e < 0.0) or (v_wanted < v and e > 0.0):
        b = o + HINF_COEFFS
        a = b + n
        for i in range(n):
            nxt = st[s + i + 1] if i + 1 < n else 0.0
            st[s + i] = nxt + par[b + i] * e - par[a + i] * y_lin
    return v


@kernel
def foc_step(par, st, ia, ib, ic, theta_e, omega_e, iq_ref, id_ref):
    """FOC of one sample (controllers.foc): (duty_a, duty_b, duty_c, vd, vq, id, iq)."""
    i_alpha = _TWO_THIRDS * (ia - 0.5 * (ib + ic))
    i_beta = _INV_SQRT3_FOC * (ib - ic)
    c = math.cos(theta_e)
    s = math.sin(theta_e)
    i_d = i_alpha * c + i_beta * s
    i_q = -i_alpha * s + i_beta * c
    if par[FOC_FF_ON] != 0.0:
        vd_ff = -omega_e * par[FOC_LQ] * i_q
        vq_ff = omega_e * (par[FOC_LD] * i_d + par[FOC_PSI])
    else:
        vd_ff = 0.0
        vq_ff = 0.0
    v_max = par[FOC_V_MAX]
    half = par[FOC_HALF]
    vd = law_step(par, FOC_D_LAW, st, 0, half, id_ref, i_d, vd_ff, v_max)
    vq_limit = math.sqrt(max(v_max * v_max - vd * vd, 1e-12))
    vq = law_step(par, FOC_Q_LAW, st, LAW_STATE_LEN, half, iq_ref, i_q, vq_ff, vq_limit)
    theta = theta_e + par[FOC_ADVANCE] * omega_e * par[FOC_TICK]
    c = math.cos(theta)
    s = math.sin(theta)
    v_alpha = vd * c - vq * s
    v_beta = vd * s + vq * c
    da, db, dc = svpwm(v_alpha, v_beta, par[FOC_VDC])
    return da, db, dc, vd, vq, i_d, i_q


@kernel
def svpwm(v_alpha_v, v_beta_v, vdc_v):
    """controllers.svpwm.svpwm_duties, compiled: three duties in [0, 1]."""
    va = v_alpha_v
    vb = -0.5 * v_alpha_v + 0.5 * _SQRT3 * v_beta_v
    vc = -0.5 * v_alpha_v - 0.5 * _SQRT3 * v_beta_v
    hi = va if va > vb else vb
    hi = hi if hi > vc else vc
    lo = va if va < vb else vb
    lo = lo if lo < vc else vc
    offset = 0.5 - 0.5 * (hi + lo) / vdc_v
    inv = 1.0 / vdc_v
    da = va * inv + offset
    db = vb * inv + offset
    dc = vc * inv + offset
    return (
        0.0 if da < 0.0 else 1.0 if da > 1.0 else da,
        0.0 if db < 0.0 else 1.0 if db > 1.0 else db,
        0.0 if dc < 0.0 else 1.0 if dc > 1.0 else dc,
    )


@kernel
def foc_reset(st):
    for i in range(len(st)):
        st[i] = 0.0


# ---------------------------------------------------------------- the detector's parameter array
DP_ON = 0  #: 1.0: a detector runs (0: the ECU has none; the other entries unused)
DP_H = 1  #: sample period, s
DP_R = 2  #: ohm
DP_PSI_OVER_L = 3  #: Wb/H
DP_INV_TAU = 4  #: R/L, 1/s
DP_A = 5  #: exp(-h R/L)
DP_GAIN = 6  #: observer correction gain
DP_INVERTER_ERROR_A = 7
DP_MIN_PREDICTED_A = 8
DP_WINDOW_MAX = 9  #: samples
DP_ZERO_BAND_A = 10
DP_ZERO_FRACTION = 11
DP_OFF_AXIS_FRACTION = 12
DP_CONFIRM_S = 13
DP_DECAY_RATIO = 14
DP_AVERAGE_THRESHOLD = 15
DP_AVERAGE_MIN_CURRENT_A = 16
DP_AVERAGE_CONFIRM_S = 17
DP_TEST_CURRENT_A = 18
DP_TEST_S = 19
DP_COMMANDS = 20  #: computation_delay_samples + 1 (the command memory's length)
DP_TEST_ON = 21  #: 1.0: a leg test follows the first confirmed switch
DP_PREDICTED_FRACTION = 22
DETECTOR_PARAMS_LEN = 24

# ---------------------------------------------------------------- the detector's state array
DS_TICK = 0
DS_CODE = 1
DS_CODE_TICK = 2  #: -1 none
DS_LATCHED_TICK = 3  #: -1 none
DS_DETECTED_BY = 4  #: 0 none, METHOD_*
DS_CONFIRMED = 5  #: bit mask of confirmed switches (bit 0 = S1)
DS_EVIDENCE = 6  #: 6 floats, s
DS_ESTIMATE_VALID = 12
DS_ESTIMATE = 13  #: re, im (A)
DS_THETA_PREV = 15
DS_OMEGA_PREV = 16
DS_WINDOW_HEAD = 17
DS_WINDOW_LEN = 18
DS_SUMS = 19  #: 5 floats: angle, r_a, r_b, r_c, |i_pred| (all x |dtheta|)
DS_DIRECTION = 24
DS_AVERAGE_SUSPECT = 25  #: -1 none
DS_AVERAGE_SINCE = 26
DS_TEST_SWITCH = 27  #: -1 none
DS_TEST_STARTED = 28
DS_TEST_LEFT_S = 29
DS_RESIDUAL = 30  #: re, im
DS_PREDICTED = 32  #: re, im
DS_COMMANDS_LEN = 34
DS_COMMANDS_HEAD = 35
DS_COMMANDS = 40  #: CMD_ENTRY floats per remembered sample: valid, da, db, dc, vdc
CMD_ENTRY = 5
WIN_ENTRY = 5
METHOD_MODEL_RESIDUAL = 1.0
METHOD_AVERAGE_RESIDUAL = 2.0

_TWO_PI = 2.0 * math.pi
_SQRT3_2 = 0.5 * math.sqrt(3.0)
_INV_SQRT3 = 1.0 / math.sqrt(3.0)
_AXES = (
    cmath.exp(2j * math.pi * 0 / 3.0),
    cmath.exp(2j * math.pi * 1 / 3.0),
    cmath.exp(2j * math.pi * 2 / 3.0),
)
_AXES_CONJUGATE = (_AXES[0].conjugate(), _AXES[1].conjugate(), _AXES[2].conjugate())


def detector_state_len(par) -> int:
    return DS_COMMANDS + CMD_ENTRY * int(par[DP_COMMANDS])


def window_len(par) -> int:
    return WIN_ENTRY * (int(par[DP_WINDOW_MAX]) + 1)


def detector_initial_state(par) -> list[float]:
    """The detector's state after a reset: zeros, and -1 ("none") for the codes and switches."""
    st = [0.0] * detector_state_len(par)
    st[DS_CODE_TICK] = st[DS_LATCHED_TICK] = st[DS_AVERAGE_SUSPECT] = st[DS_TEST_SWITCH] = -1.0
    return st


@kernel
def code_of_switches(mask):
    """FaultCode of a bit mask of open switches (controllers.diagnosis.code_of_open_switches)."""
    count = 0
    phases = 0
    only = -1
    for switch in range(6):
        if mask & (1 << switch):
            count += 1
            phases |= 1 << (switch // 2)
            only = switch
    if count == 0:
        return 0
    if phases != 1 and phases != 2 and phases != 4:  # switches of more than one phase
        return 10
    if count == 2:
        return 7 + only // 2
    return 1 + only


@kernel
def _confirm(par, st, switch, method):
    mask = int(st[DS_CONFIRMED])
    if mask & (1 << switch):
        return
    mask |= 1 << switch
    st[DS_CONFIRMED] = mask
    st[DS_CODE] = code_of_switches(mask)
    st[DS_CODE_TICK] = st[DS_TICK]
    if st[DS_LATCHED_TICK] < 0.0:
        st[DS_LATCHED_TICK] = st[DS_TICK]
        st[DS_DETECTED_BY] = method
        if par[DP_TEST_ON] != 0.0:
            st[DS_TEST_SWITCH] = switch ^ 1


@kernel
def detector_id_reference(par, st, theta_e):
    """The leg test's d-axis current (A) at this sample, else 0."""
    switch = int(st[DS_TEST_SWITCH])
    if switch < 0 or st[DS_TEST_STARTED] == 0.0:
        return 0.0
    share = math.cos(theta_e - _TWO_PI * (switch // 2) / 3.0)
    wanted = 1.0 if switch % 2 == 0 else -1.0
    return math.copysign(par[DP_TEST_CURRENT_A], wanted * share)


@kernel
def _blocked_update(par, st, ia, ib, ic, i_meas, pred, residual):
    h = par[DP_H]
    zero_band = par[DP_ZERO_BAND_A]
    min_predicted = par[DP_MIN_PREDICTED_A]
    zero_limit = zero_band + par[DP_ZERO_FRACTION] * abs(i_meas)
    decay = par[DP_DECAY_RATIO] * h
    residual_a = abs(residual)
    clamp_possible = residual_a >= min_predicted
    test_switch = int(st[DS_TEST_SWITCH])
    for phase in range(3):
        measured = ia if phase == 0 else ib if phase == 1 else ic
        near_zero = -zero_limit <= measured <= zero_limit
        on_axis = False
        along = 0.0
        if near_zero or clamp_possible:
            axis = _AXES[phase]
            along = (residual * _AXES_CONJUGATE[phase]).real
            off_axis_limit = zero_band + par[DP_OFF_AXIS_FRACTION] * residual_a
            on_axis = abs(residual - along * axis) <= off_axis_limit
        e0 = DS_EVIDENCE + 2 * phase
        if not on_axis:
            for e in range(e0, e0 + 2):
                if st[e] != 0.0:
                    st[e] = max(0.0, st[e] - decay)
            continue
        if phase == 0:
            p = pred.real
        else:
            half_re = 0.5 * pred.real
            root = _SQRT3_2 * pred.imag
            p = -half_re + root if phase == 1 else -half_re - root
        tested = st[DS_TEST_STARTED] != 0.0 and (test_switch == 2 * phase or test_switch == 2 * phase + 1)
        limit = min_predicted if tested else max(min_predicted, par[DP_PREDICTED_FRACTION] * abs(pred))
        upper = (near_zero and p >= limit) or (measured >= -zero_limit and -along >= limit)
        lower = (near_zero and p <= -limit) or (measured <= zero_limit and along >= limit)
        for k in range(2):
            e = e0 + k
            if upper if k == 0 else lower:
                st[e] += h
                if st[e] >= par[DP_CONFIRM_S]:
                    _confirm(par, st, 2 * phase + k, METHOD_MODEL_RESIDUAL)
                    test_switch = int(st[DS_TEST_SWITCH])
            else:
                st[e] = max(0.0, st[e] - decay)


@kernel
def _clear_window(st):
    st[DS_WINDOW_HEAD] = 0.0
    st[DS_WINDOW_LEN] = 0.0
    for i in range(5):
        st[DS_SUMS + i] = 0.0
    st[DS_DIRECTION] = 0.0
    st[DS_AVERAGE_SUSPECT] = -1.0
    st[DS_AVERAGE_SINCE] = 0.0


@kernel
def _average_verdict(par, st, switch):
    if switch < 0 or switch != st[DS_AVERAGE_SUSPECT]:
        st[DS_AVERAGE_SUSPECT] = switch
        st[DS_AVERAGE_SINCE] = 0.0
        return
    st[DS_AVERAGE_SINCE] += par[DP_H]
    if st[DS_AVERAGE_SINCE] >= par[DP_AVERAGE_CONFIRM_S]:
        _confirm(par, st, switch, METHOD_AVERAGE_RESIDUAL)


@kernel
def _average_update(par, st, win, residual, pred, theta_e):
    step = (theta_e - st[DS_THETA_PREV] + math.pi) % _TWO_PI - math.pi  # numba's % is Python's
    if step == 0.0:
        _average_verdict(par, st, -1)
        return
    if step * st[DS_DIRECTION] < 0.0:
        _clear_window(st)
    st[DS_DIRECTION] = step
    weight = abs(step)
    half_re = 0.5 * residual.real
    root = _SQRT3_2 * residual.imag
    capacity = int(par[DP_WINDOW_MAX]) + 1
    head = int(st[DS_WINDOW_HEAD])
    length = int(st[DS_WINDOW_LEN])
    slot = WIN_ENTRY * ((head + length) % capacity)
    w_a = residual.real * weight
    w_b = (-half_re + root) * weight
    w_c = (-half_re - root) * weight
    w_i = abs(pred) * weight
    win[slot] = weight
    win[slot + 1] = w_a
    win[slot + 2] = w_b
    win[slot + 3] = w_c
    win[slot + 4] = w_i
    sums = DS_SUMS
    st[sums] += weight
    st[sums + 1] += w_a
    st[sums + 2] += w_b
    st[sums + 3] += w_c
    st[sums + 4] += w_i
    length += 1
    max_len = capacity - 1
    while length > max_len or (length > 1 and st[sums] - win[WIN_ENTRY * head] >= _TWO_PI):
        old = WIN_ENTRY * head
        st[sums] -= win[old]
        st[sums + 1] -= win[old + 1]
        st[sums + 2] -= win[old + 2]
        st[sums + 3] -= win[old + 3]
        st[sums + 4] -= win[old + 4]
        head = (head + 1) % capacity
        length -= 1
    st[DS_WINDOW_HEAD] = head
    st[DS_WINDOW_LEN] = length
    angle = st[sums]
    norm = st[sums + 4]
    if angle < _TWO_PI or norm < par[DP_AVERAGE_MIN_CURRENT_A] * angle:
        _average_verdict(par, st, -1)
        return
    eps_a = st[sums + 1] / norm
    eps_b = st[sums + 2] / norm
    eps_c = st[sums + 3] / norm
    worst = 0
    eps = eps_a
    if abs(eps_b) > abs(eps):
        worst = 1
        eps = eps_b
    if abs(eps_c) > abs(eps):
        worst = 2
        eps = eps_c
    if abs(eps) < par[DP_AVERAGE_THRESHOLD] or abs(st[sums + 1 + worst]) < par[DP_INVERTER_ERROR_A] * angle:
        _average_verdict(par, st, -1)
        return
    _average_verdict(par, st, 2 * worst + (0 if eps < 0.0 else 1))


@kernel
def detector_step(par, st, win, ia, ib, ic, theta_e, omega_e, vdc, da, db, dc, gates_on, fresh):
    """One sample of controllers.diagnosis.OpenSwitchDetector.step; returns the fault code (an int), or
    -1 when an input is not finite (nothing changed then)."""
    if not math.isfinite(ia + ib + ic + theta_e + omega_e + vdc + da + db + dc):
        return -1
    h = par[DP_H]
    # the command that acted over the interval that ended at this sample (the memory is a ring)
    capacity = int(par[DP_COMMANDS])
    head = int(st[DS_COMMANDS_HEAD])
    length = int(st[DS_COMMANDS_LEN])
    oldest = DS_COMMANDS + CMD_ENTRY * head
    applied = length == capacity and st[oldest] != 0.0
    a_da = st[oldest + 1]
    a_db = st[oldest + 2]
    a_dc = st[oldest + 3]
    a_vdc = st[oldest + 4]
    if length == capacity:
        slot = oldest
        head = (head + 1) % capacity
    else:
        slot = DS_COMMANDS + CMD_ENTRY * ((head + length) % capacity)
        length += 1
    st[DS_COMMANDS_HEAD] = head
    st[DS_COMMANDS_LEN] = length
    if gates_on and fresh:
        st[slot] = 1.0
        st[slot + 1] = da
        st[slot + 2] = db
        st[slot + 3] = dc
        st[slot + 4] = vdc
    else:
        st[slot] = 0.0
    i_meas = complex((2.0 * ia - ib - ic) / 3.0, (ib - ic) * _INV_SQRT3)
    if fresh and gates_on and applied and st[DS_ESTIMATE_VALID] != 0.0:
        estimate = complex(st[DS_ESTIMATE], st[DS_ESTIMATE + 1])
        omega = 0.5 * (st[DS_OMEGA_PREV] + omega_e)
        v = a_vdc * complex((2.0 * a_da - a_db - a_dc) / 3.0, (a_db - a_dc) * _INV_SQRT3)
        a = par[DP_A]
        emf = (
            1j
            * omega
            * par[DP_PSI_OVER_L]
            * cmath.exp(1j * st[DS_THETA_PREV])
            * (cmath.exp(1j * omega * h) - a)
            / complex(par[DP_INV_TAU], omega)
        )
        pred = a * estimate + (1.0 - a) * v / par[DP_R] - emf
        residual = i_meas - pred
        st[DS_PREDICTED] = pred.real
        st[DS_PREDICTED + 1] = pred.imag
        st[DS_RESIDUAL] = residual.real
        st[DS_RESIDUAL + 1] = residual.imag
        estimate = pred + par[DP_GAIN] * residual
        st[DS_ESTIMATE_VALID] = 1.0
        st[DS_ESTIMATE] = estimate.real
        st[DS_ESTIMATE + 1] = estimate.imag
        _blocked_update(par, st, ia, ib, ic, i_meas, pred, residual)
        _average_update(par, st, win, residual, pred, theta_e)
    else:
        if fresh and gates_on:
            st[DS_ESTIMATE_VALID] = 1.0
            st[DS_ESTIMATE] = i_meas.real
            st[DS_ESTIMATE + 1] = i_meas.imag
        else:
            st[DS_ESTIMATE_VALID] = 0.0
        _clear_window(st)
    st[DS_THETA_PREV] = theta_e
    st[DS_OMEGA_PREV] = omega_e
    switch = int(st[DS_TEST_SWITCH])
    if switch >= 0:
        if int(st[DS_CONFIRMED]) & (1 << switch):
            st[DS_TEST_SWITCH] = -1.0
        elif st[DS_TEST_STARTED] != 0.0:
            st[DS_TEST_LEFT_S] -= h
            if st[DS_TEST_LEFT_S] <= 0.0:
                st[DS_TEST_SWITCH] = -1.0
    st[DS_TICK] += 1.0
    return int(st[DS_CODE])


@kernel
def ecu_io_sample(fpar, fst, dpar, dst, win, ia, ib, ic, theta_e, omega_e, iq_ref, vdc, gates_on, fresh):
    """One io sample of the ECU: with the gates on the FOC (id reference: the detector's leg test) gives
    the duties, with them off the law forgets its state and the duties are 0.5; then the detector (when
    ``dpar[DP_ON]``) on this sample and these duties. Returns (duty_a, duty_b, duty_c, fault code; -1:
    an input was not finite)."""
    if gates_on:
        detecting = dpar[DP_ON] != 0.0
        id_ref = detector_id_reference(dpar, dst, theta_e) if detecting else 0.0
        da, db, dc, _, _, _, _ = foc_step(fpar, fst, ia, ib, ic, theta_e, omega_e, iq_ref, id_ref)
    else:
        foc_reset(fst)
        da = db = dc = 0.5
    code = 0
    if dpar[DP_ON] != 0.0:
        code = detector_step(dpar, dst, win, ia, ib, ic, theta_e, omega_e, vdc, da, db, dc, gates_on, fresh)
    return da, db, dc, code
