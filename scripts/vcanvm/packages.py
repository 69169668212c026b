"""The Debian packages vcan-vm needs, and installing the missing ones with apt-get.

Each package is identified by a file it installs, so the check costs no dpkg query. A kernel counts
as present when some /boot/vmlinuz-VERSION has /usr/lib/modules/VERSION/.../vcan.ko (the host may
run another kernel; only the installed Debian image matters).
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Requirement:
    """One Debian package and how to tell that it is installed."""

    package: str
    present: Callable[[], bool]


def _has_command(name: str) -> bool:
    return shutil.which(name, path="/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin") is not None


def _has_can_kernel() -> bool:
    for image in glob.glob("/boot/vmlinuz-*"):
        version = image[len("/boot/vmlinuz-") :]
        if glob.glob(f"/usr/lib/modules/{version}/kernel/drivers/net/can/vcan.ko*"):
            return True
    return False


REQUIREMENTS: tuple[Requirement, ...] = (
    Requirement("qemu-system-x86", lambda: _has_command("qemu-system-x86_64")),
    Requirement("linux-image-amd64", _has_can_kernel),
    Requirement("busybox-static", lambda: os.path.exists("/bin/busybox")),
    Requirement("can-utils", lambda: _has_command("candump") and _has_command("cangw")),
    Requirement("kmod", lambda: _has_command("modprobe")),
    Requirement("cpio", lambda: _has_command("cpio")),
    Requirement("iproute2", lambda: _has_command("ip") and _has_command("tc")),
)


def missing_packages() -> list[str]:
    """Names of the Debian packages that are needed and not installed."""
    return [req.package for req in REQUIREMENTS if not req.present()]


def install_hint(packages: list[str]) -> str:
    return "apt-get update && apt-get install -y --no-install-recommends " + " ".join(packages)


def can_install() -> tuple[bool, str]:
    """Whether this process could install packages itself (root and apt-get), with the reason if not."""
    if os.geteuid() != 0:
        return False, "not root"
    if not _has_command("apt-get"):
        return False, "no apt-get (not a Debian-like system)"
    return True, ""


def ensure_installed(log=sys.stderr) -> None:
    """Install the missing packages (one `apt-get update`, one `apt-get install`).

    Raises RuntimeError with one line saying what is missing and how to install it when that is
    not possible or apt-get fails.
    """
    missing = missing_packages()
    if not missing:
        return
    able, why = can_install()
    if not able:
        raise RuntimeError(
            f"missing Debian packages {' '.join(missing)} ({why}); install them with: {install_hint(missing)}"
        )
    log.write(f"vcan-vm: installing {' '.join(missing)} (apt-get, once)\n")
    log.flush()
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    for argv in (["apt-get", "update"], ["apt-get", "install", "-y", "--no-install-recommends", *missing]):
        done = subprocess.run(
            argv,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        if done.returncode != 0:
            tail = done.stdout.strip().splitlines()[-3:]
            raise RuntimeError(f"`{' '.join(argv)}` failed (exit {done.returncode}): {' | '.join(tail)}")
    still = missing_packages()
    if still:
        raise RuntimeError(f"packages {' '.join(still)} still missing after apt-get install")
