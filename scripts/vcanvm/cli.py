"""`scripts/vcan-vm [options] -- COMMAND ...`: run COMMAND inside a throwaway VM with SocketCAN.

Exit status: COMMAND's own; 124 on the wall-clock timeout; 125 when the VM could not run it (missing
package, kernel panic, missing module, qemu failure), with one line `vcan-vm: error: ...` on stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from vcanvm import packages
from vcanvm.initramfs import ensure_initramfs
from vcanvm.job import DEFAULT_PASSED_ENV, VmSettings, collect_env, create_job
from vcanvm.kernel import find_kernel
from vcanvm.qemu import DEFAULT_CPU, EXIT_VM_FAILURE, QemuSettings, run_vm

REPO_ROOT = Path(__file__).resolve().parents[2]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vcan-vm",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Inside: the host's file system is the root (9p, cache=loose: do not change files the "
        "guest is using from the host meanwhile); TMPDIR=/run/tmp is a tmpfs; stdin is "
        "/dev/null; VCAN_VM=1 is set; vcan0 and vcan1 exist with MTU 72 (CAN FD); can-gw and, "
        "when available, sch_netem, can-bcm, can-isotp and vxcan are loaded. Passed from the "
        "caller's environment: " + ", ".join(DEFAULT_PASSED_ENV) + ".",
    )
    parser.add_argument("--mem", default="3G", help="guest memory (qemu -m), default 3G")
    parser.add_argument("--smp", type=int, default=2, help="guest CPUs, default 2")
    parser.add_argument(
        "--cpu",
        default=DEFAULT_CPU,
        help=f"guest CPU model (qemu -cpu), default {DEFAULT_CPU}: x86-64-v2, cheaper to emulate than max",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=1800.0,
        metavar="S",
        help="wall-clock limit in seconds for boot + command; then qemu is killed (exit 124)",
    )
    parser.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="NAME[=VALUE]",
        help="also pass this environment variable (repeatable)",
    )
    parser.add_argument(
        "--vcan",
        action="append",
        default=None,
        metavar="NAME",
        help="vcan devices to create (repeatable), default vcan0 and vcan1",
    )
    parser.add_argument(
        "--vcan-echo",
        type=int,
        choices=(0, 1),
        default=1,
        help="vcan module parameter echo (all vcan devices share it). Default 1: the "
        "driver loops frames back after the qdisc, as real CAN drivers do, so tc "
        "netem acts on vcan traffic; 0 = a plain `modprobe vcan`",
    )
    parser.add_argument(
        "--cache-dir",
        type=Path,
        default=Path(os.environ.get("VCAN_VM_CACHE", REPO_ROOT / ".vm")),
        help="where the initramfs is cached (default <repo>/.vm or $VCAN_VM_CACHE)",
    )
    parser.add_argument(
        "--no-install", action="store_true", help="never run apt-get; fail if packages are missing"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="only say whether the VM can run here (packages present or installable); "
        "exit 0 if so, 1 if not; installs nothing",
    )
    parser.add_argument("--timing", action="store_true", help="print boot/command/total seconds on stderr")
    parser.add_argument("--verbose", action="store_true", help="copy the VM console to stderr")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- COMMAND [ARGS...]")
    return parser


def check() -> int:
    missing = packages.missing_packages()
    if not missing:
        print("vcan-vm: ready (all packages present)")
        return 0
    able, why = packages.can_install()
    if able:
        print(f"vcan-vm: installable (missing: {' '.join(missing)})")
        return 0
    print(f"vcan-vm: not possible here: missing {' '.join(missing)} and {why}")
    return 1


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.check:
        return check()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        sys.stderr.write("vcan-vm: error: no command given (usage: vcan-vm [options] -- COMMAND ...)\n")
        return 2
    try:
        if args.no_install:
            missing = packages.missing_packages()
            if missing:
                raise RuntimeError(
                    f"missing Debian packages {' '.join(missing)}; install them with: "
                    f"{packages.install_hint(missing)}"
                )
        else:
            packages.ensure_installed()
        kernel = find_kernel()
        initramfs = ensure_initramfs(kernel, args.cache_dir)
        settings = VmSettings(vcans=tuple(args.vcan or ("vcan0", "vcan1")), vcan_echo=bool(args.vcan_echo))
        job = create_job(command, os.getcwd(), collect_env(args.env, dict(os.environ)), settings)
    except (RuntimeError, ValueError, OSError) as exc:
        sys.stderr.write(f"vcan-vm: error: {exc}\n")
        return EXIT_VM_FAILURE
    try:
        result = run_vm(
            kernel,
            initramfs,
            job,
            QemuSettings(
                memory=args.mem, smp=args.smp, cpu=args.cpu, timeout_s=args.timeout, verbose=args.verbose
            ),
        )
    except KeyboardInterrupt:
        sys.stderr.write("vcan-vm: interrupted; qemu stopped\n")
        return 130
    finally:
        job.remove()
    for warning in result.warnings:
        sys.stderr.write(f"vcan-vm: warning: {warning}\n")
    if result.error:
        sys.stderr.write(f"vcan-vm: error: {result.error}\n")
    if args.timing:
        boot = f"{result.boot_s:.1f}" if result.boot_s is not None else "-"
        cmd = f"{result.command_s:.1f}" if result.command_s is not None else "-"
        sys.stderr.write(
            f"vcan-vm: timing: boot {boot} s, command {cmd} s, total {result.total_s:.1f} s "
            f"(kernel {kernel.version})\n"
        )
    return result.exit_status
