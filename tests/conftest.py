"""Suite-wide settings. Under CI (CI=true) hypothesis runs derandomized, so a red CI run is reproducible
with the same command; locally every run explores new examples."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
