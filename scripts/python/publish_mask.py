#!/usr/bin/env python3
"""Publish instance masks (label images) on an iolite port from Python.

This is the example an external detector starts from: it writes an iolite ``Image``
message in ``mono8`` (one instance id a pixel, 0 for the background) on a port such as
``/detector/masks:o``, which ``mask-segmentation --source external`` reads.

Two modes:

* synthetic (default): draws ``--objects`` shapes of ids 1..N (odd ids filled squares, even
  ids discs) on a ``--width`` x ``--height`` image, and publishes ``--count`` frames with
  seq 0..count-1 and the current time as stamp, one every ``--period`` seconds;
* ``--input PORT``: a toy detector. It reads rgb8 images from PORT (the left camera,
  ``/icub/camcalib/left/out``), labels the connected regions whose colour stands out from
  the dominant one (the table) and publishes one mask per image with **that image's
  envelope** (seq, stamp), as a real detector must, so the reader can pair the mask with
  the image it came from.

It is written on the ``iolite_ports`` package beside it (``pip install scripts/python``;
run from the repository it also works uninstalled), which needs the iceoryx2 Python bindings
(``iceoryx2==0.10.0``, the exact version the Rust side is built with: shared memory records
the version) and numpy. See README.md beside this file for the message layout.
"""

import argparse
import math
import os
import sys
import time

import iceoryx2 as iox2
import numpy as np

# The package beside this script: Python puts the script's folder first on sys.path, so it
# is found installed or not.
import iolite_ports as io


# -- Synthetic masks ---------------------------------------------------------------------------


def draw_shapes(width: int, height: int, objects: int, seq: int) -> bytearray:
    """The synthetic label image of frame ``seq``.

    The image is cut into ``objects`` vertical strips of ``sw = width // objects`` columns.
    Object ``k`` (1..N) is centred in strip k-1 at ``cx = (k-1)*sw + sw//2`` and at
    ``cy = height//2 + seq % 8 - 4`` (it bobs with the frame number), with half size
    ``r = min(sw, height) * 3 // 8``. Odd ids are filled squares (``|x-cx| <= r`` and
    ``|y-cy| <= r``), even ids discs (``(x-cx)^2 + (y-cy)^2 <= r^2``). Everything else is 0.
    The Rust system test checks every pixel against this rule.
    """
    labels = bytearray(width * height)
    sw = width // objects
    r = min(sw, height) * 3 // 8
    cy = height // 2 + seq % 8 - 4
    for k in range(1, objects + 1):
        cx = (k - 1) * sw + sw // 2
        for y in range(cy - r, cy + r + 1):
            # Half width of the shape on this row: the whole square, or the disc's chord.
            half = r if k % 2 == 1 else math.isqrt(r * r - (y - cy) ** 2)
            start = y * width + cx - half
            labels[start : start + 2 * half + 1] = bytes([k]) * (2 * half + 1)
    return labels


def run_synthetic(domain, args) -> None:
    """Publishes ``args.count`` synthetic frames (forever when 0), then returns."""
    if not 1 <= args.objects <= 255 or args.width // args.objects < 4:
        raise SystemExit("--objects must be 1..255 and leave strips of at least 4 columns")
    if args.height < 32:
        raise SystemExit("--height must be at least 32 (the shapes bob by 4 rows)")
    masks = domain.writer(args.port, "image", initial_len=args.width * args.height)
    deadline = time.monotonic() + args.wait_readers_timeout
    while masks.readers() < args.wait_readers:
        if time.monotonic() > deadline:
            raise SystemExit(f"{args.port}: fewer than {args.wait_readers} reader(s) came")
        domain.node.wait(iox2.Duration.from_millis(10))
    try:
        seq = 0
        while args.count == 0 or seq < args.count:
            labels = draw_shapes(args.width, args.height, args.objects, seq)
            image = np.frombuffer(bytes(labels), dtype=np.uint8).reshape(args.height, args.width)
            # A real detector copies the envelope of the camera image it ran on; here the
            # frame number and the time of sending stand in for it.
            reached = masks.write_image(image, seq=seq, stamp=time.time())
            print(f"sent seq {seq} to {reached} reader(s)", flush=True)
            seq += 1
            # Sleep until the next frame, also after the last one, so readers have a period
            # to take it; raises NodeWaitFailure on SIGINT / SIGTERM.
            domain.node.wait(iox2.Duration.from_secs_f64(args.period))
    except iox2.NodeWaitFailure:
        pass  # Ctrl-C or SIGTERM: a normal end
    finally:
        masks.close()


# -- The toy detector (--input) ----------------------------------------------------------------


