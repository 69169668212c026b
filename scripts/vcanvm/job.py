"""The job directory shared between host and guest (a fresh temporary directory per run).

It holds stage2.sh (copied), settings.sh (VM settings), job.sh (environment, working directory,
command; every value quoted with shlex.quote, which is valid POSIX sh), and the files the guest's
serial ports write (stdout, stderr). The guest sees it at the same path: its root is the host's.
"""

from __future__ import annotations

import secrets
import shlex
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

STAGE2_SCRIPT = Path(__file__).with_name("guest_stage2.sh")

# Passed from the caller's environment without being asked for: what makes the same command behave
# the same inside (the venv, locale, python-can's bus configuration). Everything else needs --env.
DEFAULT_PASSED_ENV = (
    "PATH",
    "VIRTUAL_ENV",
    "PYTHONPATH",
    "PYTHONHASHSEED",
    "PYTHONDONTWRITEBYTECODE",
    "PYTHONUNBUFFERED",
    "PYTHONWARNINGS",
    "HOME",
    "USER",
    "LOGNAME",
    "LANG",
    "LANGUAGE",
    "LC_ALL",
    "LC_CTYPE",
    "TZ",
    "COLUMNS",
    "NO_COLOR",
    "PY_COLORS",
    "PYENV_ROOT",
    "PYENV_VERSION",
    "CAN_INTERFACE",
    "CAN_CHANNEL",
    "CAN_BITRATE",
    "CAN_CONFIG",
    "PYTEST_ADDOPTS",
)


@dataclass(frozen=True)
class VmSettings:
    vcans: tuple[str, ...] = ("vcan0", "vcan1")
    vcan_mtu: int = 72  # CAN FD MTU (bytes); 16 = classical CAN only
    vcan_echo: bool = True  # vcan module parameter echo (see cli --vcan-echo)
    optional_modules: tuple[str, ...] = ("sch_netem", "can-bcm", "can-isotp", "vxcan")


@dataclass
class Job:
    directory: Path
    nonce: str
    command: list[str]
    env: dict[str, str] = field(default_factory=dict)

    @property
    def stdout_path(self) -> Path:
        return self.directory / "stdout"

    @property
    def stderr_path(self) -> Path:
        return self.directory / "stderr"

    def remove(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)


def collect_env(extra: list[str], environ: dict[str, str]) -> dict[str, str]:
    """The guest environment: DEFAULT_PASSED_ENV that are set, plus each --env NAME or NAME=VALUE."""
    env = {name: environ[name] for name in DEFAULT_PASSED_ENV if name in environ}
    for item in extra:
        name, has_value, value = item.partition("=")
        if not name.isidentifier():
            raise ValueError(f"--env {item!r}: not an environment variable name")
        if has_value:
            env[name] = value
        elif name in environ:
            env[name] = environ[name]
    return env


def create_job(command: list[str], cwd: str, env: dict[str, str], settings: VmSettings) -> Job:
    """Write a new job directory (under the host's temporary directory) and return it."""
    directory = Path(tempfile.mkdtemp(prefix="vcanvm-job-"))
    if any(ch.isspace() or ch == '"' for ch in str(directory)):
        shutil.rmtree(directory)
        raise RuntimeError(f"job directory {directory} has a space or quote (set TMPDIR to a plain path)")
    job = Job(directory, secrets.token_hex(8), list(command), dict(env))
    guest_env = dict(env, VCAN_VM="1", TMPDIR="/run/tmp")
    lines = [f"export {name}={shlex.quote(value)}" for name, value in sorted(guest_env.items())]
    lines.append(f"cd -- {shlex.quote(cwd)} || exit 126")
    lines.append("exec " + " ".join(shlex.quote(arg) for arg in command))
    (directory / "job.sh").write_text("\n".join(lines) + "\n")
    (directory / "settings.sh").write_text(
        "\n".join(
            [
                f"VCANVM_NONCE={job.nonce}",
                f"VCANVM_VCANS={shlex.quote(' '.join(settings.vcans))}",
                f"VCANVM_MTU={int(settings.vcan_mtu)}",
                f"VCANVM_VCAN_ECHO={1 if settings.vcan_echo else 0}",
                f"VCANVM_OPTIONAL_MODULES={shlex.quote(' '.join(settings.optional_modules))}",
            ]
        )
        + "\n"
    )
    shutil.copyfile(STAGE2_SCRIPT, directory / "stage2.sh")
    for name in ("stdout", "stderr"):
        (directory / name).touch()
    return job
