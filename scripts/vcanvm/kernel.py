"""Which installed Debian kernel the VM boots.

Chosen: the newest /boot/vmlinuz-VERSION whose modules directory has vcan.ko, can-gw.ko and the
9p/virtio modules. The host's running kernel is irrelevant (it has no CAN here).
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass

MODULES_ROOT = "/usr/lib/modules"


@dataclass(frozen=True)
class Kernel:
    version: str  # e.g. "6.1.0-58-amd64"
    image_path: str  # /boot/vmlinuz-VERSION

    @property
    def modules_dir(self) -> str:
        return os.path.join(MODULES_ROOT, self.version)


def _version_key(version: str) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"[.\-+~]", version))


def _has_modules(version: str, names: tuple[str, ...]) -> bool:
    base = os.path.join(MODULES_ROOT, version, "kernel")
    return all(glob.glob(f"{base}/**/{name}.ko*", recursive=True) for name in names)


REQUIRED_MODULES = ("vcan", "can-gw", "can-raw", "9p", "9pnet_virtio", "virtio_pci")


def find_kernel() -> Kernel:
    """The kernel to boot; raises RuntimeError when no installed kernel has the needed modules."""
    candidates = []
    for image in glob.glob("/boot/vmlinuz-*"):
        version = image[len("/boot/vmlinuz-") :]
        if os.path.isdir(os.path.join(MODULES_ROOT, version)) and _has_modules(version, REQUIRED_MODULES):
            candidates.append(Kernel(version, image))
    if not candidates:
        raise RuntimeError(
            "no installed kernel with the CAN and 9p modules (/boot/vmlinuz-* with "
            f"{', '.join(REQUIRED_MODULES)} under {MODULES_ROOT}); install linux-image-amd64"
        )
    return max(candidates, key=lambda k: _version_key(k.version))
