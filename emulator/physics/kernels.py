"""Numerical kernels of the plant: scalar code, no allocation, compiled by numba when available.

Conventions
-----------
* Amplitude-invariant Clarke/Park: ``i_alpha = i_a``; phase k's current is ``e_k . i_ab`` with
  ``e_a = (1, 0)``, ``e_b = (-1/2, sqrt3/2)``, ``e_c = (-1/2, -sqrt3/2)``; ``v_ab = (2/3) sum_k v_k e_k`` from
  the leg (pole) voltages ``v_k`` measured from the negative DC rail; phase-to-neutral ``v_kn = v_k - mean(v)``
  (isolated star point: the three currents sum to zero, so only leg-voltage differences matter).
  Park: ``d = cos(th) alpha + sin(th) beta``, ``q = -sin(th) alpha + cos(th) beta``.
* PMSM in dq (paper eqs. 3-4): ``vd = R id + Ld did/dt - we Lq iq``, ``vq = R iq + Lq diq/dt + we (Ld id + psi_f)``;
  torque ``1.5 p (psi_f iq + (Ld - Lq) id iq)``.

Electrical step
---------------
Over one step of length h the applied voltage is held (zero-order hold) and the electrical speed is frozen;
the dq equations are then linear, and the step is their exact solution
``i+ = Phi i + Gamma (v_dq - (0, we psi_f))`` with ``Phi = exp(A h)``, ``Gamma = A^-1 (Phi - I) L^-1``; the
voltage is taken into dq at the mid-step angle and the end current back to alpha-beta at the end angle.

Inverter legs as intervals
--------------------------
Every leg is described over a step by an interval ``[lo, hi]`` of its pole voltage: a leg drives ``lo`` when
its phase current is positive (out of the leg), ``hi`` when it is negative, and any value between when the
current is zero (the phase floats). ``lo == hi`` for a leg whose active switch conducts both ways. PWM-period
averaged with duty d and the upper / lower switch forced open:

====================  ============  ==========
switches              lo            hi
====================  ============  ==========
healthy               d vdc         d vdc
upper open (S1)       0             d vdc
lower open (S2)       d vdc         vdc
both open / gates off 0             vdc
====================  ============  ==========

(upper open: when the lower switch is off the current must flow through a diode, the lower one for i > 0,
the upper one for i < 0). In the switch-level mode each leg is, between two gate edges, either conducting
(``[vdc, vdc]`` or ``[0, 0]``) or off (``[0, vdc]``, diodes only). Both modes use one implicit end-of-step
complementarity solve (:func:`solve_legs`): find leg voltages in their intervals and end currents with
"i > 0 -> lo, i < 0 -> hi, strictly inside -> i = 0". This has an explicit zero-current (floating) state,
so a faulted phase stays open while the voltage that keeps its current at zero lies between its limits; a
model that only latches the sign of the current invents current there. The enumeration is over at most
3^3 = 27 leg states (all gates low); with one faulted leg it is 3.

Mechanics
---------
Linear part (motor inertias, gear springs/dampers, rack plus wheels) by the exact zero-order-hold
discretisation computed once (``Ad``, ``Bd`` from :mod:`emulator.physics.mechanics`); the nonlinear rack
force (smooth Coulomb friction, aligning moment) is held over the substep. The vehicle (linear bicycle
model, slow) uses explicit Euler per substep.
"""

import math

from emulator.physics._jit import kernel_decorator

jit = kernel_decorator(__name__)

SQRT3 = math.sqrt(3.0)
EBX = -0.5
EBY = 0.5 * math.sqrt(3.0)

# layout of the per-motor parameter rows (motor[m, :])
M_R, M_LD, M_LQ, M_PSI, M_P, M_J, M_B = 0, 1, 2, 3, 4, 5, 6
# layout of the inverter parameter vector
I_VDC, I_PWM, I_DEAD, I_MAXSTEP, I_EDGESTEP, I_TRIP_A, I_TRIP_S = 0, 1, 2, 3, 4, 5, 6
# layout of the per-motor gate-driver overcurrent state rows (trip[m, :]): time above the threshold (s),
# latched trip (0/1), the largest phase current the comparator saw (A)
T_ABOVE, T_TRIPPED, T_PEAK = 0, 1, 2
N_TRIP = 3
ALL_GATES_MASK = 63
# layout of the mechanics parameter vector
P_G, P_RP, P_RL, P_FR, P_TFW, P_VS, P_K1, P_K2, P_C1, P_C2 = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
P_BL1, P_BL2 = 10, 11  # half of each gear's backlash (dead band of the twist), rad at the motor shaft
# layout of the vehicle parameter vector
V_U, V_M, V_IZ, V_A, V_B, V_CF, V_CR, V_TRAIL, V_ASL, V_UMIN = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
# layout of the per-motor accumulator rows (averages over one advance call)
A_VD, A_VQ, A_VA, A_VB, A_VC, A_TORQUE, A_GEAR = 0, 1, 2, 3, 4, 5, 6
N_ACC = 8
# mechanics state: theta1, omega1, theta2, omega2, rack x, rack v ; vehicle: vy, r, psi, Y, X
N_MECH = 6
N_VEH = 5
EDGE_BUFFER = 256


