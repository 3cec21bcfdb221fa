#!/usr/bin/env python3
"""Cuts a ULog after its header, definitions and a prefix of its data section, at a message boundary.

  cut_ulog.py IN OUT --until-type C        # up to and including the first message of that type
  cut_ulog.py IN OUT --until-seconds 122 --topic sensor_combined
                                            # up to the first data message of TOPIC later than that

The bytes kept are the input's first bytes, unchanged: the result is a valid ULog that ends where a
message ends (src/io/ulog_reader.cpp reads it to its end without a warning). Refuses logs whose flag
bits announce appended data (their offsets would point past the cut).
"""
import argparse
import struct
import sys


def messages(b):
    pos = 16
    while pos + 3 <= len(b):
        size, typ = struct.unpack_from("<HB", b, pos)
        if pos + 3 + size > len(b):
            return
        yield pos, chr(typ), b[pos + 3 : pos + 3 + size]
        pos += 3 + size


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--until-type")
    ap.add_argument("--until-seconds", type=float)
    ap.add_argument("--topic")
    a = ap.parse_args()
    b = open(a.input, "rb").read()
    if b[:7] != b"ULog\x01\x12\x35":
        sys.exit("not a ULog")
    ids = set()
    end = None
    for pos, typ, body in messages(b):
        if typ == "B" and body[8] & 1 and any(struct.unpack_from("<3Q", body, 16)):
            sys.exit("appended data: not cut")
        if typ == "A" and body[3:].decode() == a.topic:
            ids.add(struct.unpack_from("<H", body, 1)[0])
        if a.until_type and typ == a.until_type:
            end = pos + 3 + len(body)
            break
        if a.until_seconds is not None and typ == "D" and struct.unpack_from("<H", body, 0)[0] in ids:
            if struct.unpack_from("<Q", body, 2)[0] * 1e-6 > a.until_seconds:
                end = pos
                break
    if end is None:
        sys.exit("the condition is never met")
    open(a.output, "wb").write(b[:end])
    print(f"{a.output}: the first {end} of {len(b)} bytes")


if __name__ == "__main__":
    main()
