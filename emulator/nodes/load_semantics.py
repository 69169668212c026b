"""The paper's load semantics: at a gate fault the external loads themselves move along eq. 10.

Our bench keeps each external load on its motor's shaft (it is carried through the gears and the rack) and
lets the supervisor move the *current demand*. The paper instead sets the faulty motor's load to 0 and the
healthy one's to the sum (10 + 10 = 20 N m) along its logarithmic schedule. :class:`PaperLoadTransfer`
does that to the scenario's load profile (`load_semantics = "paper"`): from the first gate fault on, with
the supervisor's `transfer_steps` and `transfer_duration_s`, the faulty motor gets its share of the sum of
both profile loads and the healthy one the rest. Before any gate fault it is the profile unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

from controllers.load_transfer import LoadTransfer


class PaperLoadTransfer:
    """``(t_s) -> (load on motor 1, load on motor 2)`` in N m; :meth:`note_gate_fault` starts the transfer."""

    def __init__(self, profile: Callable[[float], tuple[float, float]], duration_s: float, n_steps: int):
        self._profile = profile
        self._duration_s = duration_s
        self._n_steps = n_steps
        self._faulty: int | None = None
        self._transfer: LoadTransfer | None = None

    def note_gate_fault(self, motor: int, t_s: float) -> None:
        """A gate fault on motor 1|2 took effect at t_s; only the first one moves the loads."""
        if self._transfer is None:
            self._faulty = motor
            self._transfer = LoadTransfer(start_s=t_s, duration_s=self._duration_s, n_steps=self._n_steps)

    def __call__(self, t_s: float) -> tuple[float, float]:
        t1, t2 = self._profile(t_s)
        if self._transfer is None:
            return t1, t2
        _, faulty_share, _ = self._transfer.at(t_s)
        total = t1 + t2
        faulty = faulty_share * total
        return (faulty, total - faulty) if self._faulty == 1 else (total - faulty, faulty)