@jit
def expm2(m00, m01, m10, m11):
    """exp of a real 2x2 matrix in closed form (Cayley-Hamilton)."""
    s = 0.5 * (m00 + m11)
    a00 = m00 - s
    a11 = m11 - s
    delta2 = a00 * a00 + m01 * m10
    if abs(delta2) < 1e-10:
        c = 1.0 + 0.5 * delta2
        sh = 1.0 + delta2 / 6.0
    elif delta2 > 0.0:
        d = math.sqrt(delta2)
        c = math.cosh(d)
        sh = math.sinh(d) / d
    else:
        d = math.sqrt(-delta2)
        c = math.cos(d)
        sh = math.sin(d) / d
    es = math.exp(s)
    return es * (c + sh * a00), es * sh * m01, es * sh * m10, es * (c + sh * a11)


@jit
def dq_step_matrices(R, Ld, Lq, omega_e, h):
    """Phi = exp(A h) and Gamma = A^-1 (Phi - I) L^-1 of the dq current equations at frozen speed."""
    a00 = -R / Ld
    a01 = omega_e * Lq / Ld
    a10 = -omega_e * Ld / Lq
    a11 = -R / Lq
    p00, p01, p10, p11 = expm2(a00 * h, a01 * h, a10 * h, a11 * h)
    det = a00 * a11 - a01 * a10
    # A^-1 (Phi - I)
    q00 = p00 - 1.0
    q11 = p11 - 1.0
    n00 = (a11 * q00 - a01 * p10) / det
    n01 = (a11 * p01 - a01 * q11) / det
    n10 = (-a10 * q00 + a00 * p10) / det
    n11 = (-a10 * p01 + a00 * q11) / det
    return p00, p01, p10, p11, n00 / Ld, n01 / Lq, n10 / Ld, n11 / Lq


@jit
def _phase_current(k, ia, ib):
    if k == 0:
        return ia
    if k == 1:
        return EBX * ia + EBY * ib
    return EBX * ia - EBY * ib


# layout of a motor's sensor parameter vector (`sensor_reading`): per-shunt gain and offset (A), white-noise
# standard deviations of the shunts (A) and of the speed (rad/s), ADC LSB (A, 0: none), shunts (2 or 3),
# encoder angle LSB (rad, 0: ideal), pole pairs
S_GAIN_A, S_GAIN_B, S_GAIN_C, S_OFF_A, S_OFF_B, S_OFF_C = 0, 1, 2, 3, 4, 5
S_NOISE, S_SPEED_NOISE, S_LSB, S_SHUNTS, S_ANGLE_LSB, S_POLE_PAIRS = 6, 7, 8, 9, 10, 11
N_SENSOR = 12
TWO_PI = 2.0 * math.pi
HALF_SQRT3 = 0.5 * math.sqrt(3.0)


