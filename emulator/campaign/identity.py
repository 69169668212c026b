"""The run id of a campaign run: a hash of its resolved scenario (every parameter, the seed).

The same scenario gives the same id on any machine and in any campaign, so a run that is already in
``DIR/runs/<run_id>/`` is never computed again; any change to any parameter gives another id.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

#: hex digits of the SHA-256 kept in the id (64 bits: no collision in any campaign we can run)
RUN_ID_HEX_DIGITS = 16


def run_id_of(resolved: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of the resolved scenario (sorted keys, repr floats), shortened."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:RUN_ID_HEX_DIGITS]
