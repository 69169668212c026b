"""The physical reason given with each claim's verdict (text only; the numbers are in the tables above it)."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from emulator.paper.claims import Claim

_SYNC = (
    "Physical reason: in our bench both motors are geared stiffly to one rack and get the same current "
    "demand, so their currents differ only through the seeds' parameter spread (+-3 % on R, L, psi_f, J) and "
    "e2's 0.75 mismatch; the sensor noise (0.1 A per sample) sets a floor of about 0.02 A on the steady "
    "mismatch. In e1 (no deliberate mismatch) there is nothing above that floor for any coupling to remove, "
    "and the peaks after a load step vary more from seed to seed than between couplings. The paper's 1.85 A "
    "mismatch after an identical load step on identical motors needs an asymmetry its text does not state. "
    "In e2 the 0.75 motor has a faster current loop than its nominal design, so the transient after a step "
    "differs between the motors; the coupling acts on that, mostly on the steady-state part."
)


def _range(c: Claim) -> str:
    """'a-b' of our means over the claim's comparisons (proposed and baseline), 3 decimals."""
    means = [
        m for cmp in c.comparisons for m in (cmp.ours_proposed.mean, cmp.ours_baseline.mean) if m is not None
    ]
    return f"{min(means):.3f}-{max(means):.3f}" if means else "n/a"


def _settling(c: Claim, single_rate: bool) -> str:
    common = (
        "Physical reason: after the fault the settling of the RMS current is set by the supervisor's load "
        "transfer (0.05 s along eq. 10) and the angle loop, which are the same for every current loop; all four "
        "laws have the same bandwidth target (fs/20 at their own sample rate fs), so none of them is slow by "
        "design (the paper's PI takes 1-1.4 s). "
    )
    if not single_rate:
        return common + (
            f"At the PWM-rate current loop every law's current follows its reference within a few PWM periods, "
            f"so the settling times of all four laws lie together (ours {_range(c)} s in these comparisons): "
            "what is left is the transfer and the angle loop, which no current law changes. The paper's 50-70 % "
            "needs a PI that is slow by design; the 1 kHz column of the sensitivity table shows how much of such "
            "a difference a slow (CAN-rate) loop makes."
        )
    return common + (
        "The differences come from the explicit super-twisting chattering at a 1 kHz loop rate (irms keeps "
        "leaving the 5 % band: SADE-STSMC's long, seed-dependent normal-motor settling) and from the integral "
        "recovery of the linear laws (PI, H-inf) after the slew (any run that lost the steering is flagged under "
        "its table). The implicit discretisation of the same laws settles in about 0.07 s: the form of the law "
        "matters, the SADE-tuned gains do not."
    )


def _peak(c: Claim, single_rate: bool) -> str:
    return (
        "Physical reason: the peak RMS currents are set by the torque the healthy motor must deliver (both "
        "10 N m loads stay on the shafts: 20 N m / 0.75 N m/A = 26.7 A amplitude, 18.9 A RMS) plus the angle "
        "loop's transient; the open switch removes one half-wave of one phase, which the current loops see as a "
        "bounded disturbance. No law of ours comes near the paper's 83-101 A PI peaks: a PI designed for the "
        "same bandwidth as the others, with anti-windup against the inverter limit, does not run away (the "
        "surge table below tries the paper-like PI without it). Where a law lost the steering (flags under "
        "Tables 4-5) its lower peak is a failure, not an improvement."
    )


def _chatter(c: Claim, single_rate: bool) -> str:
    if not single_rate:
        return (
            "Physical reason: SADE-STSMC is the explicit super-twisting law of STSMC with other (gamma, beta): "
            "the SADE-tuned gains for this sample period are larger than STSMC's stability floor, so its "
            "switching term moves the healthy motor's iq more from tick to tick (ours "
            f"{_range(c)} A over the laws compared), and the linear laws (PI, H-inf) move it least. At the "
            "PWM-rate loop neither gain set chatters in the paper's sense (a limit cycle of several A): the "
            "premise of the claim, an STSMC that still chatters, is absent here; at 1 kHz it is present (see "
            "the sensitivity table)."
        )
    return (
        "Physical reason: SADE-STSMC is the explicit super-twisting law of STSMC with other (gamma, beta). At a "
        "1 kHz loop rate the explicit discretisation chatters for any gains in the stability box; the SADE gains "
        "change its amplitude but do not remove it, and PI and H-inf (linear laws) do not chatter at all. The "
        "implicit discretisation (Brogliato et al.) is what cuts the chattering (see the 'faulted switch and "
        "STSMC discretisation' tables); the paper's claim needs either a much faster loop or that form."
    )


def _sync_reason(c: Claim, single_rate: bool) -> str:
    return _SYNC


_BY_CLAIM = {
    "A1": _sync_reason,
    "C1": _sync_reason,
    "C2": _sync_reason,
    "S1": _sync_reason,
    "A2": _settling,
    "A3": _settling,
    "A4": _settling,
    "C3": _peak,
    "C4": _chatter,
}


def reasons_for(results: list[dict]) -> dict[str, Callable[[Claim], str]]:
    """The reason of each claim for these results: the single-rate bench (current loop at the CAN rate)
    and the PWM-rate loop have different ones where the loop rate is the cause."""
    single_rate = is_single_rate(results)
    return {key: partial(reason, single_rate=single_rate) for key, reason in _BY_CLAIM.items()}


def is_single_rate(results: list[dict]) -> bool:
    """Whether every run of these results had its current loop at the CAN rate (one io period per tick)."""
    return all(
        r.get("current_loop_hz") and r.get("tick_s") and r["current_loop_hz"] * r["tick_s"] < 1.5
        for r in results
    )
