"""`--bus` / `--io-bus` specifications: bus options, the real-hardware profile, two buses as one."""

import can
import pytest

from emulator.errors import UsageError
from emulator.protocol import Protocol
from emulator.runner import busspec
from emulator.runner.buslayout import BusLayout, io_frame_ids


def test_bus_options_and_the_real_hardware_profile_reach_can_bus():
    spec = busspec.parse("pcan:PCAN_USBBUS1,profile=fd-1m-5m")
    assert (spec.interface, spec.channel, spec.fd, spec.bitrate, spec.data_bitrate) == (
        "pcan",
        "PCAN_USBBUS1",
        True,
        1_000_000,
        5_000_000,
    )
    assert spec.bus_options() == {"fd": True, "bitrate": 1_000_000, "data_bitrate": 5_000_000}
    assert busspec.parse(str(spec)) == spec  # what the runner hands to a node process
    assert busspec.parse("virtual:x,bitrate=500000").bitrate == 500_000
    assert str(busspec.parse("virtual:x")) == "virtual:x"


@pytest.mark.parametrize(
    "bad",
    [
        "virtual:x,bitrate=fast",
        "virtual:x,bitrate=-1",
        "virtual:x,fd=0",
        "virtual:x,profile=warp",
        "virtual:x,speed=1",
        "virtual:x,bitrate",
    ],
)
def test_a_bad_bus_option_is_one_usage_error(bad):
    with pytest.raises(UsageError):
        busspec.parse(bad)


def test_the_io_segment_goes_on_its_own_bus_and_both_come_back_on_recv():
    proto = Protocol.load()
    io_ids = io_frame_ids(proto)
    assert proto.frame_id("ECU1_Duty") in io_ids and proto.frame_id("SUP_MotorCmd") not in io_ids
    layout = BusLayout(busspec.parse("virtual:seg-control"), busspec.parse("virtual:seg-io"))
    node = layout.open(proto)
    control = can.Bus(interface="virtual", channel="seg-control")
    io = can.Bus(interface="virtual", channel="seg-io")
    try:
        duty = can.Message(
            arbitration_id=proto.frame_id("ECU1_Duty"), data=bytes(12), is_fd=True, is_extended_id=False
        )
        cmd = can.Message(
            arbitration_id=proto.frame_id("SUP_MotorCmd"), data=bytes(12), is_fd=True, is_extended_id=False
        )
        node.send(duty)
        node.send(cmd)
        assert io.recv(1.0).arbitration_id == duty.arbitration_id and io.recv(0.2) is None
        assert control.recv(1.0).arbitration_id == cmd.arbitration_id and control.recv(0.2) is None
        control.send(can.Message(arbitration_id=0x0A0, data=bytes(5), is_extended_id=False))
        io.send(can.Message(arbitration_id=0x060, data=bytes(16), is_fd=True, is_extended_id=False))
        got = {node.recv(1.0).channel, node.recv(1.0).channel}
        assert got == {"seg-control", "seg-io"}  # each frame keeps the bus it came from
    finally:
        node.shutdown()
        control.shutdown()
        io.shutdown()


def test_a_socket_that_takes_every_frame_gets_a_wide_receive_buffer():
    """The recorder's SocketCAN socket: the kernel default (~250 CAN frames) is 6 ms of the two-rate bench's
    io frames; the widened one is granted in full where the process may force it (CAP_NET_ADMIN), else up to
    net.core.rmem_max (a real socket; SocketCAN and UDP sockets share SOL_SOCKET's buffer options; the
    kernel reports double what it grants)."""
    import socket
    from pathlib import Path
    from types import SimpleNamespace

    from emulator.runner.busspec import WIDE_RECEIVE_BUFFER_BYTES, _enlarge_receive_buffer

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        before = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        granted = _enlarge_receive_buffer(SimpleNamespace(socket=sock))
        assert granted == sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        assert granted >= before
        rmem_max = int(Path("/proc/sys/net/core/rmem_max").read_text())
        assert granted >= 2 * min(WIDE_RECEIVE_BUFFER_BYTES, rmem_max)
    assert _enlarge_receive_buffer(SimpleNamespace()) == 0
