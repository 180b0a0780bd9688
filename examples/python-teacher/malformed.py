"""Sends malformed frames to a fleet's queryables and publications, as a misbehaving client
would, and reports what came back: every queryable must answer each one with an Error (and go on
serving, which the caller checks).

    python malformed.py --connect tcp/127.0.0.1:7447 --query sgim/broker/demo --put sgim/datasets/L/records

Prints one JSON line: per queried key, the number of frames sent and of Error replies by code."""

import argparse
import json
import random
import struct

import sgim_wire as wire


def bad_frames(seed=3):
    good = wire.frame(wire.DEMO_REQUEST,
                      wire.u64(9) + wire.string("L") + wire.u32(1) + wire.f64s([0.3, -0.1])
                      + b"\x00" + b"\x00")
    frames = [
        b"",                                           # no version
        b"\x02",                                       # half a version
        struct.pack("<H", 99) + good[2:],              # another version
        good[:2] + wire.u32(77),                       # an unknown message
        good[:-5],                                     # truncated
        good + b"\x00",                                # a byte after the message
        good[:6] + wire.u64(9) + wire.u64(1 << 40),    # a string of a terabyte
        wire.frame(wire.DEMO_REQUEST, wire.u64(9) + wire.string("L") + wire.u32(1)
                   + wire.f64s([0.3, -0.1, 0.5]) + b"\x00\x00"),           # 3 values for omega1
        wire.frame(wire.DEMO_REQUEST, wire.u64(9) + wire.string("L") + wire.u32(1)
                   + wire.f64s([float("nan"), 0.0]) + b"\x00\x00"),        # NaN
        wire.frame(wire.DEMO_REQUEST, wire.u64(9) + wire.string("L") + wire.u32(9)
                   + wire.f64s([0.3, -0.1]) + b"\x00\x00"),                # no such space
    ]
    rng = random.Random(seed)
    frames += [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64))) for _ in range(40)]
    return frames


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--query", action="append", default=[], help="a queryable's key")
    p.add_argument("--put", action="append", default=[], help="a subscribed key")
    a = p.parse_args()
    session = wire.open_client(a.connect)
    frames = bad_frames()
    report = {"sent": len(frames), "queries": {}, "puts": {}}
    for key in a.query:
        codes = {}
        for f in frames:
            got = "no reply"
            for reply in session.get(key, payload=f, timeout=5.0):
                if reply.ok is None:
                    got = "zenoh error"
                    continue
                e = wire.decode_error(reply.ok.payload.to_bytes())
                got = "not an Error" if e is None else f"code {e[1]}"
            codes[got] = codes.get(got, 0) + 1
        report["queries"][key] = codes
    for key in a.put:
        for f in frames:
            session.put(key, f)
        report["puts"][key] = len(frames)
    session.close()
    print(json.dumps(report), flush=True)


if __name__ == "__main__":
    main()