@jit
def dq_to_phase(theta_e, i_d, i_q):
    """(ia, ib, ic), A, of the dq currents (A) at the electrical angle theta_e (rad): inverse Park and
    Clarke, amplitude-invariant."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    alpha = c * i_d - s * i_q
    beta = s * i_d + c * i_q
    half, root = 0.5 * alpha, HALF_SQRT3 * beta
    return alpha, -half + root, -half - root


@jit
def sensor_reading(ia, ib, ic, theta_m, omega_m, sensp, noisy, na, nb, nc, ns):
    """What a motor's sensors read (shunts, encoder, speed; `sensp`: the S_* layout) from its true phase
    currents (A), multi-turn angle (rad) and speed (rad/s); `noisy`: add the standard normals na nb nc (shunts)
    and ns (speed) times their deviations (float(): Python floats in the uncompiled kernels too). Returns (ia, ib, ic, theta_e in [0, 2 pi), omega_m, theta_m)."""
    a = float(sensp[S_GAIN_A]) * ia + float(sensp[S_OFF_A])
    b = float(sensp[S_GAIN_B]) * ib + float(sensp[S_OFF_B])
    c = float(sensp[S_GAIN_C]) * ic + float(sensp[S_OFF_C])
    if noisy:
        sigma = float(sensp[S_NOISE])
        a += sigma * na
        b += sigma * nb
        c += sigma * nc
        speed = omega_m + float(sensp[S_SPEED_NOISE]) * ns
    else:
        speed = omega_m + 0.0
    lsb = float(sensp[S_LSB])
    if lsb > 0.0:
        a = round(a / lsb) * lsb
        b = round(b / lsb) * lsb
        c = round(c / lsb) * lsb
    if float(sensp[S_SHUNTS]) == 2.0:
        c = -a - b
    angle_lsb = float(sensp[S_ANGLE_LSB])
    if angle_lsb:
        theta_q = math.floor(theta_m / angle_lsb) * angle_lsb
    else:
        theta_q = theta_m
    return a, b, c, (int(sensp[S_POLE_PAIRS]) * theta_q) % TWO_PI, speed, theta_q


@jit
def motor_sense(m, elec, mech, sensp, noisy, na, nb, nc, ns):
    """`sensor_reading` of motor m (0|1) at the present state: its phase currents from elec[m] (dq, A) at
    the electrical angle of its shaft angle mech[2 m] (rad), its speed mech[2 m + 1] (rad/s)."""
    theta_m = float(mech[2 * m])  # float(): Python floats in the uncompiled kernels too
    omega_m = float(mech[2 * m + 1])
    ia, ib, ic = dq_to_phase(int(sensp[S_POLE_PAIRS]) * theta_m, float(elec[m, 0]), float(elec[m, 1]))
    return sensor_reading(ia, ib, ic, theta_m, omega_m, sensp, noisy, na, nb, nc, ns)


@jit
def _ex(k):
    if k == 0:
        return 1.0
    return EBX


@jit
def _ey(k):
    if k == 0:
        return 0.0
    if k == 1:
        return EBY
    return -EBY


@jit
def solve_legs(f0, f1, g00, g01, g10, g11, lo0, lo1, lo2, hi0, hi1, hi2, itol, vtol):
    """End-of-step complementarity of the three legs.

    The end current in alpha-beta is affine in the applied alpha-beta voltage: ``i+ = f + G v_ab``. Returns
    ``(i_alpha+, i_beta+, v_a, v_b, v_c)`` with leg voltages inside their intervals, each leg at ``lo``
    when its current is positive, at ``hi`` when negative, floating (current exactly zero) otherwise.
    """
    free0 = hi0 - lo0 > vtol
    free1 = hi1 - lo1 > vtol
    free2 = hi2 - lo2 > vtol
    nfree = int(free0) + int(free1) + int(free2)
    ncombo = 1
    for _ in range(nfree):
        ncombo *= 3
    best_viol = 1e300
    best = (0.0, 0.0, lo0, lo1, lo2)
    gdet = g00 * g11 - g01 * g10
    for combo in range(ncombo):
        c = combo
        # state per leg: 0 lo (i >= 0), 1 hi (i <= 0), 2 floating, 3 fixed (not free)
        s0 = 3
        s1 = 3
        s2 = 3
        if free0:
            s0 = c % 3
            c //= 3
        if free1:
            s1 = c % 3
            c //= 3
        if free2:
            s2 = c % 3
            c //= 3
        v0 = hi0 if s0 == 1 else lo0
        v1 = hi1 if s1 == 1 else lo1
        v2 = hi2 if s2 == 1 else lo2
        nf = int(s0 == 2) + int(s1 == 2) + int(s2 == 2)
        viol = 0.0
        ia = 0.0
        ib = 0.0
        if nf == 0:
            va_ = (2.0 / 3.0) * (v0 - 0.5 * v1 - 0.5 * v2)
            vb_ = (v1 - v2) / SQRT3
            ia = f0 + g00 * va_ + g01 * vb_
            ib = f1 + g10 * va_ + g11 * vb_
        elif nf == 1:
            j = 0
            if s1 == 2:
                j = 1
                v1 = 0.0
            elif s2 == 2:
                j = 2
                v2 = 0.0
            else:
                v0 = 0.0
            va_ = (2.0 / 3.0) * (v0 - 0.5 * v1 - 0.5 * v2)
            vb_ = (v1 - v2) / SQRT3
            fa = f0 + g00 * va_ + g01 * vb_
            fb = f1 + g10 * va_ + g11 * vb_
            ux = (2.0 / 3.0) * _ex(j)
            uy = (2.0 / 3.0) * _ey(j)
            gux = g00 * ux + g01 * uy
            guy = g10 * ux + g11 * uy
            den = _ex(j) * gux + _ey(j) * guy
            vj = -(_ex(j) * fa + _ey(j) * fb) / den
            ia = fa + vj * gux
            ib = fb + vj * guy
            if j == 0:
                v0 = vj
                viol += max(0.0, lo0 - vtol - vj) + max(0.0, vj - hi0 - vtol)
            elif j == 1:
                v1 = vj
                viol += max(0.0, lo1 - vtol - vj) + max(0.0, vj - hi1 - vtol)
            else:
                v2 = vj
                viol += max(0.0, lo2 - vtol - vj) + max(0.0, vj - hi2 - vtol)
        else:
            # two floating phases force the third current to zero too: i+ = 0, v_ab = -G^-1 f
            vsa = -(g11 * f0 - g01 * f1) / gdet
            vsb = -(-g10 * f0 + g00 * f1) / gdet
            # phase-to-neutral voltages that produce v_ab (zero common mode)
            w0 = vsa
            w1 = EBX * vsa + EBY * vsb
            w2 = EBX * vsa - EBY * vsb
            if nf == 3:
                cmin = max(lo0 - w0, max(lo1 - w1, lo2 - w2))
                cmax = min(hi0 - w0, min(hi1 - w1, hi2 - w2))
                cm = 0.5 * (cmin + cmax)
                viol += max(0.0, cmin - cmax - vtol)
                v0 = w0 + cm
                v1 = w1 + cm
                v2 = w2 + cm
            else:
                # one leg fixed at its voltage, the common mode follows from it
                if s0 != 2:
                    cm = v0 - w0
                elif s1 != 2:
                    cm = v1 - w1
                else:
                    cm = v2 - w2
                if s0 == 2:
                    v0 = w0 + cm
                    viol += max(0.0, lo0 - vtol - v0) + max(0.0, v0 - hi0 - vtol)
                if s1 == 2:
                    v1 = w1 + cm
                    viol += max(0.0, lo1 - vtol - v1) + max(0.0, v1 - hi1 - vtol)
                if s2 == 2:
                    v2 = w2 + cm
                    viol += max(0.0, lo2 - vtol - v2) + max(0.0, v2 - hi2 - vtol)
        # sign conditions of the legs held at a rail of their interval
        if s0 == 0:
            viol += max(0.0, -_phase_current(0, ia, ib) - itol)
        elif s0 == 1:
            viol += max(0.0, _phase_current(0, ia, ib) - itol)
        if s1 == 0:
            viol += max(0.0, -_phase_current(1, ia, ib) - itol)
        elif s1 == 1:
            viol += max(0.0, _phase_current(1, ia, ib) - itol)
        if s2 == 0:
            viol += max(0.0, -_phase_current(2, ia, ib) - itol)
        elif s2 == 1:
            viol += max(0.0, _phase_current(2, ia, ib) - itol)
        if viol <= 0.0:
            return ia, ib, v0, v1, v2
        if viol < best_viol:
            best_viol = viol
            best = (ia, ib, v0, v1, v2)
    return best


@jit
def electrical_step(i_d, i_q, theta0, omega_e, h, R, Ld, Lq, psi_f, lo0, lo1, lo2, hi0, hi1, hi2, vdc):
    """One exact step of one motor fed by legs with the given intervals.

    Returns ``(id+, iq+, v_a, v_b, v_c, vd, vq)``: end currents, leg voltages and the dq voltage applied.
    """
    p00, p01, p10, p11, g00, g01, g10, g11 = dq_step_matrices(R, Ld, Lq, omega_e, h)
    emf = omega_e * psi_f
    dfree = p00 * i_d + p01 * i_q - g01 * emf
    qfree = p10 * i_d + p11 * i_q - g11 * emf
    th1 = theta0 + omega_e * h
    thm = theta0 + 0.5 * omega_e * h
    c1 = math.cos(th1)
    s1 = math.sin(th1)
    cm = math.cos(thm)
    sm = math.sin(thm)
    fa = c1 * dfree - s1 * qfree
    fb = s1 * dfree + c1 * qfree
    # G = invPark(th1) Gamma Park(thm)
    t00 = g00 * cm - g01 * sm
    t01 = g00 * sm + g01 * cm
    t10 = g10 * cm - g11 * sm
    t11 = g10 * sm + g11 * cm
    G00 = c1 * t00 - s1 * t10
    G01 = c1 * t01 - s1 * t11
    G10 = s1 * t00 + c1 * t10
    G11 = s1 * t01 + c1 * t11
    itol = 1e-9
    vtol = 1e-9 * vdc
    ia, ib, v0, v1, v2 = solve_legs(fa, fb, G00, G01, G10, G11, lo0, lo1, lo2, hi0, hi1, hi2, itol, vtol)
    id1 = c1 * ia + s1 * ib
    iq1 = -s1 * ia + c1 * ib
    va_ = (2.0 / 3.0) * (v0 - 0.5 * v1 - 0.5 * v2)
    vb_ = (v1 - v2) / SQRT3
    vd = cm * va_ + sm * vb_
    vq = -sm * va_ + cm * vb_
    return id1, iq1, v0, v1, v2, vd, vq


@jit
def averaged_leg(duty, upper_open, lower_open, vdc):
    """Interval [lo, hi] of one leg's PWM-period average voltage (table in the module docstring)."""
    if upper_open and lower_open:
        return 0.0, vdc
    if upper_open:
        return 0.0, duty * vdc
    if lower_open:
        return duty * vdc, vdc
    return duty * vdc, duty * vdc


