"""Frame filling: values saturate to the DBC range (numpy floats too), so a node never fails to encode."""

import math

import numpy as np

from emulator.nodes.signals import clip_all, tick_field
from emulator.protocol import Protocol


def test_clip_all_saturates_python_and_numpy_floats_and_replaces_non_finite():
    proto = Protocol.load()
    lo, hi = proto.codec("PLANT_M1_Sense").bounds["ThetaE"]
    values = clip_all(
        proto,
        "PLANT_M1_Sense",
        {
            "Tick": 3,
            "Ia": 1e6,
            "Ib": np.float64(-1e6),
            "Ic": math.nan,
            "ThetaE": np.float64(2 * math.pi - 1e-12),
            "OmegaM": math.inf,
            "ThetaM": 1.0,
            "Vdc": 150.0,
            "DriverFault": 0,
        },
    )
    assert values["Ia"] == 327.67 and values["Ib"] == -327.68 and values["Ic"] == 0.0
    assert values["ThetaE"] == hi and type(values["ThetaE"]) is float
    assert values["OmegaM"] == 0.0 and values["Tick"] == 3
    proto.sender("PLANT_M1_Sense").encode(values)  # encodes without a range error


def test_tick_field_wraps_16_bit_ticks_only():
    proto = Protocol.load()
    assert tick_field(proto, "ECU1_Duty", 70000) == 70000 - 65536
    assert tick_field(proto, "PLANT_Tick", 70000) == 70000


def test_udp_multicast_outside_a_private_namespace_warns(capsys):
    import socket

    from emulator.runner import busspec

    spec = busspec.parse("udp_multicast:239.74.163.9")
    assert spec.multiprocess
    others = [name for _, name in socket.if_nameindex() if name != "lo"]
    err = capsys.readouterr().err
    if others:  # a real interface: multicast could leave through it
        assert "warning: udp_multicast traffic can leave this machine" in err and others[0] in err
    else:  # inside scripts/netns-run: nothing to warn about
        assert err == ""
