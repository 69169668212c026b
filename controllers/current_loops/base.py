"""What every current law offers the FOC: one axis, one tick, plain floats."""

from __future__ import annotations

from abc import ABC, abstractmethod


class CurrentLoop(ABC):
    """One axis current loop with a fixed sample time.

    ``step(i_ref_a, i_meas_a, v_ff_v, v_limit_v)`` takes the reference and the current sampled at tick k
    (A), the feedforward voltage the FOC adds (V: decoupling and back-EMF, the same for every law) and
    the voltage available on this axis at this tick (V, > 0). It returns the total axis voltage command
    (V), ``v_ff_v`` included, inside ``[-v_limit_v, v_limit_v]``; the bench applies it during tick k+1.
    Every law handles the limit with its own anti-windup and remembers what it actually commanded.
    """

    tick_s: float

    @abstractmethod
    def reset(self) -> None:
        """Forget all internal state (integrators, memories of past commands)."""

    @abstractmethod
    def step(self, i_ref_a: float, i_meas_a: float, v_ff_v: float, v_limit_v: float) -> float:
        """One tick; see the class docstring."""

    @abstractmethod
    def kernel_block(self) -> list[float]:
        """The law's parameter block for :func:`controllers.io_kernel.law_step` (LAW_BLOCK_LEN floats):
        what the FOC's compiled sample runs; the law's own ``step`` runs the same kernel."""


class KernelLoop(CurrentLoop):
    """A law whose ``step`` is :func:`controllers.io_kernel.law_step` on its own parameter block and state
    (both kernel arrays: numpy when compiled, Python floats else)."""

    def _init_kernel(self) -> None:
        from controllers import io_kernel
        from controllers._jit import kernel_array

        self._kernels = io_kernel
        self._block = kernel_array(io_kernel, self.kernel_block())
        self._state = kernel_array(io_kernel, [0.0] * io_kernel.LAW_STATE_LEN)

    def reset(self) -> None:
        self._state[:] = [0.0] * len(self._state)

    def step(self, i_ref_a: float, i_meas_a: float, v_ff_v: float, v_limit_v: float) -> float:
        return self._kernels.law_step(
            self._block, 0, self._state, 0, 0.5, i_ref_a, i_meas_a, v_ff_v, v_limit_v
        )


def law_block(kind: float, values: list[float]) -> list[float]:
    """A parameter block: the kind code, then ``values``, zero-padded to the kernel's block length."""
    from controllers.io_kernel import LAW_BLOCK_LEN

    block = [kind, *values]
    if len(block) > LAW_BLOCK_LEN:
        raise ValueError(f"a law needs {len(block)} parameters, the kernel holds {LAW_BLOCK_LEN}")
    return block + [0.0] * (LAW_BLOCK_LEN - len(block))


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` limited to ``[lo, hi]`` (plain floats)."""
    return lo if x < lo else hi if x > hi else x
