"""Which numerical kernels a short run's own process takes: compiled by numba, or plain Python.

Both give the same trace, bit for bit: the kernels' tests compare them, and trace.csv, can.log and
metrics.json had the same sha256 both ways, when this was written, for e1-e4 with all four current loops,
e4 with detected isolation, the demo at 1 and 20 kHz, both fault scenarios and e3 on the switching model
(0.1-0.6 s of each, their first faults included). Numba pays off only over enough plant substeps: a fresh process spends 0.35-0.39 s
on it (its import, the CPU target's set-up, the cached kernels' loads) before the first kernel runs, and
the plain kernels cost more per substep. Measured whole processes (`sbw-hil offline`, --no-figures,
compiled against SBW_PHYSICS_JIT=0): the 20 kHz demo 0.01 s 0.82 / 0.43 s wall, 0.1 s 0.97 / 0.81 s,
0.2 s 1.10 / 1.19 s (about 130 us more per substep); single-rate (1 kHz current loop) 0.2 s
0.84 / 0.64 s, 1 s 1.11 / 2.18 s (80 us); the switching model (e3) 0.01 s 0.78 / 0.69 s, 0.05 s
0.76 / 1.69 s (1.25 ms). So a run whose plain kernels would cost less than half numba's start-up more
takes them; `SBW_PHYSICS_JIT` set either way decides instead.
"""

from __future__ import annotations

import os
import sys

from emulator.scenario import Scenario

#: the environment switch of controllers._jit (0: plain Python, else numba when present)
JIT_ENV = "SBW_PHYSICS_JIT"
#: the modules whose functions the switch compiles (once imported, the choice is made)
KERNEL_MODULES = ("emulator.physics.kernels", "controllers.io_kernel")
#: numba's cost in a fresh process before the first compiled kernel runs, s
NUMBA_START_S = 0.35
#: what the plain-Python kernels cost more than the compiled ones per plant substep, s, by plant model
PLAIN_EXTRA_S_PER_SUBSTEP = {"averaged": 130e-6, "switching": 1.25e-3}


def plain_kernels_pay(scen: Scenario) -> bool:
    """True when the plain-Python kernels' extra cost over the run stays below half numba's start-up."""
    substeps = scen.duration_s / scen.plant.substep_s
    return substeps * PLAIN_EXTRA_S_PER_SUBSTEP[scen.plant.model] < NUMBA_START_S / 2


def choose_for_run(scen: Scenario) -> bool:
    """In a command's own process (never a caller's: the choice holds for the whole process), before a
    kernel module is imported: take the plain-Python kernels for the run when they pay and
    `SBW_PHYSICS_JIT` is not set (it is then set to 0, for this process and its children). True when
    the plain kernels were chosen."""
    if JIT_ENV in os.environ or any(name in sys.modules for name in KERNEL_MODULES):
        return False
    if not plain_kernels_pay(scen):
        return False
    os.environ[JIT_ENV] = "0"
    return True
