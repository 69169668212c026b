"""Field-oriented current control of one ECU for one tick: Clarke/Park, d and q loops, SVPWM.

Conventions: amplitude-invariant Clarke (``i_alpha = ia`` for a balanced set), Park with the d axis on
the rotor flux at electrical angle ``theta_e`` (rad): ``id = i_alpha cos + i_beta sin``,
``iq = -i_alpha sin + i_beta cos``.

Per tick (the compiled kernel :func:`controllers.io_kernel.foc_step`; plain Python without numba):
1. Clarke/Park of the sampled currents at the sampled angle.
2. Feedforward (the same for every law, ``decoupling=True``): ``vd_ff = -w_e Lq iq``,
   ``vq_ff = w_e (Ld id + psi_f)`` from the nominal motor.
3. Voltage limit, d priority: ``v_max = modulation_limit * vdc/sqrt(3)`` (SVPWM linear range); the d
   loop gets ``+-v_max``, the q loop what the circle leaves, ``sqrt(v_max^2 - vd^2)``. Each loop applies
   its own anti-windup against the limit it was given.
4. Angle advance for the one-sample computation delay plus half a tick of PWM averaging:
   ``theta = theta_e + 1.5 w_e ts`` (the voltage acts, on average, 1.5 ticks after the sample).
5. Inverse Park and SVPWM (min-max injection) to three duties in [0, 1].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import ModuleType
from typing import NamedTuple

from controllers import io_kernel
from controllers._jit import is_compiled, kernel_array
from controllers.current_loops.base import CurrentLoop
from controllers.current_loops.factory import make_current_loop
from controllers.current_loops.plant_model import MotorNominal
from controllers.svpwm import SQRT3

TWO_THIRDS = 2.0 / 3.0
INV_SQRT3 = 1.0 / SQRT3


def clarke(ia: float, ib: float, ic: float) -> tuple[float, float]:
    """Amplitude-invariant Clarke transform of three phase quantities."""
    return TWO_THIRDS * (ia - 0.5 * (ib + ic)), INV_SQRT3 * (ib - ic)


def inverse_clarke(x_alpha: float, x_beta: float) -> tuple[float, float, float]:
    """Phase quantities (zero sequence 0) from alpha-beta."""
    return (x_alpha, -0.5 * x_alpha + 0.5 * SQRT3 * x_beta, -0.5 * x_alpha - 0.5 * SQRT3 * x_beta)


def park(x_alpha: float, x_beta: float, theta_e: float) -> tuple[float, float]:
    """alpha-beta -> dq at electrical angle ``theta_e`` (rad)."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    return x_alpha * c + x_beta * s, -x_alpha * s + x_beta * c


