"""Node processes forked from a pre-imported server: each node still its own OS process, without paying
the interpreter start and the imports (numpy, python-can, cantools, numba, the node code) once per node.

`python -m emulator.runner.forkserver FD` is the server: it imports what a node process imports
(`PRELOAD`), then, per request on the control socket FD, forks a child that becomes `sbw-hil node ...`:
its own session (process group), the requested argv, environment and working directory, stdout and
stderr on the file descriptors the runner passed (SCM_RIGHTS), stdin on /dev/null. The child writes its
pid on its status socket once it is a session leader (so a `killpg` from the runner never misses it);
the server writes the child's exit status there when it reaps it (`-N` for signal N, as
`subprocess.Popen.returncode`). `ForkedProcess` is the runner's handle, with the part of Popen's
interface the runner uses (pid, stdout, poll, wait, send_signal).

Measured on the 2-core host (scripts/bench_startup.py): a node process from `python -m emulator node`
took 1.07 s to its `ready` line; forked from the server, 0.1-0.2 s (the server itself starts in about
1 s, once per runner process and environment, overlapping the runner's own start). In the TCG test VM,
where every interpreter start plus these imports over 9p costs tens of seconds of CPU, the six node
processes of a bench run pay the imports once (once per test session in the inner pytest).

Why not multiprocessing's forkserver: it fixes the environment when the server starts and, in every
child, re-runs the parent's `__main__` (pytest's script in the tests) before the target; a node process
needs Popen's contract instead (argv, environment, cwd, its own session, stdout/stderr descriptors).
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import importlib
import json
import os
import selectors
import signal
import socket
import subprocess
import sys
import threading

#: what a node process imports on its way to `ready` (measured with `python -X importtime`): imported once
#: by the server. Optional ones (a python-can interface missing on the platform) are skipped quietly.
PRELOAD = (
    "numpy",
    "can",
    "cantools",
    "emulator.cli",
    "emulator.commands.node",
    "emulator.protocol",
    "emulator.nodes.factory",
    "emulator.nodes.ecu",
    "emulator.nodes.plant",
    "emulator.nodes.supervisor",
    "emulator.nodes.injector",
    "emulator.nodes.recorder",
    "emulator.nodes.gateway",
    "emulator.runner.clock",
    "emulator.runner.fault_schedule",
    "emulator.runner.host",
    "emulator.runner.processes",
    "emulator.runner.realtime",
    "emulator.runner.records",
    "controllers.diagnosis",
    "controllers.io_kernel",
    "controllers.foc",
    "can.interfaces.socketcan",
    "can.interfaces.udp_multicast",
    "emulator.runner.udpbus",
)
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
            [sys.executable, "-m", "emulator.runner.forkserver", str(theirs.fileno())],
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


# --------------------------------------------------------------------------------------- server side
def _preload() -> None:
    # no MF4 log here: keep asammdf (and pandas) out of `import can`; a recorder asked for an .mf4 log is
    # started as a plain process by the runner (emulator.runner.processes)
    from emulator.nodes.canlog import skip_mf4_support

    skip_mf4_support([])
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:
            pass


def _name_process(argv: list[str]) -> None:
    """The child's command name (`ps -o comm`, top) `sbw-NODE`; its command line stays the server's."""
    name = argv[1] if len(argv) > 1 and argv[0] == "node" else "sbw-hil"
    try:
        with open("/proc/self/comm", "w") as comm:
            comm.write(f"sbw-{name}"[:15])
    except OSError:  # not Linux, or /proc missing: the name is cosmetic
        pass


def _child(request: dict, fds: list[int], close: list[int]) -> None:
    """In the forked child: become the node process; never returns."""
    code = 1
    try:
        status_fd, out_fd, err_fd = fds
        os.setsid()
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for fd in close:
            os.close(fd)
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)
        for fd in (devnull, out_fd, err_fd):
            os.close(fd)
        os.write(status_fd, f"pid {os.getpid()}\n".encode())
        os.close(status_fd)
        _name_process(request["argv"])
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        sys.argv = ["sbw-hil", *request["argv"]]
        from emulator.cli import main

        code = main(request["argv"])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - the child must end here, with a traceback, whatever happened
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def serve(control_fd: int) -> None:
    """The server loop: fork a node per request, report each child's exit status; end when the control
    socket is closed and every child has ended."""
    _preload()
    sys.stdout.reconfigure(line_buffering=True)  # type: ignore[union-attr]  # children print `ready`
    control = socket.socket(fileno=control_fd)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    selector = selectors.DefaultSelector()
    selector.register(control, selectors.EVENT_READ)
    selector.register(wake_r, selectors.EVENT_READ)
    children: dict[int, socket.socket] = {}
    open_requests = True
    while open_requests or children:
        for key, _ in selector.select(timeout=1.0):
            if key.fileobj is control:
                try:
                    message, fds, _, _ = socket.recv_fds(control, MAX_REQUEST_BYTES, 3)
                except OSError:
                    message, fds = b"", []
                if not message:
                    selector.unregister(control)
                    control.close()
                    open_requests = False
                    continue
                _fork_one(json.loads(message), fds, children, [control_fd, wake_r, wake_w])
            else:
                try:
                    os.read(wake_r, 4096)
                except BlockingIOError:
                    pass
        _reap(children)


def _fork_one(request: dict, fds: list[int], children: dict[int, socket.socket], own: list[int]) -> None:
    if len(fds) != 3:
        for fd in fds:
            os.close(fd)
        return
    status = socket.socket(fileno=fds[0])
    pid = os.fork()
    if pid == 0:
        _child(request, fds, own + [s.fileno() for s in children.values()])
    os.close(fds[1])
    os.close(fds[2])
    children[pid] = status


def _reap(children: dict[int, socket.socket]) -> None:
    while children:
        try:
            pid, wait_status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        status = children.pop(pid, None)
        if status is None:
            continue
        try:
            status.sendall(f"exit {os.waitstatus_to_exitcode(wait_status)}\n".encode())
        except OSError as exc:
            if exc.errno not in (errno.EPIPE, errno.ECONNRESET):
                raise
        status.close()


if __name__ == "__main__":
    serve(int(sys.argv[1]))
