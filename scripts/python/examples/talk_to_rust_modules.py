#!/usr/bin/env python3
"""A tour of iolite_ports against running Rust modules, and the check the system test
``tests/python_ports.rs`` runs.

It reads one stereo frame (``--stereo``, e.g. data-player's ``/yarpdataplayer/stereo:o``),
calls an RPC port (``--rpc``, e.g. memory's ``/memory/rpc``, with ``--request``), writes a
cloud, a blob list and a Bottle on ``<--out>/cloud:o``, ``/blobs:o`` and ``/notes:o`` once a
reader is there, and serves ``<--out>/rpc`` (``sum`` of numbers) until one request came.
Each step prints one JSON line.
"""

import argparse
import json
import sys
import time

import numpy as np

import iolite_ports as io


def wait_for_reader(writer, timeout):
    deadline = time.monotonic() + timeout
    while writer.readers() == 0:
        if time.monotonic() > deadline:
            raise SystemExit(f"{writer.port}: no reader within {timeout} s")
        time.sleep(0.01)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--stereo", required=True)
    p.add_argument("--rpc", required=True)
    p.add_argument("--request", default="[ask] (all)")
    p.add_argument("--out", default="/py")
    p.add_argument("--timeout", type=float, default=20.0)
    args = p.parse_args(argv)
    domain = io.Domain(node_name="talk_to_rust_modules")

    stereo = domain.reader(args.stereo, "stereo")
    frame = stereo.read(timeout=args.timeout)
    if frame is None:
        raise SystemExit(f"no stereo frame on {args.stereo} within {args.timeout} s")
    left, right = frame.data
    print(json.dumps({
        "stereo": {
            "seq": frame.envelope[0], "stamp": frame.envelope[1],
            "left_stamp": frame.header.left.stamp, "right_stamp": frame.header.right.stamp,
            "head": list(frame.header.head), "torso": list(frame.header.torso),
            "left_shape": list(left.shape), "left_sum": int(left.astype(np.int64).sum()),
            "right_sum": int(right.astype(np.int64).sum()),
        }
    }), flush=True)

    reply = domain.rpc_client(args.rpc).call(args.request)
    print(json.dumps({"rpc": io.to_text(reply), "ack": io.is_ack(reply)}), flush=True)

    cloud = domain.writer(args.out + "/cloud:o", "cloud", initial_len=64)
    blobs = domain.writer(args.out + "/blobs:o", "blobs")
    notes = domain.writer(args.out + "/notes:o", "bottle")
    for w in (cloud, blobs, notes):
        wait_for_reader(w, args.timeout)
    points = np.array([[-0.3 + 0.001 * i, 0.1, 0.05] for i in range(40)], dtype=np.float32)
    reached = [
        cloud.write_cloud(points, seq=frame.envelope[0], stamp=frame.envelope[1]),
        blobs.write_blobs([{"tlx": 10, "tly": 20, "brx": 50, "bry": 60, "id": 1, "area": 900}],
                          320, 240, seq=frame.envelope[0], stamp=frame.envelope[1]),
        notes.write_bottle(["detected", io.Vocab("ok"), ["score", 0.75], "two words"],
                           seq=frame.envelope[0], stamp=frame.envelope[1]),
    ]
    print(json.dumps({"written": reached}), flush=True)

    server = domain.rpc_server(args.out + "/rpc")
    print(json.dumps({"serving": args.out + "/rpc"}), flush=True)

    def handle(request):
        if request and request[0] == "sum":
            return [io.Vocab("ack"), float(sum(request[1:]))]
        return [io.Vocab("nack"), "unknown request"]

    deadline = time.monotonic() + args.timeout
    while server.serve(handle, timeout=0.1) == 0:
        if time.monotonic() > deadline:
            raise SystemExit(f"no request on {args.out}/rpc within {args.timeout} s")
    print(json.dumps({"served": 1}), flush=True)
    time.sleep(0.2)  # let the client take its reply before the server goes
    return 0


if __name__ == "__main__":
    sys.exit(main())
