"""Read the SADE-tuned STSMC gains stored by ``controllers.tuning`` (`sbw-hil tune`) (plain json, no numpy)."""

from __future__ import annotations

import json
import math
from pathlib import Path

GAINS_FILE = Path(__file__).resolve().parent.parent / "data" / "sade_stsmc_gains.json"


def load_sade_gains(tick_s: float, discretisation: str, path: Path = GAINS_FILE) -> dict[str, float]:
    """{"gamma", "beta"} tuned for the stored ts nearest ``tick_s`` (log distance) and ``discretisation``."""
    entries = [
        e for e in json.loads(Path(path).read_text())["gains"] if e["discretisation"] == discretisation
    ]
    if not entries:
        raise ValueError(
            f"no SADE-tuned gains for the {discretisation} STSMC in {path}; run `sbw-hil tune --open-loop`"
        )
    best = min(entries, key=lambda e: abs(math.log(e["tick_s"] / tick_s)))
    return {"gamma": best["gamma"], "beta": best["beta"]}
