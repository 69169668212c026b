"""How the numerical kernels are compiled: numba (``njit(cache=True)``) when available, plain Python else.

``emulator.physics.kernels`` decorates every function with :func:`kernel_decorator`. The same source file
loaded a second time by :func:`reference_kernels` is never compiled: that is the pure-Python reference path
the tests compare the compiled one against. ``SBW_PHYSICS_JIT=0`` in the environment disables numba for the
whole process (useful when debugging a kernel).
"""

from __future__ import annotations

from types import ModuleType

from controllers._jit import load_uncompiled, numba_decorator

REFERENCE_MODULE = "emulator.physics._kernels_reference"


def kernel_decorator(module_name: str):
    """The decorator the kernels module applies to each of its functions (the ECU's kernels share it:
    controllers/_jit.py, with the reasons for its numba options and the scipy.linalg guard)."""
    return numba_decorator(module_name != REFERENCE_MODULE)


def reference_kernels() -> ModuleType:
    """The kernels module as plain (uncompiled) Python, loaded once per process."""
    from emulator.physics import kernels

    return load_uncompiled(kernels, REFERENCE_MODULE)


def is_compiled(module: ModuleType) -> bool:
    """True when the module's kernels are numba dispatchers."""
    return hasattr(module.advance, "py_func")
