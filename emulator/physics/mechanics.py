"""The linear part of the drive train and its exact zero-order-hold discretisation.

State ``x = [theta_m1, omega_m1, theta_m2, omega_m2, X_r, V_r]`` (rad, rad/s at the motor shafts; m, m/s of
the rack), inputs ``u = [T_e1 - T_ext1, T_e2 - T_ext2, F_nl]`` (N m, N m, N).

* motors (paper eq. 6-7): ``J_i dw_i/dt = u_i - B_i w_i - T_gi`` with the gear torque
  ``T_gi = K_mi (theta_mi - G X_r / r_p) + c_mi (w_i - G V_r / r_p)``; the damper ``c_mi`` is an addition
  to eq. 7 (real gears dissipate; without it the anti-phase mode of the two rotors rings undamped at
  sqrt(K/J)), 0 restores the paper's equation.
* rack and front wheels (paper eqs. 8-9) with rigid tie rods, ``delta_f = X_r / r_L``: eliminating the
  kingpin torque ``T_kp`` gives ``M_eff dV/dt = (G/r_p)(T_g1 + T_g2) - B_eff V - F_nl`` with
  ``M_eff = M_r + 2 J_fw / r_L^2``, ``B_eff = B_r + 2 B_fw / r_L^2``; ``F_nl`` holds the smooth Coulomb
  friction of rack and kingpins and the aligning moment (see ``kernels.rack_force``).
* a gear backlash (``MechanicsParams.backlash_m1_rad`` / ``backlash_m2_rad``, default none) is not in these
  matrices: the kernel adds what the linear spring and damper over-count inside the dead band as a held
  input (``kernels.backlash_correction``).

The gear springs make the system stiff (the light rack between two stiff gears gives an overdamped mode with
|lambda| ~ 1.2e4 1/s, and the anti-phase rotor mode rings at sqrt(K/J) = 447 rad/s); the exact
discretisation ``x+ = Ad x + Bd u`` is unconditionally stable and exact for inputs held over the substep.
The matrix exponential is computed here with numpy only (scaling and squaring with a Taylor series), so the
plant never imports scipy; the tests check it against ``scipy.linalg.expm``.
"""

from __future__ import annotations

import numpy as np

from emulator.physics.parameters import MechanicsParams, MotorParams


def continuous_matrices(motor1: MotorParams, motor2: MotorParams, mech: MechanicsParams):
    """(A, B) of the linear drive train, x' = A x + B u."""
    n = mech.G / mech.r_p
    m_eff = mech.M_r + 2.0 * mech.J_fw / mech.r_L**2
    b_eff = mech.B_r + 2.0 * mech.B_fw / mech.r_L**2
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    for i, (motor, k, c) in enumerate(((motor1, mech.K_m1, mech.c_m1), (motor2, mech.K_m2, mech.c_m2))):
        th, om = 2 * i, 2 * i + 1
        A[th, om] = 1.0
        A[om, th] = -k / motor.J
        A[om, om] = -(motor.B + c) / motor.J
        A[om, 4] = k * n / motor.J
        A[om, 5] = c * n / motor.J
        B[om, i] = 1.0 / motor.J
        A[5, th] += n * k / m_eff
        A[5, om] += n * c / m_eff
        A[5, 4] -= n * n * k / m_eff
        A[5, 5] -= n * n * c / m_eff
    A[4, 5] = 1.0
    A[5, 5] -= b_eff / m_eff
    B[5, 2] = -1.0 / m_eff
    return A, B


def expm(matrix: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with an 18-term Taylor series (relative error ~1e-14
    for the well-scaled matrices used here)."""
    matrix = np.asarray(matrix, dtype=float)
    norm = np.linalg.norm(matrix, 1)
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    scaled = matrix / 2.0**squarings
    result = np.eye(matrix.shape[0])
    term = np.eye(matrix.shape[0])
    for k in range(1, 19):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def discretise(A: np.ndarray, B: np.ndarray, h: float):
    """Exact zero-order-hold discretisation: (Ad, Bd) = blocks of expm([[A, B], [0, 0]] h)."""
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A
    aug[:n, n:] = B
    aug *= h
    if not np.all(np.isfinite(aug)):  # e.g. a stiffness over an inertia of 1e-303 kg m^2
        raise ValueError("the mechanics cannot be discretised: a rate in its state matrix is not finite")
    ex = expm(aug)
    if not np.all(np.isfinite(ex)):
        raise ValueError("the mechanics cannot be discretised: its transition matrix overflows")
    return np.ascontiguousarray(ex[:n, :n]), np.ascontiguousarray(ex[:n, n:])
