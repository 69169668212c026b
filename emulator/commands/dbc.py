"""`sbw-hil dbc`: the message schedule of `dbc/` and the bus load it makes, worst-case bit stuffing.

Default configuration (the real setup that carries the nominal 1 kHz schedule): two CAN FD buses at
1 Mbit/s arbitration and 5 Mbit/s data, `control` (the steer-by-wire network) and `io` (the plant I/O
that emulates wiring). The emulator runs both segments on one bus (vcan0); vcan is not bit-rate limited,
so this table is about the real buses the schedule stands for (`--io-channel` names the io bus here). `--single-bus`
evaluates everything on one bus. Exit status 1 when a configured bus exceeds the limit (50 %).
"""

from __future__ import annotations

import argparse

from emulator.errors import UsageError

#: the reference buses every report compares against
REFERENCE_BUSES = ((500_000, None), (1_000_000, None), (500_000, 2_000_000), (1_000_000, 5_000_000))


#: ISO 11898-1: the nominal (arbitration) bit rate of CAN and CAN FD is at most 1 Mbit/s; the slowest
#: rate CAN controllers are specified for is 10 kbit/s
NOMINAL_BITRATE_RANGE = (10_000, 1_000_000)
#: CAN FD data phase: ISO 11898-2:2016 transceivers are specified up to 5 Mbit/s, CAN SIC ones to 8 Mbit/s
MAX_FD_DATA_BITRATE = 8_000_000


def _bitrate(text: str) -> int:
    try:
        number = float(text.lower().replace("k", "e3").replace("m", "e6"))
        value = int(number)
    except (ValueError, OverflowError):
        raise argparse.ArgumentTypeError(f"not a bit rate: {text!r} (e.g. 500000, 500k, 1M)") from None
    if value < 0:
        raise argparse.ArgumentTypeError("a bit rate cannot be negative")
    if value != number:
        raise argparse.ArgumentTypeError(f"a bit rate is a whole number of bit/s, got {text!r}")
    return value


def _limit(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value <= 100.0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"the load limit is a percentage in (0, 100], got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bitrate",
        type=_bitrate,
        default=1_000_000,
        help="nominal (arbitration) bit rate of the control bus, bit/s (default 1M)",
    )
    parser.add_argument(
        "--fd-data-bitrate",
        type=_bitrate,
        default=5_000_000,
        help="CAN FD data bit rate of the control bus (default 5M; 0 = classical CAN bus)",
    )
    parser.add_argument(
        "--io-bitrate",
        type=_bitrate,
        default=None,
        help="nominal bit rate of the io bus (default: --bitrate)",
    )
    parser.add_argument(
        "--io-fd-data-bitrate",
        type=_bitrate,
        default=None,
        help="CAN FD data bit rate of the io bus (default: --fd-data-bitrate; 0 = classical)",
    )
    parser.add_argument(
        "--io-channel",
        default="vcan1",
        metavar="CHANNEL",
        help="channel the io segment runs on when it is its own bus (default vcan1)",
    )
    parser.add_argument(
        "--single-bus",
        action="store_true",
        help="evaluate control and io on one bus (what one vcan0 would be on real wires)",
    )
    parser.add_argument("--limit", type=_limit, default=50.0, help="load limit in %% (default 50)")
    parser.add_argument(
        "--dbc-dir", default=None, help="directory of the DBC files (default: the repo's dbc/)"
    )


def _bus(nominal: int, data: int | None, option: str):
    """A bus configuration; bit rates outside what CAN (FD) allows are refused, naming the option."""
    from emulator.protocol import BusConfig

    lo, hi = NOMINAL_BITRATE_RANGE
    if not lo <= nominal <= hi:
        raise UsageError(
            f"--{option}bitrate {nominal}: the nominal bit rate of CAN and CAN FD is "
            f"{lo // 1000} kbit/s .. {hi // 1_000_000} Mbit/s"
        )
    if data and not nominal <= data <= MAX_FD_DATA_BITRATE:
        raise UsageError(
            f"--{option}fd-data-bitrate {data}: a CAN FD data bit rate is between the nominal "
            f"one ({nominal}) and {MAX_FD_DATA_BITRATE // 1_000_000} Mbit/s (0 = classical CAN)"
        )
    return BusConfig(nominal, data or None)