def inverse_park(x_d: float, x_q: float, theta_e: float) -> tuple[float, float]:
    """dq -> alpha-beta at electrical angle ``theta_e`` (rad)."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    return x_d * c - x_q * s, x_d * s + x_q * c


def limit_dq_voltage(vd: float, vq: float, v_max: float) -> tuple[float, float]:
    """d-priority circle limit: clip vd to +-v_max, then vq to what is left of the circle."""
    vd = -v_max if vd < -v_max else v_max if vd > v_max else vd
    vq_max = math.sqrt(max(v_max * v_max - vd * vd, 0.0))
    vq = -vq_max if vq < -vq_max else vq_max if vq > vq_max else vq
    return vd, vq


@dataclass(frozen=True)
class FocConfig:
    """kind: "pi", "stsmc", "hinf" or "sade-stsmc" (both axes); tick_s: tick (s); vdc_v: DC link (V, the
    inverter's: no default here, the bench passes the scenario's `[inverter] vdc`);
    modulation_limit: fraction of the SVPWM linear range used; angle_advance_ticks: 1.5 (see module)."""

    kind: str
    motor: MotorNominal
    tick_s: float
    vdc_v: float
    decoupling: bool = True
    modulation_limit: float = 1.0
    angle_advance_ticks: float = 1.5
    stsmc_discretisation: str = "explicit"
    pi_anti_windup: bool = True  #: PI only: back-calculation anti-windup (False = the paper-like PI)
    pi_bandwidth_rad_s: float | None = None  #: PI only: closed-loop bandwidth, rad/s (None = common target)
    #: stsmc / sade-stsmc only: the super-twisting gains instead of the kind's own (None = the kind's)
    stsmc_gamma: float | None = None  #: A^0.5/s
    stsmc_beta: float | None = None  #: A/s^2


class FocOutput(NamedTuple):
    """Duties (0..1), the commanded dq voltages (V) and the measured dq currents (A) of this tick (a
    tuple: one is made per current sample, 20,000 a second per ECU at a 20 kHz current loop)."""

    duty_a: float
    duty_b: float
    duty_c: float
    vd: float
    vq: float
    id: float
    iq: float


class FocCurrentControl:
    """One ECU's current control; see the module docstring. The numerics are
    :func:`controllers.io_kernel.foc_step` on ``params`` (the constants and both laws' blocks) and
    ``state`` (both laws' state): the d and q law objects give their parameters, the FOC runs them on
    its own state."""

    def __init__(
        self,
        config: FocConfig,
        d_loop: CurrentLoop | None = None,
        q_loop: CurrentLoop | None = None,
        kernels: ModuleType = io_kernel,
    ) -> None:
        """``kernels``: the kernel module (default the compiled one; the tests pass the pure-Python
        reference, controllers._jit.reference_io_kernel())."""
        self.config = config
        self._k = k = kernels
        pairs = (("gamma", config.stsmc_gamma), ("beta", config.stsmc_beta))
        gains = {name: value for name, value in pairs if value is not None}

        def mk(axis):
            return make_current_loop(
                config.kind,
                axis,
                config.motor,
                config.tick_s,
                stsmc_discretisation=config.stsmc_discretisation,
                pi_anti_windup=config.pi_anti_windup,
                pi_bandwidth_rad_s=config.pi_bandwidth_rad_s,
                **gains,
            )

        self.d_loop = d_loop if d_loop is not None else mk("d")
        self.q_loop = q_loop if q_loop is not None else mk("q")
        self.vdc_v = config.vdc_v
        m = config.motor
        params = [0.0] * k.FOC_PARAMS_LEN
        params[k.FOC_FF_ON] = 1.0 if config.decoupling else 0.0
        params[k.FOC_LQ], params[k.FOC_LD], params[k.FOC_PSI] = m.lq_h, m.ld_h, m.psi_f_wb
        params[k.FOC_V_MAX] = config.modulation_limit * config.vdc_v * INV_SQRT3
        params[k.FOC_ADVANCE] = config.angle_advance_ticks
        params[k.FOC_TICK] = config.tick_s
        params[k.FOC_VDC] = config.vdc_v
        params[k.FOC_HALF] = 0.5
        params[k.FOC_D_LAW : k.FOC_D_LAW + k.LAW_BLOCK_LEN] = self.d_loop.kernel_block()
        params[k.FOC_Q_LAW : k.FOC_Q_LAW + k.LAW_BLOCK_LEN] = self.q_loop.kernel_block()
        self.params = kernel_array(k, params)
        self.state = kernel_array(k, [0.0] * k.FOC_STATE_LEN)

    def reset(self) -> None:
        self.state[:] = [0.0] * len(self.state)  # in place: a bound io sample function sees it

    def step(
        self,
        ia: float,
        ib: float,
        ic: float,
        theta_e: float,
        omega_e: float,
        iq_ref: float,
        id_ref: float = 0.0,
    ) -> FocOutput:
        """Currents (A), electrical angle (rad) and speed (rad/s) sampled at tick k -> duties for tick k+1."""
        return FocOutput(
            *self._k.foc_step(self.params, self.state, ia, ib, ic, theta_e, omega_e, iq_ref, id_ref)
        )

    def io_sample_function(self, detector=None):
        """The ECU's whole io sample in one call: ``f(ia, ib, ic, theta_e, omega_e, iq_ref, vdc, gates_on,
        fresh) -> (duty_a, duty_b, duty_c, fault code)`` (:func:`controllers.io_kernel.ecu_io_sample` on
        this FOC's arrays and those of ``detector``, a
        :class:`controllers.diagnosis.OpenSwitchDetector` or None). The arrays are bound, not copied:
        ``reset()`` of either object acts on what the function runs."""
        arrays = self.io_sample_arrays(detector)
        k = self._k
        if is_compiled(k):
            # load the compiled code (numba's on-disk cache) now, on copies: not in the first io period,
            # whose frame a lockstep peer waits for with a wall-clock timeout. The ECU passes floats and
            # bools only, so this is the one signature it runs.
            scratch = [array.copy() for array in arrays]
            k.ecu_io_sample(*scratch, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, float(self.vdc_v), True, True)
        return functools.partial(k.ecu_io_sample, *arrays)

    def io_sample_arrays(self, detector=None) -> tuple:
        """The five arrays :func:`controllers.io_kernel.ecu_io_sample` takes first, in its order: this FOC's
        parameters and state, then ``detector``'s parameters, state and window (stand-ins with the
        detector off when it is None); the objects' own arrays, not copies."""
        k = self._k
        if detector is None:
            dpar = kernel_array(k, [0.0] * k.DETECTOR_PARAMS_LEN)  # DP_ON = 0: no detector
            dst, win = kernel_array(k, [0.0]), kernel_array(k, [0.0])
        else:
            dpar, dst, win = detector.params, detector.state, detector.window
        return self.params, self.state, dpar, dst, win
