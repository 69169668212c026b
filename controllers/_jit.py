"""How the controllers' per-sample kernels are compiled: numba ``njit(cache=True)`` when available, plain
Python else; the same switch as the plant's kernels (``SBW_PHYSICS_JIT=0`` disables numba).

:mod:`controllers.io_kernel` decorates each function with :func:`kernel_decorator`. The compiled kernels
take their parameters and state as float64 numpy arrays; the pure-Python ones as lists of Python floats
(:func:`kernel_array` makes the right one), so that both do the same float arithmetic on Python or
machine doubles, bit for bit. :func:`reference_io_kernel` loads the same source a second time, never
compiled: the pure-Python reference the tests compare the compiled kernels with.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from types import ModuleType

REFERENCE_MODULE = "controllers._io_kernel_reference"


def _identity(func):
    return func


def kernel_decorator(module_name: str):
    """The decorator the kernel module applies to each of its functions."""
    if module_name == REFERENCE_MODULE or os.environ.get("SBW_PHYSICS_JIT", "1") == "0":
        return _identity
    try:
        import numba
    except ImportError:  # numba is an optional speed-up; the pure-Python kernels are the same code
        return _identity
    _numba_target_without_scipy()
    # error_model "numpy": a float division by zero gives inf / nan as in Python floats would not (they
    # raise); the kernels' inputs are checked finite and their divisors are nonzero constants, so this
    # only keeps numba from adding a zero test to every division.
    return numba.njit(cache=True, nogil=True, error_model="numpy")


def _numba_target_without_scipy() -> None:
    """Load numba's array-math module with scipy.linalg blocked: its BLAS probe would import scipy.linalg
    into the ECU process (the kernels call no BLAS). The plant's kernels do the same (see
    emulator/physics/_jit.py, which measured 0.38 s -> 0.17-0.20 s for the first kernel call)."""
    if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None  # type: ignore[assignment]  # `import scipy.linalg` -> ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    except ImportError:  # pragma: no cover - a numba without that module: nothing to do
        pass
    finally:
        if "scipy.linalg" in sys.modules and sys.modules["scipy.linalg"] is None:
            del sys.modules["scipy.linalg"]


def is_compiled(module: ModuleType) -> bool:
    """True when the module's kernels are numba dispatchers."""
    return hasattr(module.ecu_io_sample, "py_func")


def kernel_array(module: ModuleType, values) -> list[float]:
    """Parameters or state for ``module``'s kernels: a float64 array for compiled kernels, else a list of
    Python floats (pure-Python arithmetic on numpy scalars would differ: numpy divides complex numbers
    another way than Python)."""
    if is_compiled(module):
        import numpy as np

        return np.array(values, dtype=np.float64)  # type: ignore[return-value]
    return [float(v) for v in values]


def reference_io_kernel() -> ModuleType:
    """The io kernel module as plain (uncompiled) Python, loaded once per process."""
    module = sys.modules.get(REFERENCE_MODULE)
    if module is None:
        from controllers import io_kernel

        spec = importlib.util.spec_from_file_location(REFERENCE_MODULE, io_kernel.__file__)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[REFERENCE_MODULE] = module
        spec.loader.exec_module(module)
    return module
