"""Node processes forked from a pre-imported server: each node still its own OS process, without paying
the interpreter start and the imports (numpy, python-can, cantools, numba, the node code) once per node.

The server (`emulator.runner.forkserver_serve`, run as `python -m emulator.runner.forkserver_serve FD`)
imports what a node process imports, then, per request on the control socket FD, forks a child that
becomes `sbw-hil node ...`: its own session (process group), the requested argv, environment and working
directory, stdout and stderr on the file descriptors the runner passed (SCM_RIGHTS), stdin on /dev/null.
The child writes its pid on its status socket once it is a session leader (so a `killpg` from the runner
never misses it); the server writes the child's exit status there when it reaps it (`-N` for signal N, as
`subprocess.Popen.returncode`). `ForkedProcess` is the runner's handle, with the part of Popen's
interface the runner uses (pid, stdout, poll, wait, send_signal).

Measured on the 2-core host (scripts/bench_startup.py, medians of 3): launch to `ready` of the plant
0.64 s as a fresh interpreter, 0.30 s forked from a running server (ecu1 0.61 -> 0.27 s, the recorder
0.23 -> 0.06 s); the server starts once per runner process and environment, beside the runner's own
set-up. In the TCG test VM, where every interpreter start plus these imports over 9p costs tens of
seconds of CPU, the node processes of all the bench runs of a test session pay the imports once.

Why not multiprocessing's forkserver: it fixes the environment when the server starts and, in every
child, re-runs the parent's `__main__` (pytest's script in the tests) before the target; a node process
needs Popen's contract instead (argv, environment, cwd, its own session, stdout/stderr descriptors).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading

#: environment variable: "0" starts node processes with a plain `python -m emulator node` (no server)
FORKSERVER_ENV = "SBW_HIL_FORKSERVER"
MAX_REQUEST_BYTES = 1 << 20
STDERR_FD = 2
#: how long a launch waits for the child's pid (the first one waits for the server's imports: over 9p in
#: the TCG test VM, a minute or more)
LAUNCH_TIMEOUT_S = 600.0
#: servers kept per runner process (one per distinct environment); the oldest is closed beyond this
MAX_SERVERS = 3
#: environment variables that change from run to run without changing what an import does: not part of a
#: server's key (pytest sets PYTEST_CURRENT_TEST per test); the child gets the launch's own value anyway
VOLATILE_ENV = frozenset({"PYTEST_CURRENT_TEST"})


class ForkServerError(RuntimeError):
    """The fork server could not start a node (it died, or refused the request)."""


# --------------------------------------------------------------------------------------- runner side
class ForkedProcess:
    """A node process forked by the server: `pid`, `stdout` (text, line by line), `returncode`, and
    `poll`, `wait(timeout)` (subprocess.TimeoutExpired), `send_signal`, `terminate`, `kill`."""

    def __init__(self, args: list[str], pid: int, status: socket.socket, stdout) -> None:
        self.args = args
        self.pid = pid
        self.stdout = stdout
        self.returncode: int | None = None
        self._status = status
        self._buffer = b""

    def _read_status(self, timeout_s: float | None) -> None:
        if self.returncode is not None:
            return
        self._status.settimeout(timeout_s)
        try:
            while b"\n" not in self._buffer:
                chunk = self._status.recv(64)
                if not chunk:  # the server died before it could reap the child
                    raise ForkServerError(f"the fork server died; node process {self.pid} left unreaped")
                self._buffer += chunk
        except (TimeoutError, BlockingIOError):
            return
        line, _, self._buffer = self._buffer.partition(b"\n")
        word, _, value = line.decode().partition(" ")
        if word == "exit":
            self.returncode = int(value)
            self._status.close()

    def poll(self) -> int | None:
        self._read_status(0.0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        self._read_status(timeout)
        if self.returncode is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """One server process (for one environment); `launch` forks a node from it."""

    def __init__(self, env: dict[str, str], cwd: str) -> None:
        self.env = env
        self._control, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._lock = threading.Lock()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "emulator.runner.forkserver_serve", str(theirs.fileno())],
            pass_fds=[theirs.fileno()],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            env=env,
            cwd=cwd,
            start_new_session=True,  # a Ctrl-C in the terminal is for the runner, which ends the nodes
        )
        theirs.close()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def launch(self, argv: list[str], cwd: str, env: dict[str, str] | None = None) -> ForkedProcess:
        """Fork `sbw-hil node ...` (argv without the program name) with stdout on a new pipe and stderr on
        this process's fd 2 (as Popen with stdout=PIPE, stderr=None), in `cwd`, with the environment `env`
        (default: the server's). Waits for the child's pid."""
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        out_r, out_w = os.pipe()
        request = json.dumps({"argv": argv, "cwd": cwd, "env": env if env is not None else self.env}).encode()
        try:
            with self._lock:
                # fd 2 itself, as Popen(stderr=None) inherits it: sys.stderr may be no file at all (a
                # caller's redirect_stderr into a StringIO, as the tests' in-process runs do)
                socket.send_fds(self._control, [request], [theirs.fileno(), out_w, STDERR_FD])
        except OSError as exc:
            os.close(out_r)
            mine.close()
            raise ForkServerError(f"the fork server is gone ({exc})") from exc
        finally:
            theirs.close()
            os.close(out_w)
        stdout = os.fdopen(out_r, "r", encoding="utf-8")
        proc = ForkedProcess([sys.executable, "-m", "emulator", *argv], 0, mine, stdout)
        line = b""
        mine.settimeout(LAUNCH_TIMEOUT_S)  # the first launch waits for the server's imports
        while not line.endswith(b"\n"):
            try:
                chunk = mine.recv(64)
            except TimeoutError:
                chunk = b""
            if not chunk:
                stdout.close()
                raise ForkServerError(f"the fork server did not start {argv[:2]} (exit {self.proc.poll()})")
            line += chunk
        first, _, rest = line.partition(b"\n")
        word, _, value = first.decode().partition(" ")
        proc._buffer = rest
        if word == "pid":
            proc.pid = int(value)
            return proc
        stdout.close()
        raise ForkServerError(f"the fork server could not start {argv[:2]}: {first.decode()!r}")

    def close(self) -> None:
        """No more requests: the server ends once its running children have ended."""
        try:
            self._control.close()
        except OSError:
            pass


class ForkServers:
    """The servers of this runner process, one per environment (what the preloaded modules see at import
    time must be what the node would see), started on first use and reused by later runs of the same
    process (the tests' in-process runs: the imports are paid once per session)."""

    def __init__(self) -> None:
        self._servers: dict[str, ForkServer] = {}
        self._lock = threading.Lock()
        atexit.register(self.close_all)

    def server_for(self, env: dict[str, str]) -> ForkServer:
        cwd = os.getcwd()
        lasting = sorted((k, v) for k, v in env.items() if k not in VOLATILE_ENV)
        key = hashlib.sha256(json.dumps([sys.executable, cwd, lasting]).encode()).hexdigest()
        with self._lock:
            server = self._servers.get(key)
            if server is None or not server.alive():
                server = self._servers[key] = ForkServer(env, cwd)
                while len(self._servers) > MAX_SERVERS:
                    self._servers.pop(next(iter(self._servers))).close()
            return server

    def close_all(self) -> None:
        for server in self._servers.values():
            server.close()
        self._servers.clear()


def enabled(env: dict[str, str]) -> bool:
    return env.get(FORKSERVER_ENV, "1") != "0"


#: this process's servers: like multiprocessing's own forkserver, one registry per process, so that
#: later runs in the same process (the tests) reuse a server instead of paying its imports again
SERVERS = ForkServers()
