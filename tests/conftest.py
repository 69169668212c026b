"""Suite-wide settings. Under CI (CI=true) hypothesis runs derandomized, so a red CI run is reproducible
with the same command; locally every run explores new examples.

The SocketCAN group's inner run inside the test VM (SBW_HIL_SOCKETCAN_INNER=1, tests/socketcan) has no
hypothesis test and does not import hypothesis: over the VM's 9p root its import costs tens of seconds
(3.3 s on a loaded host, where the VM is about ten times slower)."""

from __future__ import annotations

import os

if os.environ.get("SBW_HIL_SOCKETCAN_INNER") != "1":
    from hypothesis import settings

    settings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        settings.load_profile("ci")