@jit
def gate_commands(duty, tau, dead):
    """(upper_on, lower_on) of a centre-aligned PWM leg at carrier phase tau in [0, 1), with dead time
    ``dead`` (fraction of the period). The carrier starts each period at its peak: all lower switches on
    (zero vector), so sampling at period starts gives the average current."""
    if duty <= 0.0:
        return False, True
    if duty >= 1.0:
        return True, False
    a = 0.5 * (1.0 - duty)
    b = 0.5 * (1.0 + duty)
    upper = (tau >= a + dead) and (tau < b)
    lower = ((tau >= b + dead) and (tau < 1.0 + a)) or ((tau >= b + dead - 1.0) and (tau < a))
    return upper, lower


@jit
def switching_leg(upper_on, lower_on, upper_open, lower_open, vdc):
    """Interval of a leg's pole voltage for the present gate states."""
    if upper_on and not upper_open:
        return vdc, vdc
    if lower_on and not lower_open:
        return 0.0, 0.0
    return 0.0, vdc


@jit
def _insert_sorted(edges, n, t):
    i = n
    while i > 0 and edges[i - 1] > t:
        edges[i] = edges[i - 1]
        i -= 1
    edges[i] = t
    return n + 1


@jit
def collect_edges(t0, h, duties, m, pwm_hz, dead, edges):
    """Sorted gate-edge times of motor m's three legs strictly inside (t0, t0 + h); returns the count."""
    period = 1.0 / pwm_hz
    k0 = int(math.floor(t0 * pwm_hz)) - 1
    k1 = int(math.floor((t0 + h) * pwm_hz)) + 1
    n = 0
    for leg in range(3):
        d = duties[m, leg]
        if d <= 0.0 or d >= 1.0:
            continue
        a = 0.5 * (1.0 - d)
        b = 0.5 * (1.0 + d)
        for k in range(k0, k1 + 1):
            for frac in (a, a + dead, b, b + dead):
                t = (k + frac) * period
                if t > t0 and t < t0 + h and n < edges.shape[0] - 1:
                    n = _insert_sorted(edges, n, t)
    return n


