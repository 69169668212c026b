"""The tiny initramfs: static busybox, the virtio/9p modules in dependency order, and /init.

It only has to reach the host's file system; everything else (CAN modules, ip, tc, cangw, the
stage-2 script) is then used from the host's root over 9p, where `modprobe` finds the modules of the
same Debian kernel package. Cached as CACHE_DIR/initramfs-VERSION-HASH.cpio.gz, HASH covering the
init script and the module list, so a new kernel or an edited init builds a new one.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from vcanvm.kernel import Kernel

# The modules needed before the 9p root is mounted; modprobe --show-depends orders their dependencies.
ROOT_MODULES = ("virtio_pci", "9pnet_virtio", "9p")
BUSYBOX = "/bin/busybox"
BUSYBOX_LINKS = ("sh", "mount", "insmod", "mkdir", "sleep", "echo", "switch_root")
INIT_SCRIPT = Path(__file__).with_name("initramfs_init.sh")


def module_load_order(kernel: Kernel) -> list[str]:
    """The .ko paths to insmod, dependencies first, each once (from `modprobe --show-depends`)."""
    order: list[str] = []
    for name in ROOT_MODULES:
        done = subprocess.run(
            ["modprobe", "-S", kernel.version, "--show-depends", name], capture_output=True, text=True
        )
        if done.returncode != 0:
            raise RuntimeError(
                f"modprobe --show-depends {name} for kernel {kernel.version} failed: {done.stderr.strip()}"
            )
        for line in done.stdout.splitlines():
            words = line.split()
            if len(words) >= 2 and words[0] == "insmod" and words[1] not in order:
                order.append(words[1])
    return order


def _decompressed(source: str, target: Path) -> None:
    """Copy one module; busybox insmod loads plain .ko only, so .ko.xz/.ko.zst/.ko.gz are unpacked."""
    if source.endswith(".ko"):
        shutil.copyfile(source, target)
        return
    tools = {".xz": ["xz", "-dc"], ".zst": ["zstd", "-dc"], ".gz": ["gzip", "-dc"]}
    suffix = os.path.splitext(source)[1]
    if suffix not in tools:
        raise RuntimeError(f"unknown module compression: {source}")
    with open(target, "wb") as out:
        subprocess.run([*tools[suffix], source], stdout=out, check=True)


def _cache_name(kernel: Kernel, modules: list[str]) -> str:
    digest = hashlib.sha256(INIT_SCRIPT.read_bytes() + "\n".join(modules).encode()).hexdigest()[:12]
    return f"initramfs-{kernel.version}-{digest}.cpio.gz"


def ensure_initramfs(kernel: Kernel, cache_dir: Path) -> Path:
    """Path of the cached initramfs for KERNEL, building it first if needed (atomic rename)."""
    modules = module_load_order(kernel)
    target = cache_dir / _cache_name(kernel, modules)
    if target.exists():
        return target
    cache_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="vcanvm-initramfs-") as tmp:
        root = Path(tmp)
        for sub in ("bin", "proc", "sys", "dev", "newroot", "lib/modules"):
            (root / sub).mkdir(parents=True)
        shutil.copyfile(BUSYBOX, root / "bin/busybox")
        os.chmod(root / "bin/busybox", 0o755)
        for applet in BUSYBOX_LINKS:
            os.symlink("busybox", root / "bin" / applet)
        listed = []
        for source in modules:
            name = os.path.basename(source).split(".ko")[0] + ".ko"
            _decompressed(source, root / "lib/modules" / name)
            listed.append(f"/lib/modules/{name}")
        (root / "modules.list").write_text("\n".join(listed) + "\n")
        shutil.copyfile(INIT_SCRIPT, root / "init")
        os.chmod(root / "init", 0o755)
        archive = subprocess.run(
            "find . | LC_ALL=C sort | cpio -o -H newc --quiet",
            shell=True,
            cwd=root,
            capture_output=True,
            check=True,
        ).stdout
        partial = target.with_suffix(f".part{os.getpid()}")
        with gzip.open(partial, "wb", compresslevel=6) as out:
            out.write(archive)
        os.replace(partial, target)
    return target
