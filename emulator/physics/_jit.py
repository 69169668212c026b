"""How the numerical kernels are compiled: numba (``njit(cache=True)``) when available, plain Python else.

``emulator.physics.kernels`` decorates every function with :func:`kernel_decorator`. The same source file
loaded a second time by :func:`reference_kernels` is never compiled: that is the pure-Python reference path
the tests compare the compiled one against. ``SBW_PHYSICS_JIT=0`` in the environment disables numba for the
whole process (useful when debugging a kernel).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from types import ModuleType

REFERENCE_MODULE = "emulator.physics._kernels_reference"


def _identity(func):
    return func


def kernel_decorator(module_name: str):
    """The decorator the kernels module applies to each of its functions."""
    if module_name == REFERENCE_MODULE or os.environ.get("SBW_PHYSICS_JIT", "1") == "0":
        return _identity
    try:
        import numba
    except ImportError:  # numba is an optional speed-up; the pure-Python kernels are the same code
        return _identity
    _numba_target_without_scipy()
    # error_model "numpy": a float division by zero gives inf / nan as in the pure-Python reference (numpy
    # floats), which the plant's finiteness check then reports as a divergence, one line; numba's default
    # ("python") raises ZeroDivisionError instead, an internal error (a scenario with R = 1e-250 ohm makes
    # the dq step matrix singular at standstill). Finite results are bit-for-bit the same.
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


def reference_kernels() -> ModuleType:
    """The kernels module as plain (uncompiled) Python, loaded once per process."""
    module = sys.modules.get(REFERENCE_MODULE)
    if module is None:
        from emulator.physics import kernels

        spec = importlib.util.spec_from_file_location(REFERENCE_MODULE, kernels.__file__)
        module = importlib.util.module_from_spec(spec)
        sys.modules[REFERENCE_MODULE] = module
        spec.loader.exec_module(module)
    return module


def is_compiled(module: ModuleType) -> bool:
    """True when the module's kernels are numba dispatchers."""
    return hasattr(module.advance, "py_func")
