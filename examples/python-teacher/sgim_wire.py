"""The fleet's frames, written from docs/protocol.md alone: a 2-byte version, then one Message
in bincode 2's layout with fixed-size little-endian integers. Only what a teacher needs."""

import json
import math
import struct

VERSION = 2

# Message variants (docs/protocol.md, "Messages").
DEMO_REQUEST, DEMO_REPLY, ERROR, TEACHER_ANNOUNCEMENT = 0, 1, 2, 3
# ErrorCode variants.
VERSION_ERR, MALFORMED, DIMENSIONS, NOT_FINITE, TOO_LARGE, NO_TEACHER, NOT_MY_DOMAIN, TIMEOUT, INTERNAL = range(9)
# Space dimensions, omega0..omega5.
DIMS = [2, 2, 2, 4, 3, 4]
ACTION, PROCEDURE = 0, 1
MAX_FRAME = 1 << 20


class Refused(Exception):
    """A frame this process will not take: `code` is the ErrorCode to answer with."""

    def __init__(self, code, message, request_id=0):
        super().__init__(message)
        self.code = code
        # The request's id when the frame decoded that far (0 otherwise, as the protocol says).
        self.request_id = request_id


class Reader:
    def __init__(self, data):
        self.data, self.at = data, 0

    def take(self, n):
        if self.at + n > len(self.data):
            raise Refused(MALFORMED, f"frame ends at byte {len(self.data)}, {n} more wanted")
        b = self.data[self.at:self.at + n]
        self.at += n
        return b

    def u8(self):
        return self.take(1)[0]

    def u32(self):
        return struct.unpack("<I", self.take(4))[0]

    def u64(self):
        return struct.unpack("<Q", self.take(8))[0]

    def f64(self):
        return struct.unpack("<d", self.take(8))[0]

    def string(self):
        n = self.u64()
        if n > MAX_FRAME:
            raise Refused(MALFORMED, f"a string of {n} bytes")
        try:
            return self.take(n).decode("utf-8")
        except UnicodeDecodeError as e:
            raise Refused(MALFORMED, f"a string that is not UTF-8: {e}")

    def f64s(self):
        n = self.u64()
        if n > MAX_FRAME // 8:
            raise Refused(MALFORMED, f"a vector of {n} values")
        return [self.f64() for _ in range(n)]

    def option(self, read):
        tag = self.u8()
        if tag == 0:
            return None
        if tag == 1:
            return read()
        raise Refused(MALFORMED, f"option tag {tag}")

    def space(self):
        s = self.u32()
        if s >= len(DIMS):
            raise Refused(MALFORMED, f"space {s}")
        return s


def u32(v):
    return struct.pack("<I", v)


def u64(v):
    return struct.pack("<Q", v)


def string(s):
    b = s.encode("utf-8")
    return u64(len(b)) + b


def f64s(values):
    return u64(len(values)) + b"".join(struct.pack("<d", v) for v in values)


def frame(variant, body):
    return struct.pack("<H", VERSION) + u32(variant) + body


def decode_demo_request(data):
    """A DemoRequest frame as a dict; raises Refused with the code to answer."""
    if len(data) > MAX_FRAME:
        raise Refused(TOO_LARGE, f"a frame of {len(data)} bytes")
    r = Reader(data)
    version = struct.unpack("<H", r.take(2))[0]
    if version != VERSION:
        raise Refused(VERSION_ERR, f"protocol version {version}, this teacher speaks {VERSION}")
    variant = r.u32()
    if variant != DEMO_REQUEST:
        raise Refused(MALFORMED, f"message {variant}, a DemoRequest (0) expected")
    request_id = r.u64()
    learner = r.string()
    space = r.space()
    goal = r.f64s()
    kind = r.option(r.u32)
    teacher = r.option(r.string)
    if r.at != len(data):
        raise Refused(MALFORMED, f"{len(data) - r.at} bytes after the message")
    if len(goal) != DIMS[space]:
        raise Refused(DIMENSIONS, f"a goal of {len(goal)} values for omega{space}", request_id)
    if not all(math.isfinite(v) for v in goal):
        raise Refused(NOT_FINITE, "a goal value that is not finite", request_id)
    return dict(request_id=request_id, learner=learner, space=space, goal=goal, kind=kind,
                teacher=teacher)


def announcement(name, kind, domains):
    return frame(TEACHER_ANNOUNCEMENT,
                 string(name) + u32(kind) + u64(len(domains)) + b"".join(u32(d) for d in domains))


def procedure_reply(request_id, teacher, space, outcome, spaces, subgoals):
    body = (u64(request_id) + string(teacher) + u32(space) + f64s(outcome)
            + u32(PROCEDURE) + u32(spaces[0]) + u32(spaces[1])
            + f64s(subgoals[0]) + f64s(subgoals[1]))
    return frame(DEMO_REPLY, body)


def error(request_id, code, message):
    return frame(ERROR, u64(request_id) + u32(code) + string(message))


def decode_error(data):
    """An Error frame's (request_id, code, message), or None for another message."""
    r = Reader(data)
    r.take(2)
    if r.u32() != ERROR:
        return None
    return r.u64(), r.u32(), r.string()


def open_client(connect):
    """A zenoh session, client of the broker's router at `connect`, never multicasting (a fleet
    names its endpoints: docs/fleet.md)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return zenoh.open(conf)