def _percent(messages, bus) -> str:
    from emulator.protocol.busload import bus_load, carries

    if not carries(messages, bus):
        return "n/a (FD frames)"
    return f"{100 * bus_load(messages, bus):.1f} %"


def run(args: argparse.Namespace) -> int:
    from emulator.protocol import Protocol, ProtocolError
    from emulator.protocol.busload import bus_load, carries, fd_frame_bits

    try:
        proto = Protocol.load(args.dbc_dir)
    except ProtocolError as exc:
        raise UsageError(str(exc)) from None
    control_bus = _bus(args.bitrate, args.fd_data_bitrate, "")
    io_bus = _bus(
        args.io_bitrate or args.bitrate,
        args.fd_data_bitrate if args.io_fd_data_bitrate is None else args.io_fd_data_bitrate,
        "io-",
    )
    specs = proto.specs()
    schedule = [s.scheduled for s in specs]
    if args.single_bus:
        buses = {"all": (control_bus, "vcan0", schedule)}
    else:
        buses = {
            "control": (control_bus, "vcan0", [m for m in schedule if m.segment == "control"]),
            "io": (io_bus, args.io_channel, [m for m in schedule if m.segment == "io"]),
        }
    bus_of = {m.name: ("all" if args.single_bus else m.segment) for m in schedule}

    files = sorted({s.dbc_file for s in specs})
    print(
        f"sbw-hil dbc: {', '.join('dbc/' + f for f in files)}, protocol version {proto.version}, "
        f"{len(specs)} messages"
    )
    print(
        "Worst-case bits on the wire with bit stuffing; CAN FD frames with bit-rate switch "
        "(bits at nominal rate + bits at data rate)."
    )
    print()
    header = (
        f"{'ID':>5}  {'message':<16} {'sender':<6} {'segment':<8} {'cycle':>7} {'bytes':>5} {'format':<6} "
        f"{'bits':>9} {'E2E ID':>7} {'load':>8}"
    )
    print(header)
    print("-" * len(header))
    for spec, m in zip(specs, schedule):
        bus = buses[bus_of[m.name]][0]
        if m.is_fd:
            nominal, data = fd_frame_bits(m.length)
            bits = f"{nominal}+{data}"
        else:
            bits = str(m.bits())
        cycle = f"{m.cycle_s * 1000:g} ms" if m.cycle_s else "event"
        e2e = f"0x{spec.e2e.data_id:04X}" if spec.e2e else "-"
        if m.is_fd and not bus.is_fd:
            load = "n/a"
        else:
            load = f"{100 * m.load(bus):.2f} %"
        print(
            f"0x{m.frame_id:03X}  {m.name:<16} {m.sender:<6} {m.segment:<8} {cycle:>7} {m.length:>5} "
            f"{'FD' if m.is_fd else 'CAN':<6} {bits:>9} {e2e:>7} {load:>8}"
        )
    print()
    print("Nominal load per segment at the reference bit rates:")
    from emulator.protocol import BusConfig

    refs = [BusConfig(n, d) for n, d in REFERENCE_BUSES]
    print(f"  {'segment':<14} " + " ".join(f"{b.label:>16}" for b in refs))
    rows = {
        "control": [m for m in schedule if m.segment == "control"],
        "io": [m for m in schedule if m.segment == "io"],
        "all (one bus)": schedule,
    }
    for name, messages in rows.items():
        print(f"  {name:<14} " + " ".join(f"{_percent(messages, b):>16}" for b in refs))
    print()
    print("Configured buses:")
    over = False
    for name, (bus, channel, messages) in buses.items():
        if not carries(messages, bus):
            print(f"  {name:<8} {bus.label} on {channel}: cannot carry its CAN FD messages")
            over = True
            continue
        load = 100 * bus_load(messages, bus)
        verdict = "fits" if load <= args.limit else f"EXCEEDS the {args.limit:g} % limit"
        over |= load > args.limit
        print(f"  {name:<8} {bus.label} on {channel}: {load:.1f} % ({verdict})")
    if not args.single_bus:
        print(
            "  (the emulator runs both segments on one bus; vcan has no bit rate, so these are the real "
            "buses the schedule needs)"
        )
    return 1 if over else 0
