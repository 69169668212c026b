"""H-infinity current loop: stored mixed-sensitivity designs, discretised at run time in plain Python.

The synthesis (python-control + slycot, :mod:`controllers.current_loops.hinf_design`, run by
``scripts/synth_hinf.py``) stores, for a grid of sample times, the *reduced continuous-time* controller
``K(s) = num_s/den_s`` (V/A) in ``controllers/data/hinf_current_loop.json``. Here it is discretised with
Tustin prewarped at the bandwidth target, so the bench never imports control, slycot or scipy.

* For a ts off the grid the design of the nearest grid ts (log distance; the grid ratio is about 1.26,
  so the design delay is at most 12 % off) is discretised at the actual ts; tests check stability and
  margins there too.
* Anti-windup: conditional integration generalised to the whole controller state: while the voltage
  limit bites *and the error pushes further into it* the state is frozen (the reduced controller holds an
  exact integrator, which is what winds up; freezing its companions keeps the state consistent). An error
  of the other sign always advances the state, so the loop can leave the limit: freezing in both
  directions locked the state at the limit in the bench (a back-EMF-saturated slew never recovered).
* Feedforward: the FOC's decoupling/back-EMF feedforward is added like for every law; the design
  model additionally has the back-EMF/load disturbance at the plant input (not delayed), which gives the
  controller its extra lead/lag dynamics beyond a PI.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from controllers.current_loops.base import KernelLoop, law_block
from controllers.current_loops.linear_discrete import DiscreteStateSpace, poly_eval, tustin
from controllers.current_loops.plant_model import AxisPlant
from controllers.design_targets import check_sample_time, current_loop_bandwidth_rad_s

DATA_FILE = Path(__file__).resolve().parent.parent / "data" / "hinf_current_loop.json"


@dataclass(frozen=True)
class HinfDesign:
    """One stored design: continuous controller for the axis plant (r_ohm, l_h) at sample time tick_s."""

    tick_s: float
    num_s: tuple[float, ...]
    den_s: tuple[float, ...]
    gamma: float
    r_ohm: float
    l_h: float

    def discretise(self, tick_s: float) -> tuple[list[float], list[float]]:
        """Tustin at ``tick_s``, prewarped at the bandwidth target of ``tick_s``."""
        return tustin(list(self.num_s), list(self.den_s), tick_s, current_loop_bandwidth_rad_s(tick_s))


def load_designs(path: Path = DATA_FILE) -> list[HinfDesign]:
    data = json.loads(Path(path).read_text())
    plant = data["plant"]
    return [
        HinfDesign(
            tick_s=d["tick_s"],
            num_s=tuple(d["num_s"]),
            den_s=tuple(d["den_s"]),
            gamma=d["gamma"],
            r_ohm=plant["r_ohm"],
            l_h=plant["l_h"],
        )
        for d in data["designs"]
    ]


def nearest_design(designs: list[HinfDesign], plant: AxisPlant, tick_s: float) -> HinfDesign:
    """The design for ``plant`` whose ts is nearest ``tick_s`` in log scale; ValueError if the plant differs."""
    check_sample_time(tick_s)
    ok = [
        d
        for d in designs
        if math.isclose(d.r_ohm, plant.r_ohm, rel_tol=1e-6) and math.isclose(d.l_h, plant.l_h, rel_tol=1e-6)
    ]
    if not ok:
        raise ValueError(
            f"no stored H-infinity design for R={plant.r_ohm} ohm, L={plant.l_h} H; run "
            f"scripts/synth_hinf.py --r-ohm {plant.r_ohm} --l-h {plant.l_h}"
        )
    return min(ok, key=lambda d: abs(math.log(d.tick_s / tick_s)))


def discrete_loop_gain(
    num_z: list[float], den_z: list[float], plant: AxisPlant, tick_s: float, w_rad_s: float
) -> complex:
    """``K(z) P(z)`` at ``z = exp(j w ts)`` with the bench's plant ``P = b / (z (z - a))`` (delay included)."""
    disc = plant.discrete(tick_s)
    z = complex(math.cos(w_rad_s * tick_s), math.sin(w_rad_s * tick_s))
    return poly_eval(num_z, z) / poly_eval(den_z, z) * disc.b_a_per_v / (z * (z - disc.a))


class HinfCurrentLoop(KernelLoop):
    """Linear controller ``u = K(z) e`` (plus feedforward) with state-freezing anti-windup."""

    def __init__(
        self, num_z: list[float], den_z: list[float], tick_s: float, design: HinfDesign | None = None
    ) -> None:
        self.tick_s = tick_s
        self.design = design
        self._ss = DiscreteStateSpace(num_z, den_z)
        self._init_kernel()

    @classmethod
    def from_stored(cls, plant: AxisPlant, tick_s: float, path: Path = DATA_FILE) -> HinfCurrentLoop:
        design = nearest_design(load_designs(path), plant, tick_s)
        num_z, den_z = design.discretise(tick_s)
        return cls(num_z, den_z, tick_s, design)

    def kernel_block(self) -> list[float]:
        """[kind, order n, d, b[0..n-1], a[0..n-1]] of the DF-II-transposed realisation; state: x[0..n-1].
        The state advances unless the limit bites and the error pushes further into it."""
        from controllers.io_kernel import HINF_MAX_ORDER, KIND_HINF

        ss = self._ss
        if ss.order > HINF_MAX_ORDER:
            raise ValueError(f"H-infinity controller of order {ss.order}; the kernel holds {HINF_MAX_ORDER}")
        return law_block(KIND_HINF, [float(ss.order), ss.d, *ss.b, *ss.a])
