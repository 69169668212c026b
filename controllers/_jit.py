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
    return numba_decorator(module_name != REFERENCE_MODULE)


def numba_decorator(compiled: bool = True):
    """``numba.njit(cache=True, nogil=True, error_model="numpy")``, or the identity when ``compiled`` is
    False, ``SBW_PHYSICS_JIT=0`` is set or numba is absent (the plant's kernels use it too).

    error_model "numpy": a float division by zero gives inf / nan instead of raising ZeroDivisionError
    (numba's default, "python", would make it an internal error). The plant's finiteness check reports
    such a result as a divergence, one line (a scenario with R = 1e-250 ohm makes the dq step matrix
    singular at standstill); the ECU's kernels check their inputs finite and divide by nonzero
    constants. Finite results are bit-for-bit the same."""
    if not compiled or os.environ.get("SBW_PHYSICS_JIT", "1") == "0":
        return _identity
    try:
        import numba
    except ImportError:  # numba is an optional speed-up; the pure-Python kernels are the same code
        return _identity
    _numba_target_without_scipy()
    return numba.njit(cache=True, nogil=True, error_model="numpy")


def _numba_target_without_scipy() -> None:
    """Import `numba.np.arraymath` (numba's CPU target loads it at the first compile or cache load) with
    scipy.linalg blocked, so that its BLAS probe fails instead of importing scipy.linalg.

    The probe only matters to numba code that calls BLAS (`np.dot`, `np.linalg`): these kernels call
    none. Measured on this machine: the first kernel call of a fresh process 0.38 s -> 0.17-0.20 s of CPU
    (scipy.linalg and its LAPACK/BLAS extension modules are not loaded), the kernels' import 0.07 s
    longer (the numba module now loads there); scipy.linalg stays out of the node processes (scipy costs
    20+ s to import over 9p in the test VM). A process that has imported scipy.linalg or that numba
    module already is left as it is."""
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


def load_uncompiled(module: ModuleType, name: str) -> ModuleType:
    """``module``'s source loaded a second time as ``name`` (once per process): a kernel module whose
    decorator leaves ``name`` uncompiled is then its pure-Python reference."""
    loaded = sys.modules.get(name)
    if loaded is None:
        spec = importlib.util.spec_from_file_location(name, module.__file__)
        assert spec is not None and spec.loader is not None
        loaded = importlib.util.module_from_spec(spec)
        sys.modules[name] = loaded
        spec.loader.exec_module(loaded)
    return loaded


def reference_io_kernel() -> ModuleType:
    """The io kernel module as plain (uncompiled) Python, loaded once per process."""
    from controllers import io_kernel

    return load_uncompiled(io_kernel, REFERENCE_MODULE)
