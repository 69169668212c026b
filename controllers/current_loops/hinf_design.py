"""Design time only: mixed-sensitivity H-infinity synthesis of the current loop (python-control + slycot).

Imported by ``scripts/synth_hinf.py`` and the tests, never by a bench node (control/slycot/numpy are
imported inside the functions).

Generalised plant (inputs r, d, u; outputs z1, z2, y):
    i = G0 (D u - Wd d),  G0 = 1/(L s + R),  D = Pade(1.5 ts) (computation delay + ZOH), Wd = wd
    e = r - i;  z1 = W1 e;  z2 = W2 u;  y = e
so the design sees both the reference (S) and the undelayed input disturbance (S G0: back-EMF error,
load and open-phase disturbance), which is what makes it more than a PI. Weights:
    W1 = (s/M + wc) / (s + A wc)      |S| < 1/|W1|: peak M = 2, low-frequency |S| -> A = 1e-4
    W2 = k0 (1 + s/wc) / (1 + s/(100 wc))   effort penalty rising above the bandwidth (roll-off)
wc = scale * wb; ``scale`` is bisected so that the *measured* -3 dB bandwidth of the discrete closed loop
(Tustin controller on the exact ZOH plant with its one-sample delay) equals the common target wb.
Reduction: poles and zeros faster than 20/ts (far beyond Nyquist; the spurious fast pole of hinfsyn) are
removed with their DC gain kept, and the near-integrator pole (|p| < 0.01 wb, from A) is set to 0 so
that the reduced controller has exact integral action.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from controllers.current_loops.hinf import discrete_loop_gain
from controllers.current_loops.linear_discrete import tustin
from controllers.current_loops.plant_model import AxisPlant
from controllers.design_targets import current_loop_bandwidth_rad_s


@dataclass(frozen=True)
class HinfWeights:
    peak_sensitivity: float = 2.0
    low_freq_sensitivity: float = 1e-4
    effort_weight_a_per_v: float = 0.05
    disturbance_weight: float = 1.0
    pade_order: int = 1
    delay_samples: float = 1.5


def synthesize(plant: AxisPlant, tick_s: float, scale: float, weights: HinfWeights = HinfWeights()):
    """hinfsyn on the generalised plant; returns (K as control.StateSpace, achieved gamma)."""
    import control as ct

    w = weights
    wc = scale * current_loop_bandwidth_rad_s(tick_s)
    pnum, pden = ct.pade(w.delay_samples * tick_s, w.pade_order)
    blocks = [
        ct.ss(ct.tf([1.0], [plant.l_h, plant.r_ohm]), inputs="vin", outputs="i", name="G0"),
        ct.ss(ct.tf(pnum, pden), inputs="u", outputs="ud", name="D"),
        ct.summing_junction(inputs=["ud", "-dw"], output="vin", name="sum_in"),
        ct.ss(ct.tf([w.disturbance_weight], [1.0]), inputs="d", outputs="dw", name="Wd"),
        ct.summing_junction(inputs=["r", "-i"], output="e", name="sum_e"),
        ct.ss(
            ct.tf([1.0 / w.peak_sensitivity, wc], [1.0, w.low_freq_sensitivity * wc]),
            inputs="e",
            outputs="z1",
            name="W1",
        ),
        ct.ss(
            ct.tf([w.effort_weight_a_per_v / wc, w.effort_weight_a_per_v], [1.0 / (100.0 * wc), 1.0]),
            inputs="u",
            outputs="z2",
            name="W2",
        ),
    ]
    gen = ct.interconnect(blocks, inputs=["r", "d", "u"], outputs=["z1", "z2", "e"])
    k, _cl, gamma, _rcond = ct.hinfsyn(gen, 1, 1)
    return k, float(gamma)


def reduce_controller(k, tick_s: float) -> tuple[list[float], list[float]]:
    """Remove spurious fast poles/zeros (DC gain kept) and make the slowest pole an exact integrator."""
    import control as ct
    import numpy as np

    tf = ct.tf(k)
    num = np.atleast_1d(np.squeeze(tf.num[0][0]))
    den = np.atleast_1d(np.squeeze(tf.den[0][0]))
    zeros, poles = np.roots(num), np.roots(den)
    gain = num[np.flatnonzero(num)[0]] / den[0]
    fast = 20.0 / tick_s
    wb = current_loop_bandwidth_rad_s(tick_s)
    for z in zeros[np.abs(zeros) > fast]:
        gain *= -z  # (s - z) ~ -z at low frequency
    for p in poles[np.abs(poles) > fast]:
        gain /= -p
    zeros = zeros[np.abs(zeros) <= fast]
    poles = poles[np.abs(poles) <= fast]
    slow = np.argmin(np.abs(poles))
    if abs(poles[slow]) > 0.01 * wb:
        raise RuntimeError("H-inf controller has no near-integrator pole; check the weights")
    poles[slow] = 0.0
    num_r = np.real_if_close(gain * np.poly(zeros)).real
    den_r = np.real_if_close(np.poly(poles)).real
    if len(num_r) > len(den_r):
        raise RuntimeError("reduced H-inf controller is improper")
    return [float(x) for x in num_r], [float(x) for x in den_r]


def discrete_margins(num_s, den_s, plant: AxisPlant, tick_s: float, n_points: int = 20000) -> dict:
    """Measured -3 dB closed-loop bandwidth (rad/s), gain margin (dB) and phase margin (deg) of the
    discrete loop; also the controller's discrete poles' largest magnitude and the peak |S|, |T|."""
    import numpy as np

    num_z, den_z = tustin(list(num_s), list(den_s), tick_s, current_loop_bandwidth_rad_s(tick_s))
    w = np.logspace(math.log10(1.0), math.log10(math.pi / tick_s * 0.9999), n_points)
    lg = np.array([discrete_loop_gain(num_z, den_z, plant, tick_s, wi) for wi in w])
    t = lg / (1.0 + lg)
    s = 1.0 / (1.0 + lg)
    below = np.flatnonzero(np.abs(t) < 1.0 / math.sqrt(2.0))
    bw = float(w[below[0]]) if below.size else float("inf")
    mag = np.abs(lg)
    phase = np.unwrap(np.angle(lg))
    cross = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    pm = float(180.0 + np.degrees(phase[cross[0]])) if cross.size else float("inf")
    sign_changes = np.flatnonzero(np.diff(np.sign(np.mod(phase + math.pi, 2 * math.pi) - math.pi)) != 0)
    pc = [
        i for i in sign_changes if abs(abs(np.mod(phase[i] + math.pi, 2 * math.pi) - math.pi) - math.pi) < 0.2
    ]
    gm = float(-20.0 * np.log10(mag[pc[0]])) if pc else float("inf")
    # closed-loop stability from the characteristic polynomial den_K * z (z - a) + num_K * b
    disc = plant.discrete(tick_s)
    char = np.polyadd(np.polymul(den_z, [1.0, -disc.a, 0.0]), np.polymul(num_z, [disc.b_a_per_v]))
    return {
        "bandwidth_rad_s": bw,
        "gain_margin_db": gm,
        "phase_margin_deg": pm,
        "peak_sensitivity": float(np.abs(s).max()),
        "peak_complementary": float(np.abs(t).max()),
        "closed_loop_pole_radius": float(np.abs(np.roots(char)).max()),
        "controller_pole_radius": float(np.abs(np.roots(den_z)).max()),
    }


def design_for_ts(
    plant: AxisPlant, tick_s: float, weights: HinfWeights = HinfWeights(), tol: float = 0.02
) -> dict:
    """Find the weight scale whose measured discrete bandwidth equals the target; return a record.

    The bandwidth is not monotonic in the scale everywhere (hinfsyn's optimum switches branch), so: a
    coarse log scan over [0.2, 1.0], then bisection inside the first bracket around the target.
    """
    wb = current_loop_bandwidth_rad_s(tick_s)

    def attempt(scale: float) -> dict:
        k, gamma = synthesize(plant, tick_s, scale, weights)
        num_s, den_s = reduce_controller(k, tick_s)
        m = discrete_margins(num_s, den_s, plant, tick_s)
        ok = m["closed_loop_pole_radius"] < 1.0
        return {
            "tick_s": tick_s,
            "num_s": num_s,
            "den_s": den_s,
            "gamma": gamma,
            "weight_scale": scale,
            "target_bandwidth_rad_s": wb,
            "order_full": int(k.nstates),
            **m,
            "_err": (m["bandwidth_rad_s"] / wb - 1.0) if ok else math.inf,
        }

    scan = [attempt(0.2 * 5.0 ** (i / 11)) for i in range(12)]
    tried = list(scan)
    for lo, hi in zip(scan, scan[1:]):
        if math.isfinite(lo["_err"]) and math.isfinite(hi["_err"]) and lo["_err"] <= 0.0 <= hi["_err"]:
            for _ in range(12):
                mid = attempt(math.sqrt(lo["weight_scale"] * hi["weight_scale"]))
                tried.append(mid)
                if abs(mid["_err"]) < tol:
                    break
                if mid["_err"] < 0.0:
                    lo = mid
                else:
                    hi = mid
            break
    best = min(tried, key=lambda r: abs(r["_err"]))
    if abs(best["_err"]) > 2.5 * tol:
        raise RuntimeError(f"no stable H-inf design within {2.5 * tol:.0%} of the bandwidth at ts={tick_s}")
    best.pop("_err")
    return best


def weights_dict(weights: HinfWeights) -> dict:
    return asdict(weights)