def coloured_regions(rgb, min_contrast: float, min_area: int):
    """Labels the 4-connected regions of an H x W x 3 uint8 array whose colour stands out.

    Colours are compared by chromaticity, ``(r, g) / (r + g + b)``, which ignores shading:
    a pixel is foreground when its chromaticity is more than ``min_contrast`` (L1) from the
    median one of the image, i.e. the colour of whatever covers most of it (the table).
    Grey, dull or table-coloured pixels are background. Regions are found on runs of
    foreground pixels (a run joins those of the row above it that it touches), numbered
    1..255 in the order of their first run (row by row); regions smaller than ``min_area``
    pixels are dropped. Returns the H x W uint8 label image.
    """
    h, w, _ = rgb.shape
    c = rgb.astype(np.float32)
    chroma = c[:, :, :2] / (c.sum(axis=2, keepdims=True) + 1.0)
    dominant = np.median(chroma.reshape(-1, 2), axis=0)
    fg = np.abs(chroma - dominant).sum(axis=2) > min_contrast
    parent = []  # union-find over runs

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    runs = []  # (row, start, end_exclusive, run index)
    previous = []
    for y in range(h):
        edges = np.flatnonzero(np.diff(np.concatenate(([0], fg[y].view(np.int8), [0]))))
        current = []
        for s, e in zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True):
            i = len(parent)
            parent.append(i)
            for ps, pe, pi in previous:
                if ps < e and s < pe:  # the runs share a column
                    a, b = find(i), find(pi)
                    parent[max(a, b)] = min(a, b)
            current.append((s, e, i))
            runs.append((y, s, e, i))
        previous = current

    area = {}
    for _, s, e, i in runs:
        root = find(i)
        area[root] = area.get(root, 0) + e - s
    ids = {}
    labels = np.zeros((h, w), dtype=np.uint8)
    for y, s, e, i in runs:
        root = find(i)
        if area[root] < min_area:
            continue
        if root not in ids:
            if len(ids) == 255:
                continue  # a mono8 label image holds ids 1..255
            ids[root] = len(ids) + 1
        labels[y, s:e] = ids[root]
    return labels


def run_detector(domain, args) -> None:
    """Publishes one mask per rgb8 image of ``args.input``, with the image's envelope, until
    ``args.count`` masks were sent (forever when 0) or SIGINT / SIGTERM."""
    camera = domain.reader(args.input, "image")
    masks = None
    sent = 0
    try:
        while args.count == 0 or sent < args.count:
            # Sleeps until the camera's writer signals a frame; a signal during the wait
            # raises ListenerWaitError(InterruptSignal), node.wait NodeWaitFailure for one
            # that came while we were busy.
            frame = camera.read(timeout=0.1)
            if frame is None:
                domain.node.wait(iox2.Duration.from_millis(0))
                continue
            seq, stamp = frame.envelope
            if frame.header.format != io.RGB8:
                print(f"skipping seq {seq}: not an rgb8 image", file=sys.stderr)
                continue
            labels = coloured_regions(frame.data, args.min_contrast, args.min_area)
            if masks is None:
                masks = domain.writer(args.port, "image", initial_len=labels.size)
            reached = masks.write_image(labels, seq=seq, stamp=stamp)
            print(f"sent seq {seq} to {reached} reader(s)", flush=True)
            sent += 1
    except iox2.NodeWaitFailure:
        pass  # Ctrl-C or SIGTERM: a normal end
    except iox2.ListenerWaitError as e:
        if "InterruptSignal" not in str(e):
            raise  # a real failure; an interrupted wait is a normal end
    finally:
        if masks is not None:
            masks.close()
        camera.close()


# -- Command line ------------------------------------------------------------------------------


def parse_args(argv):
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--port", default="/detector/masks:o", help="the port written (%(default)s)")
    p.add_argument(
        "--domain",
        default=os.environ.get("IOLITE_DOMAIN", ""),
        help="iolite domain (default: $IOLITE_DOMAIN, else the shared default one)",
    )
    p.add_argument("--width", type=int, default=320, help="synthetic image width (%(default)s)")
    p.add_argument("--height", type=int, default=240, help="synthetic height (%(default)s)")
    p.add_argument("--objects", type=int, default=3, help="synthetic objects (%(default)s)")
    p.add_argument(
        "--count", type=int, default=100, help="masks to send, 0 for no end (%(default)s)"
    )
    p.add_argument("--period", type=float, default=0.1, help="seconds a frame (%(default)s)")
    p.add_argument(
        "--wait-readers",
        type=int,
        default=0,
        help="synthetic: wait for this many readers before the first frame (%(default)s)",
    )
    p.add_argument("--wait-readers-timeout", type=float, default=10.0, help="seconds (%(default)s)")
    p.add_argument(
        "--input",
        metavar="PORT",
        nargs="?",
        const="/icub/camcalib/left/out",
        help="toy detector: read rgb8 images from PORT (%(const)s when no PORT is given)",
    )
    p.add_argument(
        "--min-contrast",
        type=float,
        default=0.1,
        help="--input: chromaticity distance from the dominant colour (%(default)s)",
    )
    p.add_argument("--min-area", type=int, default=50, help="--input: pixels (%(default)s)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    """Parses the flags, creates the node and runs the chosen mode."""
    args = parse_args(argv)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    try:
        domain = io.Domain(args.domain, node_name="publish_mask")
    except io.PortError as e:
        raise SystemExit(str(e)) from None
    if args.input:
        run_detector(domain, args)
    else:
        run_synthetic(domain, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