@jit
def _torque(p, psi_f, Ld, Lq, i_d, i_q):
    return 1.5 * p * (psi_f * i_q + (Ld - Lq) * i_d * i_q)


@jit
def _add_voltages(acc, m, weight, v0, v1, v2, vd, vq):
    """Add ``weight`` times one step's dq voltages and phase-to-neutral voltages (V) to ``acc[m]``."""
    vn = (v0 + v1 + v2) / 3.0
    acc[m, A_VD] += weight * vd
    acc[m, A_VQ] += weight * vq
    acc[m, A_VA] += weight * (v0 - vn)
    acc[m, A_VB] += weight * (v1 - vn)
    acc[m, A_VC] += weight * (v2 - vn)


@jit
def motor_substep(m, t0, h, switching, elec, mech, motor, inv, masks, duties, acc, edges, weight):
    """Advance motor m's currents over one substep; returns its mean electromagnetic torque (N m).

    Adds ``weight`` times the substep-average voltages to ``acc[m]``.
    """
    R = motor[m, M_R]
    Ld = motor[m, M_LD]
    Lq = motor[m, M_LQ]
    psi_f = motor[m, M_PSI]
    p = motor[m, M_P]
    vdc = inv[I_VDC]
    omega_e = p * mech[2 * m + 1]
    theta0 = p * mech[2 * m]
    mask = masks[m]
    i_d = elec[m, 0]
    i_q = elec[m, 1]
    if not switching:
        lo0, hi0 = averaged_leg(duties[m, 0], (mask & 1) != 0, (mask & 2) != 0, vdc)
        lo1, hi1 = averaged_leg(duties[m, 1], (mask & 4) != 0, (mask & 8) != 0, vdc)
        lo2, hi2 = averaged_leg(duties[m, 2], (mask & 16) != 0, (mask & 32) != 0, vdc)
        id1, iq1, v0, v1, v2, vd, vq = electrical_step(
            i_d, i_q, theta0, omega_e, h, R, Ld, Lq, psi_f, lo0, lo1, lo2, hi0, hi1, hi2, vdc
        )
        _add_voltages(acc, m, weight, v0, v1, v2, vd, vq)
        elec[m, 0] = id1
        elec[m, 1] = iq1
        return _torque(p, psi_f, Ld, Lq, 0.5 * (i_d + id1), 0.5 * (i_q + iq1))
    pwm_hz = inv[I_PWM]
    dead = inv[I_DEAD] * pwm_hz
    max_step = inv[I_MAXSTEP]
    edge_step = inv[I_EDGESTEP]
    n_edges = collect_edges(t0, h, duties, m, pwm_hz, dead, edges)
    torque_sum = 0.0
    ta = t0
    for e in range(n_edges + 1):
        tb = t0 + h if e == n_edges else edges[e]
        seg = tb - ta
        if seg <= 1e-15:
            ta = tb
            continue
        tmid = 0.5 * (ta + tb)
        tau = tmid * pwm_hz - math.floor(tmid * pwm_hz)
        u0, l0 = gate_commands(duties[m, 0], tau, dead)
        u1, l1 = gate_commands(duties[m, 1], tau, dead)
        u2, l2 = gate_commands(duties[m, 2], tau, dead)
        lo0, hi0 = switching_leg(u0, l0, (mask & 1) != 0, (mask & 2) != 0, vdc)
        lo1, hi1 = switching_leg(u1, l1, (mask & 4) != 0, (mask & 8) != 0, vdc)
        lo2, hi2 = switching_leg(u2, l2, (mask & 16) != 0, (mask & 32) != 0, vdc)
        first = min(seg, edge_step)
        rest = seg - first
        n_rest = int(math.ceil(rest / max_step - 1e-9)) if rest > 1e-15 else 0
        piece_rest = rest / n_rest if n_rest > 0 else 0.0
        t = ta
        for k in range(n_rest + 1):
            dt = first if k == 0 else piece_rest
            theta = theta0 + omega_e * (t - t0)
            id1, iq1, v0, v1, v2, vd, vq = electrical_step(
                i_d, i_q, theta, omega_e, dt, R, Ld, Lq, psi_f, lo0, lo1, lo2, hi0, hi1, hi2, vdc
            )
            _add_voltages(acc, m, weight * dt / h, v0, v1, v2, vd, vq)
            torque_sum += dt * _torque(p, psi_f, Ld, Lq, 0.5 * (i_d + id1), 0.5 * (i_q + iq1))
            i_d = id1
            i_q = iq1
            t += dt
        ta = tb
    elec[m, 0] = i_d
    elec[m, 1] = i_q
    return torque_sum / h


