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

Only the iceoryx2 Python bindings are needed (``iceoryx2==0.10.0``, the exact version the
Rust side is built with: shared memory records the version); ``--input`` also needs numpy.
See README.md beside this file for the message layout.
"""

import argparse
import ctypes
import math
import os
import re
import sys
import time

import iceoryx2 as iox2

# -- The message layout (iolite-ports, ports/src/message.rs) ----------------------------------

#: Pixel format codes of ``ImageHeader.format``.
RGB8, MONO8, FLOAT32 = 1, 2, 3


class Envelope(ctypes.Structure):
    """YARP's envelope: sequence number and capture time (seconds)."""

    _fields_ = [("seq", ctypes.c_uint64), ("stamp", ctypes.c_double)]


class ImageHeader(ctypes.Structure):
    """The user header of an iolite ``Image`` message (``#[repr(C)]``, 32 bytes, align 8).

    Offsets: 0 envelope.seq u64, 8 envelope.stamp f64, 16 width u32, 20 height u32,
    24 format u32, 28 row_bytes u32. The payload that follows is a slice of ``u8``:
    ``row_bytes * height`` bytes, rows top to bottom.
    """

    _fields_ = [
        ("envelope", Envelope),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("format", ctypes.c_uint32),
        ("row_bytes", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name; it must equal Rust's ``#[type_name("iolite::ImageHeader")]``
        or the service refuses to open (``IncompatibleTypes``)."""
        return "iolite::ImageHeader"


# iceoryx2 also compares size and alignment of the header with those the Rust side stored.
assert ctypes.sizeof(ImageHeader) == 32 and ctypes.alignment(ImageHeader) == 8

#: The payload: a dynamic slice of bytes. iceoryx2 names ``ctypes.c_uint8`` "u8", the name
#: Rust registers for the elements of ``[u8]``.
Payload = iox2.Slice[ctypes.c_uint8]

# -- Domains and ports, as iolite-ports opens them (ports/src/domain.rs, stream.rs) -----------


def domain_config(name: str):
    """The iceoryx2 config of an iolite domain.

    iolite starts from iceoryx2's built-in defaults (it reads no iceoryx2.toml) and, for a
    named domain, only changes the file prefix to ``iol<name>_``; the default domain (no or
    an empty name) keeps iceoryx2's own prefix ``iox2_``.
    """
    config = iox2.config.default()
    if name:
        if not re.fullmatch(r"[A-Za-z0-9_-]{1,32}", name):
            raise SystemExit(f"bad domain {name!r}: 1 to 32 letters, digits, '-' or '_'")
        config.global_cfg.prefix = iox2.FileName.new(f"iol{name}_")
    return config


def open_image_service(node, port: str):
    """Opens (or creates) the publish-subscribe service of an ``Image`` port.

    The service name is the port name itself. The settings are those iolite creates image
    ports with (``Qos::for_kind(Image)``): latest-wins (safe overflow), reader queues of at
    most 4, 2 borrowed samples, 8 readers, 2 writers, no history. Whichever side creates the
    port first fixes them; opening an existing port only requires them.
    """
    return (
        node.service_builder(iox2.ServiceName.new(port))
        .publish_subscribe(Payload)
        .user_header(ImageHeader)
        .enable_safe_overflow(True)
        .subscriber_max_buffer_size(4)
        .subscriber_max_borrowed_samples(2)
        .max_subscribers(8)
        .max_publishers(2)
        .history_size(0)
        .open_or_create()
    )


def open_wake_events(node, port: str):
    """Opens the event service of the same name through which iolite writers wake blocked
    readers after each message (32 listeners, 16 notifiers, as iolite creates it)."""
    return (
        node.service_builder(iox2.ServiceName.new(port))
        .event()
        .max_listeners(32)
        .max_notifiers(16)
        .open_or_create()
    )


class MaskPublisher:
    """A writer of mono8 label images on one iolite port."""

    def __init__(self, node, port: str, width: int, height: int):
        self.service = open_image_service(node, port)
        self.publisher = (
            self.service.publisher_builder()
            .initial_max_slice_len(width * height)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )
        self.notifier = open_wake_events(node, port).notifier_builder().create()

    def readers(self) -> int:
        """How many readers the port has now."""
        return self.service.dynamic_config.number_of_subscribers

    def publish(self, labels: bytes, width: int, height: int, seq: int, stamp: float) -> int:
        """Sends one label image (``width * height`` bytes, row by row) with the envelope
        (seq, stamp); returns the number of readers it reached."""
        assert len(labels) == width * height
        sample = self.publisher.loan_slice_uninit(width * height)  # in shared memory
        header = ImageHeader(Envelope(seq, stamp), width, height, MONO8, width)
        ctypes.memmove(sample.user_header_ptr, ctypes.byref(header), ctypes.sizeof(header))
        ctypes.memmove(sample.payload_ptr, bytes(labels), len(labels))
        reached = sample.assume_init().send()
        self.notifier.notify()  # wake readers blocked in Subscriber::receive
        return reached

    def close(self):
        """Releases the ports (also done when the object is collected)."""
        self.notifier.delete()
        self.publisher.delete()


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


def run_synthetic(node, args) -> None:
    """Publishes ``args.count`` synthetic frames (forever when 0), then returns."""
    if not 1 <= args.objects <= 255 or args.width // args.objects < 4:
        raise SystemExit("--objects must be 1..255 and leave strips of at least 4 columns")
    if args.height < 32:
        raise SystemExit("--height must be at least 32 (the shapes bob by 4 rows)")
    masks = MaskPublisher(node, args.port, args.width, args.height)
    deadline = time.monotonic() + args.wait_readers_timeout
    while masks.readers() < args.wait_readers:
        if time.monotonic() > deadline:
            raise SystemExit(f"{args.port}: fewer than {args.wait_readers} reader(s) came")
        node.wait(iox2.Duration.from_millis(10))
    try:
        seq = 0
        while args.count == 0 or seq < args.count:
            labels = draw_shapes(args.width, args.height, args.objects, seq)
            # A real detector copies the envelope of the camera image it ran on; here the
            # frame number and the time of sending stand in for it.
            reached = masks.publish(labels, args.width, args.height, seq, time.time())
            print(f"sent seq {seq} to {reached} reader(s)", flush=True)
            seq += 1
            # Sleep until the next frame, also after the last one, so readers have a period
            # to take it; raises NodeWaitFailure on SIGINT / SIGTERM.
            node.wait(iox2.Duration.from_secs_f64(args.period))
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
    import numpy as np  # only this mode needs numpy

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


def run_detector(node, args) -> None:
    """Publishes one mask per rgb8 image of ``args.input``, with the image's envelope, until
    ``args.count`` masks were sent (forever when 0) or SIGINT / SIGTERM."""
    import numpy as np

    camera = open_image_service(node, args.input)
    images = camera.subscriber_builder().buffer_size(1).create()
    wake = open_wake_events(node, args.input).listener_builder().create()
    masks = None
    sent = 0
    try:
        while args.count == 0 or sent < args.count:
            sample = images.receive()
            if sample is None:
                # Sleep until the camera's writer signals a frame (or 100 ms pass). A signal
                # during the wait raises ListenerWaitError(InterruptSignal); node.wait
                # raises NodeWaitFailure for one that came while we were busy.
                wake.timed_wait(iox2.Duration.from_millis(100))
                node.wait(iox2.Duration.from_millis(0))
                continue
            head = sample.user_header().contents
            w, h, row_bytes = head.width, head.height, head.row_bytes
            envelope = (head.envelope.seq, head.envelope.stamp)
            if head.format != RGB8 or row_bytes < 3 * w or sample.payload().len() < row_bytes * h:
                print(f"skipping seq {envelope[0]}: not a valid rgb8 image", file=sys.stderr)
                sample.delete()
                continue
            view = sample.payload().as_memory_view()
            rows = np.frombuffer(view, dtype=np.uint8, count=row_bytes * h)
            rgb = rows.reshape(h, row_bytes)[:, : 3 * w].reshape(h, w, 3)
            labels = coloured_regions(rgb, args.min_contrast, args.min_area)
            del rgb, rows, view
            sample.delete()  # give the camera's shared memory back before publishing
            if masks is None:
                masks = MaskPublisher(node, args.port, w, h)
            reached = masks.publish(labels.tobytes(), w, h, *envelope)
            print(f"sent seq {envelope[0]} to {reached} reader(s)", flush=True)
            sent += 1
    except iox2.NodeWaitFailure:
        pass  # Ctrl-C or SIGTERM: a normal end
    except iox2.ListenerWaitError as e:
        if "InterruptSignal" not in str(e):
            raise  # a real failure; an interrupted wait is a normal end
    finally:
        if masks is not None:
            masks.close()
        wake.delete()
        images.delete()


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
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new("publish_mask"))
        .config(domain_config(args.domain))
        .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
        .create(iox2.ServiceType.Ipc)
    )
    if args.input:
        run_detector(node, args)
    else:
        run_synthetic(node, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
