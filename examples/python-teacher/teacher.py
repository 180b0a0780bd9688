"""A procedural teacher of omega1 for the sgim fleet, written against docs/protocol.md with the
eclipse-zenoh package: to move the blue object to a goal, touch the object where it starts, then
touch the goal (the paper's ProceduralTeacher1, section 4.3).

    python teacher.py --connect tcp/127.0.0.1:7447 --name PyTeacher

It prints one JSON line {"ready": ...} once it serves, and counts what it served and refused."""

import argparse
import json
import signal
import sys
import threading

import sgim_wire as wire

OMEGA0, OMEGA1 = 0, 1


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the broker's endpoint")
    p.add_argument("--name", default="PyTeacher")
    p.add_argument("--blue", default="0.25,-0.10",
                   help="the blue object's initial place (configs/setups/simulation.toml)")
    a = p.parse_args()
    blue = [float(v) for v in a.blue.split(",")]
    counts = {"served": 0, "refused": 0}
    lock = threading.Lock()

    session = wire.open_client(a.connect)
    base = f"sgim/teachers/{a.name}"

    def on_info(query):
        # The announcement's name must be the token's (docs/protocol.md).
        query.reply(query.key_expr, wire.announcement(a.name, wire.PROCEDURE, [OMEGA1]))

    def on_demo(query):
        data = query.payload.to_bytes() if query.payload is not None else b""
        try:
            r = wire.decode_demo_request(data)
            if r["space"] != OMEGA1:
                raise wire.Refused(wire.NOT_MY_DOMAIN, f"{a.name} teaches omega1 only",
                                   r["request_id"])
            answer = wire.procedure_reply(r["request_id"], a.name, r["space"], r["goal"],
                                          [OMEGA0, OMEGA0], [blue, r["goal"]])
            key = "served"
        except wire.Refused as e:
            # An error is an ordinary reply carrying Message::Error on the query's key.
            answer = wire.error(e.request_id, e.code, str(e))
            key = "refused"
            print(f"refused a request: {e}", file=sys.stderr, flush=True)
        with lock:
            counts[key] += 1
        query.reply(query.key_expr, answer)

    # Queryables first, then the token: the broker asks for the announcement when the token
    # appears (docs/protocol.md).
    info = session.declare_queryable(f"{base}/info", on_info)
    demo = session.declare_queryable(f"{base}/demo", on_demo)
    token = session.liveliness().declare_token(base)
    print(json.dumps({"ready": {"teacher": a.name}}), flush=True)

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    stop.wait()
    token.undeclare()
    demo.undeclare()
    info.undeclare()
    session.close()
    with lock:
        print(json.dumps({"stopped": counts}), flush=True)


if __name__ == "__main__":
    main()
