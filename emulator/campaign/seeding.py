"""What a seed changes: sensor noise (the plant's seeded sensor model) and a motor parameter spread.

Stated in one place (the report prints :func:`describe`):
- sensors: white current noise of ``CURRENT_NOISE_A`` (standard deviation per sample), ADC resolution
  ``CURRENT_LSB_A`` (a 12-bit converter over +-40 A: 80 A / 4096), an encoder of ``ENCODER_COUNTS`` counts
  per mechanical revolution (12-bit resolver); the noise sequence is the plant's, seeded by ``seed``;
- parameters: each motor's R, Ld = Lq, psi_f and J multiplied by an independent factor drawn uniformly
  from [1 - SPREAD, 1 + SPREAD] (numpy's default_rng(seed)), on top of the scenario's values (so e2's
  motor 1 keeps its 0.75 mismatch). The ECUs keep designing from the nominal motor: they do not know.
Seed 0 is not used: seeds are 1..N.
"""

from __future__ import annotations

from typing import Any

import numpy as np

CURRENT_NOISE_A = 0.1
CURRENT_LSB_A = 80.0 / 4096
ENCODER_COUNTS = 4096
SPREAD = 0.03
SPREAD_KEYS = ("R", "L", "psi_f", "J")


def describe() -> str:
    return (
        f"sensor noise {CURRENT_NOISE_A:g} A std per current sample, ADC step {CURRENT_LSB_A:.4f} A "
        f"(12 bit over +-40 A), encoder {ENCODER_COUNTS} counts/rev; motor parameter spread: R, L (Ld = Lq), "
        f"psi_f and J of each motor times an independent factor uniform in [{1 - SPREAD:g}, {1 + SPREAD:g}], "
        "drawn from numpy default_rng(seed); the ECUs design from the nominal motor and are not told"
    )


def seed_overrides(seed: int, resolved: dict[str, Any]) -> list[str]:
    """`--set` overrides for ``seed`` given the resolved scenario (its motor tables are the base)."""
    rng = np.random.default_rng(seed)
    out = [
        f"seed={int(seed)}",
        f"sensors.current_noise_a={CURRENT_NOISE_A!r}",
        f"sensors.current_lsb_a={CURRENT_LSB_A!r}",
        f"sensors.encoder_counts_per_rev={ENCODER_COUNTS}",
    ]
    for motor in ("motor1", "motor2"):
        base = resolved[motor]
        factors = dict(zip(SPREAD_KEYS, rng.uniform(1.0 - SPREAD, 1.0 + SPREAD, size=len(SPREAD_KEYS))))
        out.append(f"{motor}.R={float(base['R'] * factors['R'])!r}")
        out.append(f"{motor}.Ld={float(base['Ld'] * factors['L'])!r}")
        out.append(f"{motor}.Lq={float(base['Lq'] * factors['L'])!r}")
        out.append(f"{motor}.psi_f={float(base['psi_f'] * factors['psi_f'])!r}")
        out.append(f"{motor}.J={float(base['J'] * factors['J'])!r}")
    return out