@jit
def front_tyre(delta_f, vy, r, vehp):
    """(front axle lateral force N, aligning moment on both kingpins N m, slip angle rad)."""
    u = vehp[V_U]
    if u < vehp[V_UMIN]:
        return 0.0, 0.0, 0.0
    alpha = delta_f - (vy + vehp[V_A] * r) / u
    force = vehp[V_CF] * alpha
    trail = vehp[V_TRAIL] * max(0.0, 1.0 - abs(alpha) / vehp[V_ASL])
    return force, force * trail, alpha


@jit
def rack_force(mech, veh, mechp, vehp):
    """Nonlinear rack force opposing positive rack motion: smooth Coulomb friction of rack and kingpins
    plus the aligning moment of both wheels through the steering arms (N)."""
    r_l = mechp[P_RL]
    v = mech[5]
    friction = (mechp[P_FR] + 2.0 * mechp[P_TFW] / r_l) * math.tanh(v / mechp[P_VS])
    _, moment, _ = front_tyre(mech[4] / r_l, veh[0], veh[1], vehp)
    return friction + moment / r_l


@jit
def gear_torque(m, mech, mechp):
    """Torque the gear of motor m takes from its shaft (paper eq. 7 plus the gear damper), N m; with a
    backlash the linear torque minus :func:`backlash_correction`."""
    ratio = mechp[P_G] / mechp[P_RP]
    k = mechp[P_K1] if m == 0 else mechp[P_K2]
    c = mechp[P_C1] if m == 0 else mechp[P_C2]
    linear = k * (mech[2 * m] - ratio * mech[4]) + c * (mech[2 * m + 1] - ratio * mech[5])
    return linear - backlash_correction(m, mech, mechp)


@jit
def backlash_correction(m, mech, mechp):
    """What the linear gear model of ``mechanics`` over-counts for motor m's gear with a backlash, N m:
    inside the dead band |twist| < b the teeth do not touch (no spring, no damper), outside it the spring
    acts on the twist beyond b: true torque = K (twist - clip(twist, -b, b)) [+ damper when touching] =
    linear - correction. 0 when the gear has no backlash (then nothing changes)."""
    b = mechp[P_BL1] if m == 0 else mechp[P_BL2]
    if b <= 0.0:
        return 0.0
    ratio = mechp[P_G] / mechp[P_RP]
    twist = mech[2 * m] - ratio * mech[4]
    k = mechp[P_K1] if m == 0 else mechp[P_K2]
    if twist > b:
        return k * b
    if twist < -b:
        return -k * b
    c = mechp[P_C1] if m == 0 else mechp[P_C2]
    return k * twist + c * (mech[2 * m + 1] - ratio * mech[5])


@jit
def vehicle_euler(veh, delta_f, h, vehp):
    """Explicit Euler step of the linear bicycle model at constant forward speed."""
    u = vehp[V_U]
    vy = veh[0]
    r = veh[1]
    psi = veh[2]
    if u >= vehp[V_UMIN]:
        alpha_f = delta_f - (vy + vehp[V_A] * r) / u
        alpha_r = -(vy - vehp[V_B] * r) / u
        fyf = vehp[V_CF] * alpha_f
        fyr = vehp[V_CR] * alpha_r
        veh[0] = vy + h * ((fyf + fyr) / vehp[V_M] - u * r)
        veh[1] = r + h * (vehp[V_A] * fyf - vehp[V_B] * fyr) / vehp[V_IZ]
    veh[2] = psi + h * r
    veh[3] += h * (u * math.sin(psi) + vy * math.cos(psi))
    veh[4] += h * (u * math.cos(psi) - vy * math.sin(psi))


@jit
def max_phase_current(m, elec, mech, motor):
    """The largest |phase current| of motor m at the present state (inverse Park), A."""
    theta_e = motor[m, M_P] * mech[2 * m]
    c = math.cos(theta_e)
    s = math.sin(theta_e)
    alpha = c * elec[m, 0] - s * elec[m, 1]
    beta = s * elec[m, 0] + c * elec[m, 1]
    ia = abs(alpha)
    ib = abs(EBX * alpha + EBY * beta)
    ic = abs(EBX * alpha - EBY * beta)
    return max(ia, max(ib, ic))


@jit
def overcurrent_check(m, h, elec, mech, motor, inv, masks, trip):
    """Motor m's gate driver at the end of a substep: a phase current above ``inv[I_TRIP_A]`` for
    ``inv[I_TRIP_S]`` seconds (counted in substeps) latches the trip, which switches all six gates off
    (``masks[m]``) until the end of the run, as the latched overcurrent shutdown of a gate-driver IC does."""
    peak = max_phase_current(m, elec, mech, motor)
    if peak > trip[m, T_PEAK]:
        trip[m, T_PEAK] = peak
    if peak > inv[I_TRIP_A]:
        trip[m, T_ABOVE] += h
        if trip[m, T_ABOVE] >= inv[I_TRIP_S] * (1.0 - 1e-9):
            trip[m, T_TRIPPED] = 1.0
    else:
        trip[m, T_ABOVE] = 0.0
    if trip[m, T_TRIPPED] != 0.0:
        masks[m] = masks[m] | ALL_GATES_MASK


