#!/usr/bin/env python3
"""Microseconds per message for encode, decode, E2E protect and E2E check: cantools vs the fast path.

    .venv/bin/python scripts/bench_protocol.py [--repeats 5] [--loops 2000]

Each figure is the median over `--repeats` runs of the mean over `--loops` calls (time.perf_counter).
Columns:
- cantools enc / dec: `Message.encode(values, strict=True)` (scaling + range checks) / `Message.decode(data)`;
- fast enc / dec: `FastCodec.encode` / `FastCodec.decode`;
- P01 protect / check: `p01_protect` (counter nibble + CRC via autosar-e2e) / `p01_crc_ok` alone;
- sender / receiver: `Sender.encode` (fast encode + counter + CRC) and `Receiver.receive` (decode, P01
  check, range check, state machine) + `poll`, i.e. what a node pays per frame.
A second table compares, for the io-rate messages (sense and duty, sent once per io period), the dict path
(`Sender.encode(dict, saturate=True)`, `Receiver.receive_values` of a dict receiver) with the record path
the nodes use (`Sender.encode_record(tuple)`, `Receiver.receive_values` of a record receiver).
"""

from __future__ import annotations

import argparse
import statistics
import time

from emulator.protocol import Protocol, p01_crc_ok, p01_protect
from emulator.protocol.bench import IO_RATE_MESSAGES


def per_call_us(fn, loops: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(loops):
            fn()
        samples.append((time.perf_counter() - start) / loops * 1e6)
    return statistics.median(samples)


def sample_values(codec, exclude=()):
    values = {}
    for s in codec.signals:
        if s.name in exclude:
            continue
        v = s.minimum + 0.37 * (s.maximum - s.minimum)
        values[s.name] = round(v) if s.is_identity else v
    return values


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--loops", type=int, default=2000)
    args = parser.parse_args()
    proto = Protocol.load()
    cols = (
        "cantools enc",
        "cantools dec",
        "fast enc",
        "fast dec",
        "P01 protect",
        "P01 check",
        "sender",
        "receiver",
    )
    print(
        f"{'message':<16} " + " ".join(f"{c:>12}" for c in cols) + "   (us per call, median of "
        f"{args.repeats} x {args.loops})"
    )
    totals = {c: [] for c in cols}
    for name in proto.names:
        spec = proto.spec(name)
        message, codec = proto.message(name), proto.codec(name)
        e2e = spec.e2e
        full = sample_values(codec)
        payload_values = sample_values(codec, (e2e.crc_signal, e2e.counter_signal) if e2e else ())
        data = codec.encode(full)
        row = {
            "cantools enc": per_call_us(lambda: message.encode(full, strict=True), args.loops, args.repeats),
            "cantools dec": per_call_us(lambda: message.decode(data), args.loops, args.repeats),
            "fast enc": per_call_us(lambda: codec.encode(full), args.loops, args.repeats),
            "fast dec": per_call_us(lambda: codec.decode(data), args.loops, args.repeats),
        }
        sender = proto.sender(name)
        frames = [sender.encode(payload_values) for _ in range(15)]
        if e2e:
            buffer = bytearray(data)
            row["P01 protect"] = per_call_us(
                lambda: p01_protect(buffer, e2e.data_id, 3), args.loops, args.repeats
            )
            frame = frames[0]
            row["P01 check"] = per_call_us(lambda: p01_crc_ok(frame, e2e.data_id), args.loops, args.repeats)
        row["sender"] = per_call_us(lambda: sender.encode(payload_values), args.loops, args.repeats)
        receiver = proto.receiver(name)
        state = {"i": 0}

        def receive_one():
            i = state["i"] = state["i"] + 1
            receiver.receive(frames[i % 15], i * 1e-3)
            receiver.poll(i * 1e-3)

        row["receiver"] = per_call_us(receive_one, args.loops, args.repeats)
        for c in cols:
            if c in row:
                totals[c].append(row[c])
        print(f"{name:<16} " + " ".join(f"{row[c]:>12.2f}" if c in row else f"{'-':>12}" for c in cols))
    print(f"{'mean':<16} " + " ".join(f"{statistics.fmean(totals[c]):>12.2f}" for c in cols))
    print()
    record_table(proto, args.loops, args.repeats)
    return 0


def record_table(proto: Protocol, loops: int, repeats: int) -> None:
    """Dict path vs record path of the io-rate messages, us per frame (encode with E2E; receive + poll)."""
    cols = ("dict send", "record send", "dict receive", "record receive")
    print(f"{'io message':<16} " + " ".join(f"{c:>14}" for c in cols))
    for name in sorted(IO_RATE_MESSAGES):
        by_dict, by_record = proto.sender(name), proto.sender(name, record=True)
        values = {f: values_of(proto, name)[f] for f in by_record.record.fields}
        as_tuple = tuple(values.values())
        frames = [by_record.encode_record(as_tuple) for _ in range(15)]
        row = [
            per_call_us(lambda: by_dict.encode(values, saturate=True), loops, repeats),
            per_call_us(lambda: by_record.encode_record(as_tuple), loops, repeats),
        ]
        for receiver in (proto.receiver(name, 0.01), proto.receiver(name, 0.01, record=True)):
            state = {"i": 0}

            def receive_one(receiver=receiver, state=state):
                i = state["i"] = state["i"] + 1
                receiver.receive_values(frames[i % 15], i * 1e-3, True)
                receiver.poll(i * 1e-3)

            row.append(per_call_us(receive_one, loops, repeats))
        print(f"{name:<16} " + " ".join(f"{v:>14.2f}" for v in row))


def values_of(proto: Protocol, name: str) -> dict:
    """Sample values of every signal but the E2E ones (those the sender fills in)."""
    e2e = proto.spec(name).e2e
    return sample_values(proto.codec(name), (e2e.crc_signal, e2e.counter_signal) if e2e else ())


if __name__ == "__main__":
    raise SystemExit(main())
