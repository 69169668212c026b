"""The node fork server's own side (`python -m emulator.runner.forkserver_serve FD`): import what a node
process imports, then fork one child per request on the control socket FD and report each child's pid
and exit status. The runner's side and the protocol: `emulator.runner.forkserver`."""

from __future__ import annotations

import errno
import gc
import importlib
import json
import os
import selectors
import signal
import socket
import sys

from emulator.runner.forkserver import MAX_REQUEST_BYTES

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
    # the preloaded objects into the permanent generation: a child's collections never walk them (the
    # recorder, a plain loop without paused_gc, would scan the whole preloaded heap in every full
    # collection) and its pages stay shared with the server (the gc.freeze recipe for pre-fork servers)
    gc.collect()
    gc.freeze()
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