# status bits of :func:`advance`
S_NOT_FINITE = 1  #: a state is not finite after the step
S_BEYOND_BOUNDS = 2  #: a state is beyond the divergence bounds (``bounds``)
S_TRIPPED_1 = 4  #: motor 1's gate driver has latched its overcurrent trip (bit << m for motor m + 1)
S_OVER_LIMIT_1 = 16  #: motor 1's peak phase current so far is above the trip threshold (bit << m)
# layout of the divergence bounds vector
B_CURRENT, B_SPEED, B_RACK = 0, 1, 2


@jit
def beyond_bounds(elec, mech, bounds):
    """Whether a state is beyond ``bounds`` (current amplitude, motor speed, rack travel): the decision of
    ``Plant._beyond_bounds``, which names the quantity when this says yes."""
    for m in range(2):
        if math.hypot(elec[m, 0], elec[m, 1]) > bounds[B_CURRENT]:
            return True
        if abs(mech[2 * m + 1]) > bounds[B_SPEED]:
            return True
    return abs(mech[4]) > bounds[B_RACK]


# The float arrays `advance` reads and writes, packed one after the other into one float64 array (the
# plant's `arena`; `Plant` keeps each as a view of it): their slots in the int64 `layout` (three entries
# per slot: offset, rows, columns; columns 0 for a 1-D array). Why: numba unboxes every array argument on
# every call, about 75 ns each; `advance` took 23 arrays (1.85 us of dispatch for a no-op kernel with
# its 35 arguments, against 0.3 us for one array and a few numbers), and it runs every io period.
(
    PK_SAVED_ELEC,
    PK_SAVED_MECH,
    PK_SAVED_VEH,
    PK_ELEC,
    PK_MECH,
    PK_VEH,
    PK_MOTOR,
    PK_INV,
    PK_DUTIES,
    PK_EXT,
    PK_AD,
    PK_BD,
    PK_MECHP,
    PK_VEHP,
    PK_ACC,
    PK_EDGES,
    PK_WORK,
    PK_TRIP,
    PK_BOUNDS,
) = range(19)
N_PACKED = 19


@jit
def packed_1d(arena, layout, slot):
    """The 1-D array of `slot` in the packed `arena` (a view)."""
    start = layout[3 * slot]
    return arena[start : start + layout[3 * slot + 1]]


@jit
def packed_2d(arena, layout, slot):
    """The 2-D array of `slot` in the packed `arena` (a view)."""
    start = layout[3 * slot]
    rows = layout[3 * slot + 1]
    cols = layout[3 * slot + 2]
    return arena[start : start + rows * cols].reshape((rows, cols))


