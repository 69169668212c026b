"""The physical reason given with each claim's verdict (text only; the numbers are in the tables above it)."""

from __future__ import annotations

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


def _sync(c: Claim) -> str:
    return _SYNC


def _settling(c: Claim) -> str:
    return (
        "Physical reason: after the fault the settling of the RMS current is set by the supervisor's load "
        "transfer (0.05 s along eq. 10) and the angle loop, which are the same for every current loop; all four "
        "laws have the same bandwidth target (fs/20), so none of them is slow by design (the paper's PI takes "
        "1-1.4 s; ours about 0.3 s). The differences come from the explicit super-twisting chattering at our "
        "1 kHz loop rate (irms keeps leaving the 5 % band: SADE-STSMC's long, seed-dependent normal-motor "
        "settling) and from the integral recovery of the linear laws (PI, H-inf) after the slew (any run that "
        "lost the steering is flagged under its table). The implicit discretisation of the same laws settles in about 0.07 s: the form of the law "
        "matters, the SADE-tuned gains do not."
    )


def _peak(c: Claim) -> str:
    return (
        "Physical reason: the peak RMS currents are set by the torque the healthy motor must deliver (both "
        "10 N m loads stay on the shafts: 20 N m / 0.75 N m/A = 26.7 A amplitude, 18.9 A RMS) plus the angle "
        "loop's transient; the open switch removes one half-wave of one phase, which the current loops see as a "
        "bounded disturbance. No law of ours comes near the paper's 83-101 A PI peaks: a PI designed for the "
        "same bandwidth as the others, with anti-windup against the inverter limit, does not run away. Where a "
        "law lost the steering (flags under Tables 4-5) its lower peak is a failure, not an improvement."
    )


def _chatter(c: Claim) -> str:
    return (
        "Physical reason: SADE-STSMC is the explicit super-twisting law of STSMC with other (gamma, beta). At a "
        "1 kHz loop rate the explicit discretisation chatters for any gains in the stability box; the SADE gains "
        "change its amplitude but do not remove it, and PI and H-inf (linear laws) do not chatter at all. The "
        "implicit discretisation (Brogliato et al.) is what cuts the chattering (see the 'faulted switch and "
        "STSMC discretisation' tables); the paper's claim needs either a much faster loop or that form."
    )


REASONS = {
    "A1": _sync,
    "C1": _sync,
    "C2": _sync,
    "S1": _sync,
    "A2": _settling,
    "A3": _settling,
    "A4": _settling,
    "C3": _peak,
    "C4": _chatter,
}
