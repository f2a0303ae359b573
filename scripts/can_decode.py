#!/usr/bin/env python3
"""Decodes a candump log with cantools and a DBC: one JSON object per frame, on stdout.

An independent reading of our frames (the Rust side decodes with the code dbc-codegen
generated from the same DBC); `tests/tests/can_log_cantools.rs` compares the two.

Usage: can_decode.py DBC LOG
"""
import json
import sys

import cantools
from cantools.logreader import Parser


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    dbc, log = sys.argv[1], sys.argv[2]
    db = cantools.database.load_file(dbc)
    out = []
    with open(log, encoding="ascii") as f:
        for frame in Parser(f):
            message = db.get_message_by_frame_id(frame.frame_id)
            signals = message.decode(frame.data, decode_choices=False, scaling=True)
            out.append({"id": frame.frame_id, "name": message.name, "signals": signals})
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