@jit
def advance(
    d1a,
    d1b,
    d1c,
    mask1,
    d2a,
    d2b,
    d2c,
    mask2,
    ext1,
    ext2,
    n_sub,
    h,
    switching,
    t0,
    arena,
    layout,
    masks,
    sums,
):
    """Integrate the whole plant over ``n_sub`` substeps of ``h`` seconds from time ``t0``.

    The plant's float arrays are views of ``arena`` (slots ``PK_*`` of ``layout``, above): the states
    ``elec`` (2, 2), ``mech``, ``veh``, their copies ``saved_*``, the parameters ``motor``, ``inv``,
    ``mechp``, ``vehp``, ``bounds``, the discretisation ``Ad``, ``Bd`` in use, and the work arrays;
    ``masks`` (2,) is int64, ``sums`` the caller's.

    Inputs held, given as numbers and loaded here into their arrays: the duties ``d1a .. d2c`` (into
    ``duties`` (2, 3)), the open masks ``mask1``, ``mask2`` (into ``masks`` (2,); a gate driver whose trip
    latched, ``trip[m, T_TRIPPED]``, gets every gate open), the external load torques ``ext1``, ``ext2`` (into
    ``ext`` (2,); N m, positive opposes positive rotation). The states are copied into ``saved_*`` first
    (the caller restores them when the step diverged). ``acc`` (2, N_ACC) receives the averages over the
    call. ``trip`` (2, N_TRIP) is the gate drivers' overcurrent state, checked after every substep
    (:func:`overcurrent_check`). After the step, what the plant checks after every step, in the same call:
    finiteness, the divergence ``bounds`` (:func:`beyond_bounds`), the step averages added into ``sums``
    (2, N_ACC; only after a good step) and the gate drivers' trips. Returns 0 for a good step without trips,
    else ``S_*`` bits (``S_NOT_FINITE`` / ``S_BEYOND_BOUNDS``: the caller restores the saved state; trips:
    the caller notes them).

    Why the numbers and the copy are here: one call instead of a dozen numpy item writes and three array
    copies per step (the plant steps once per io period on the two-rate bench): 14.7 -> 10.7 us per io
    period of the plant's step at 20 kHz (e3, PI; in-process wall-clock timers as in
    scripts/bench_io_period.py --clock wall, one run on the loaded shared machine); the checks, the averages'
    array add and the trip summary after the step cost as much Python around the kernel as its dispatch.
    """
    saved_elec = packed_2d(arena, layout, PK_SAVED_ELEC)
    saved_mech = packed_1d(arena, layout, PK_SAVED_MECH)
    saved_veh = packed_1d(arena, layout, PK_SAVED_VEH)
    elec = packed_2d(arena, layout, PK_ELEC)
    mech = packed_1d(arena, layout, PK_MECH)
    veh = packed_1d(arena, layout, PK_VEH)
    motor = packed_2d(arena, layout, PK_MOTOR)
    inv = packed_1d(arena, layout, PK_INV)
    duties = packed_2d(arena, layout, PK_DUTIES)
    ext = packed_1d(arena, layout, PK_EXT)
    Ad = packed_2d(arena, layout, PK_AD)
    Bd = packed_2d(arena, layout, PK_BD)
    mechp = packed_1d(arena, layout, PK_MECHP)
    vehp = packed_1d(arena, layout, PK_VEHP)
    acc = packed_2d(arena, layout, PK_ACC)
    edges = packed_1d(arena, layout, PK_EDGES)
    work = packed_1d(arena, layout, PK_WORK)
    trip = packed_2d(arena, layout, PK_TRIP)
    bounds = packed_1d(arena, layout, PK_BOUNDS)
    duties[0, 0] = d1a
    duties[0, 1] = d1b
    duties[0, 2] = d1c
    duties[1, 0] = d2a
    duties[1, 1] = d2b
    duties[1, 2] = d2c
    masks[0] = mask1 if trip[0, T_TRIPPED] == 0.0 else mask1 | ALL_GATES_MASK
    masks[1] = mask2 if trip[1, T_TRIPPED] == 0.0 else mask2 | ALL_GATES_MASK
    ext[0] = ext1
    ext[1] = ext2
    for i in range(2):
        for j in range(2):
            saved_elec[i, j] = elec[i, j]
    for i in range(mech.shape[0]):
        saved_mech[i] = mech[i]
    for i in range(veh.shape[0]):
        saved_veh[i] = veh[i]
    for m in range(2):
        for k in range(acc.shape[1]):
            acc[m, k] = 0.0
    weight = 1.0 / n_sub
    for step in range(n_sub):
        t = t0 + step * h
        for m in range(2):
            acc[m, A_GEAR] += weight * gear_torque(m, mech, mechp)
        te0 = motor_substep(0, t, h, switching, elec, mech, motor, inv, masks, duties, acc, edges, weight)
        te1 = motor_substep(1, t, h, switching, elec, mech, motor, inv, masks, duties, acc, edges, weight)
        acc[0, A_TORQUE] += weight * te0
        acc[1, A_TORQUE] += weight * te1
        delta_f = mech[4] / mechp[P_RL]
        u0 = te0 - ext[0]
        u1 = te1 - ext[1]
        u2 = rack_force(mech, veh, mechp, vehp)
        if mechp[P_BL1] > 0.0 or mechp[P_BL2] > 0.0:
            # backlash: the linear (exact) step over-counts the gear torque inside the dead band; the
            # correction is held over the substep like the other nonlinear inputs (contact mode
            # sqrt(K/J) = 447 rad/s: 0.022 rad per 50 us substep)
            g0 = backlash_correction(0, mech, mechp)
            g1 = backlash_correction(1, mech, mechp)
            u0 += g0
            u1 += g1
            u2 += (mechp[P_G] / mechp[P_RP]) * (g0 + g1)
        for i in range(N_MECH):
            work[i] = Bd[i, 0] * u0 + Bd[i, 1] * u1 + Bd[i, 2] * u2
            for j in range(N_MECH):
                work[i] += Ad[i, j] * mech[j]
        for i in range(N_MECH):
            mech[i] = work[i]
        vehicle_euler(veh, delta_f, h, vehp)
        overcurrent_check(0, h, elec, mech, motor, inv, masks, trip)
        overcurrent_check(1, h, elec, mech, motor, inv, masks, trip)
    ok = True
    for m in range(2):
        for k in range(2):
            ok = ok and math.isfinite(elec[m, k])
    for i in range(N_MECH):
        ok = ok and math.isfinite(mech[i])
    for i in range(N_VEH):
        ok = ok and math.isfinite(veh[i])
    if not ok:
        return S_NOT_FINITE
    if beyond_bounds(elec, mech, bounds):
        return S_BEYOND_BOUNDS
    sums += acc  # in place, element by element (one numpy add, not 16 item updates, without numba)
    status = 0
    for m in range(2):
        if trip[m, T_TRIPPED] != 0.0:
            status |= S_TRIPPED_1 << m
        if trip[m, T_PEAK] > inv[I_TRIP_A]:
            status |= S_OVER_LIMIT_1 << m
    return status
