"""The node fork server: a forked node is its own process in its own session, with the argv, working
directory, environment, stdout and stderr it was given, and its exit status as Popen reports it."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest

from emulator.runner.forkserver import ForkServer, ForkServerError


@pytest.fixture
def server(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    started = ForkServer(env, os.getcwd())
    yield started
    started.close()
    started.proc.wait(30)


def test_exit_status_stdout_and_stderr(server, capfd):
    ok = server.launch(["--version"], os.getcwd())
    assert ok.stdout.read().startswith("sbw-hil ")
    assert ok.wait(30) == 0
    bad = server.launch(["no-such-command"], os.getcwd())
    assert bad.wait(30) == 2
    bad.stdout.close()
    ok.stdout.close()
    assert "invalid choice" in capfd.readouterr().err


def test_a_forked_node_is_a_session_leader_killed_with_its_group(server, tmp_path):
    scenario = os.path.abspath("scenarios/demo.toml")
    node = server.launch(
        [
            "node",
            "recorder",
            "--scenario",
            scenario,
            "--bus",
            "virtual",
            "--out",
            str(tmp_path),
            "--announce-ready",
        ],
        str(tmp_path),
    )
    try:
        assert node.stdout.readline().strip() == "ready"
        assert os.getpgid(node.pid) == node.pid and os.getsid(node.pid) == node.pid
        assert os.readlink(f"/proc/{node.pid}/cwd") == str(tmp_path)
        assert open(f"/proc/{node.pid}/comm").read().strip() == "sbw-recorder"
        assert node.poll() is None
        with pytest.raises(subprocess.TimeoutExpired):
            node.wait(0.1)
    finally:
        os.killpg(node.pid, signal.SIGKILL)  # also when an assert above failed
    assert node.wait(30) == -signal.SIGKILL
    node.stdout.close()


def test_the_child_sees_the_launch_environment(server, capfd):
    scenario = os.path.abspath("scenarios/demo.toml")
    env = {**server.env, "CAN_INTERFACE": "no_such_interface", "CAN_CHANNEL": "x"}
    node = server.launch(["node", "ecu1", "--scenario", scenario], os.getcwd(), env)
    assert node.wait(30) == 2
    node.stdout.close()
    assert "unknown interface 'no_such_interface'" in capfd.readouterr().err


def test_a_launch_forks_when_sys_stderr_is_no_file(server, capfd):
    """In-process runs capture sys.stderr into a StringIO (tests/cli.py): the node still forks, and its
    stderr is this process's fd 2, as for Popen(stderr=None)."""
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):
        bad = server.launch(["no-such-command"], os.getcwd())
    assert bad.wait(30) == 2
    bad.stdout.close()
    assert "invalid choice" in capfd.readouterr().err


def test_a_closed_server_refuses_and_ends(server):
    server.close()
    with pytest.raises(ForkServerError):
        server.launch(["--version"], os.getcwd())
    assert server.proc.wait(30) == 0
