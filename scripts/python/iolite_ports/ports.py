"""Domains, streaming ports and RPC ports, opened the way the Rust side (``iolite-ports``)
opens them, so either side may start first.

- A **domain** is iceoryx2's built-in default config with the file prefix ``iol<name>_`` (the
  default domain keeps ``iox2_``); ``$IOLITE_DOMAIN`` names it as for every iolite binary.
- A **streaming port** is a publish-subscribe service named after the port (latest wins;
  reader queues of at most 4 for camera-sized kinds, 16 for the rest; 8 readers, 2 writers,
  no history) plus an event service of the same name through which writers wake readers.
- An **RPC port** is a request-response service of UTF-8 Bottle text both ways, plus the
  event services ``<port>#req`` (wakes the server) and ``<port>#rep`` (wakes the clients).
"""

import ctypes
import os
import re
import time
from collections import namedtuple

import iceoryx2 as iox2
import numpy as np

from . import bottle as _bottle
from .messages import (
    BYTES_PER_PIXEL,
    FLOAT32,
    KINDS,
    MONO8,
    RGB8,
    Blob,
    BlobsHeader,
    BottleHeader,
    CameraView,
    CloudHeader,
    Envelope,
    ImageHeader,
    ImageInfo,
    JointsHeader,
    StereoHeader,
)

#: A message read from a port: ``envelope`` is ``(seq, stamp)``, ``header`` the ctypes
#: header, ``data`` what the kind carries (see :meth:`Reader.read`).
Message = namedtuple("Message", "envelope header data")

#: The numpy layout of a cloud's points (16 bytes each).
CLOUD_DTYPE = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1"), ("pad", "u1")]
)


class PortError(RuntimeError):
    """A port that cannot be opened, read or written, with the port's name and the reason."""


def _opened(port, what, make):
    """``make()``, with iceoryx2's own exceptions raised as :class:`PortError` naming the
    port and what was being done."""
    try:
        return make()
    except PortError:
        raise
    except Exception as e:  # iceoryx2 raises its own exception types
        raise PortError(f"{port}: {what}: {type(e).__name__}: {e}") from e


def domain_config(name: str):
    """The iceoryx2 config of the iolite domain ``name`` ('' for the default one)."""
    config = iox2.config.default()
    if name:
        if not re.fullmatch(r"[A-Za-z0-9_-]{1,32}", name):
            raise PortError(f"bad domain {name!r}: 1 to 32 letters, digits, '-' or '_'")
        config.global_cfg.prefix = iox2.FileName.new(f"iol{name}_")
    return config


def _duration(seconds: float):
    return iox2.Duration.from_secs_f64(max(0.0, seconds))


class Domain:
    """An iolite domain and this process's node in it."""

    def __init__(self, name=None, node_name="python"):
        self.name = os.environ.get("IOLITE_DOMAIN", "") if name is None else name
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .config(domain_config(self.name))
            .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
            .create(iox2.ServiceType.Ipc)
        )

    def reader(self, port: str, kind: str, depth: int = 1):
        """A :class:`Reader` of ``port``, whose messages are of ``kind`` (``image``,
        ``stereo``, ``cloud``, ``joints``, ``blobs`` or ``bottle``)."""
        return Reader(self, port, kind, depth)

    def writer(self, port: str, kind: str, initial_len: int = 1):
        """A :class:`Writer` of ``port``, sized for messages of ``initial_len`` elements
        (it grows when a bigger one comes)."""
        return Writer(self, port, kind, initial_len)

    def rpc_client(self, port: str):
        """An :class:`RpcClient` of the RPC port ``port`` (which must be served)."""
        return RpcClient(self, port)

    def rpc_server(self, port: str):
        """An :class:`RpcServer` serving ``port``."""
        return RpcServer(self, port)

    def _events(self, name: str):
        return (
            self.node.service_builder(iox2.ServiceName.new(name))
            .event()
            .max_listeners(32)
            .max_notifiers(16)
            .open_or_create()
        )

    def _stream(self, port: str, kind: str):
        if kind not in KINDS:
            raise PortError(f"{port}: unknown kind {kind!r} (one of {', '.join(KINDS)})")
        header, element, bulky = KINDS[kind]

        return _opened(
            port,
            f"cannot open it as a {kind} port (is it another kind?)",
            lambda: self.node.service_builder(iox2.ServiceName.new(port))
            .publish_subscribe(iox2.Slice[element])
            .user_header(header)
            .enable_safe_overflow(True)
            .subscriber_max_buffer_size(4 if bulky else 16)
            .subscriber_max_borrowed_samples(2)
            .max_subscribers(8)
            .max_publishers(2)
            .history_size(0)
            .open_or_create(),
        )


def _copy(ptr: int, n: int) -> bytes:
    return ctypes.string_at(ptr, n) if n else b""


def _image(info, raw: bytes):
    """The numpy array of one image: H x W x 3 uint8, H x W uint8 or H x W float32."""
    bpp = BYTES_PER_PIXEL.get(info.format)
    if bpp is None or info.row_bytes < info.width * bpp or len(raw) < info.row_bytes * info.height:
        raise PortError(f"an image of format {info.format} that does not fit its payload")
    rows = np.frombuffer(raw, dtype=np.uint8, count=info.row_bytes * info.height)
    rows = rows.reshape(info.height, info.row_bytes)[:, : info.width * bpp]
    if info.format == RGB8:
        return rows.reshape(info.height, info.width, 3).copy()
    if info.format == MONO8:
        return rows.copy()
    return rows.copy().view("<f4").reshape(info.height, info.width)


class Reader:
    """The reading end of a streaming port."""

    def __init__(self, domain: Domain, port: str, kind: str, depth: int = 1):
        self.port, self.kind = port, kind
        self._header, self._element, _ = KINDS[kind]
        self._domain = domain
        self._service = domain._stream(port, kind)
        self._subscriber = _opened(
            port,
            "cannot create a reader",
            lambda: self._service.subscriber_builder().buffer_size(depth).create(),
        )
        self._wake = domain._events(port).listener_builder().create()

    def read(self, timeout=None):
        """The next message, waiting up to ``timeout`` seconds (``None``: for ever, 0: do
        not wait); ``None`` when none came. ``data`` is, by kind: ``image`` an ndarray
        (H x W x 3 uint8 for rgb8, H x W uint8 for mono8, H x W float32 for disparity);
        ``stereo`` a pair of them (left, right), the encoders being in the header (``head``,
        ``torso``, degrees); ``cloud`` a structured array of :data:`CLOUD_DTYPE`; ``joints``
        a float64 array; ``blobs`` a list of dicts (``tlx tly brx bry id area``); ``bottle``
        the Bottle (a list)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            sample = self._subscriber.receive()
            if sample is not None:
                return self._decode(sample)
            if deadline is None:
                self._wake.timed_wait(_duration(0.1))
            else:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._wake.timed_wait(_duration(min(left, 0.1)))

    def read_latest(self):
        """The newest message queued, dropping older ones; ``None`` when none is."""
        newest = None
        while True:
            sample = self._subscriber.receive()
            if sample is None:
                return newest
            newest = self._decode(sample)

    def _decode(self, sample) -> Message:
        try:
            header = self._header.from_buffer_copy(
                _copy(sample.user_header_ptr, ctypes.sizeof(self._header))
            )
            raw = _copy(sample.payload_ptr, sample.payload().len() * ctypes.sizeof(self._element))
        finally:
            sample.delete()  # give the writer's shared memory back at once
        env = (header.envelope.seq, header.envelope.stamp)
        kind = self.kind
        if kind == "image":
            data = _image(header, raw)
        elif kind == "stereo":
            split = header.left.row_bytes * header.left.height
            data = (_image(header.left, raw[:split]), _image(header.right, raw[split:]))
        elif kind == "cloud":
            data = np.frombuffer(raw, dtype=CLOUD_DTYPE).copy()
        elif kind == "joints":
            data = np.frombuffer(raw, dtype="<f8").copy()
        elif kind == "blobs":
            n = len(raw) // ctypes.sizeof(Blob)
            blobs = (Blob * n).from_buffer_copy(raw)
            data = [{f: getattr(b, f) for f, _ in Blob._fields_} for b in blobs]
        else:
            data = _bottle.parse(raw.decode("utf-8"))
        return Message(env, header, data)

    def close(self):
        """Releases the port (also done when the object is collected)."""
        self._wake.delete()
        self._subscriber.delete()


def _image_info(array, stamp):
    """The geometry of an image array, and its bytes."""
    a = np.ascontiguousarray(array)
    if a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3:
        fmt = RGB8
    elif a.dtype == np.uint8 and a.ndim == 2:
        fmt = MONO8
    elif a.dtype == np.float32 and a.ndim == 2:
        fmt = FLOAT32
    else:
        raise PortError(
            f"an image must be H x W x 3 uint8, H x W uint8 or H x W float32, not {a.dtype} {a.shape}"
        )
    h, w = a.shape[:2]
    info = ImageInfo(stamp, w, h, fmt, w * BYTES_PER_PIXEL[fmt])
    return info, a.tobytes()


class Writer:
    """The writing end of a streaming port. Each ``write_*`` takes the envelope as
    ``seq`` and ``stamp``: pass those of the input the result was computed from (a mask
    computed on a camera image carries that image's), or leave them out for a counter and
    the current time."""

    def __init__(self, domain: Domain, port: str, kind: str, initial_len: int = 1):
        self.port, self.kind = port, kind
        self._header, self._element, _ = KINDS[kind]
        self._service = domain._stream(port, kind)
        self._publisher = _opened(
            port,
            "cannot create a writer",
            lambda: self._service.publisher_builder()
            .initial_max_slice_len(max(1, initial_len))
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create(),
        )
        self._wake = domain._events(port).notifier_builder().create()
        self._seq = 0

    def readers(self) -> int:
        """How many readers the port has now."""
        return self._service.dynamic_config.number_of_subscribers

    def _envelope(self, seq, stamp):
        if seq is None:
            seq = self._seq
        self._seq = seq + 1
        return Envelope(seq, time.time() if stamp is None else stamp)

    def _send(self, header, payload: bytes) -> int:
        n = len(payload) // ctypes.sizeof(self._element)
        sample = self._publisher.loan_slice_uninit(n)
        ctypes.memmove(sample.user_header_ptr, ctypes.byref(header), ctypes.sizeof(header))
        if payload:
            ctypes.memmove(sample.payload_ptr, payload, len(payload))
        reached = sample.assume_init().send()
        self._wake.notify()
        return reached

    def _check(self, kind):
        if self.kind != kind:
            raise PortError(f"{self.port} is a {self.kind} port, not a {kind} one")

    def write_image(self, array, seq=None, stamp=None) -> int:
        """Sends an image (H x W x 3 uint8, H x W uint8 labels or H x W float32
        disparity); returns the number of readers reached."""
        self._check("image")
        env = self._envelope(seq, stamp)
        info, raw = _image_info(array, env.stamp)
        header = ImageHeader(env, info.width, info.height, info.format, info.row_bytes)
        return self._send(header, raw)

    def write_stereo(self, left, right, head=(0,) * 6, torso=(0,) * 3, seq=None, stamp=None,
                     head_stamp=None, torso_stamp=None) -> int:
        """Sends a stereo frame: both images and the encoders read with them (degrees)."""
        self._check("stereo")
        env = self._envelope(seq, stamp)
        li, lraw = _image_info(left, env.stamp)
        ri, rraw = _image_info(right, env.stamp)
        header = StereoHeader(
            env, li, ri, (ctypes.c_double * 6)(*head), (ctypes.c_double * 3)(*torso),
            env.stamp if head_stamp is None else head_stamp,
            env.stamp if torso_stamp is None else torso_stamp,
        )
        return self._send(header, lraw + rraw)

    def write_cloud(self, points, view=None, seq=None, stamp=None) -> int:
        """Sends a cloud: a structured array of :data:`CLOUD_DTYPE`, or an N x 3 float array
        (metres, grey points). ``view`` is a :class:`CameraView` or ``None``."""
        self._check("cloud")
        p = np.asarray(points)
        if p.dtype != CLOUD_DTYPE:
            if p.ndim != 2 or p.shape[1] != 3:
                raise PortError("a cloud is a CLOUD_DTYPE array or an N x 3 array of x y z")
            if not np.isfinite(p).all():
                raise PortError("a cloud's points must be finite")
            q = np.zeros(len(p), dtype=CLOUD_DTYPE)
            q["x"], q["y"], q["z"] = p[:, 0], p[:, 1], p[:, 2]
            q["r"] = q["g"] = q["b"] = 128
            p = q
        header = CloudHeader(self._envelope(seq, stamp), view or CameraView())
        return self._send(header, np.ascontiguousarray(p).tobytes())

    def write_joints(self, values, seq=None, stamp=None) -> int:
        """Sends a joint state (one float a joint, degrees for iCub's boards)."""
        self._check("joints")
        raw = np.ascontiguousarray(values, dtype="<f8").tobytes()
        return self._send(JointsHeader(self._envelope(seq, stamp)), raw)

    def write_blobs(self, blobs, width, height, seq=None, stamp=None) -> int:
        """Sends a blob list: dicts with ``tlx tly brx bry id area`` (an empty list is a
        frame with no object), boxes in pixels of a ``width`` x ``height`` image."""
        self._check("blobs")
        items = (Blob * len(blobs))(
            *[Blob(b["tlx"], b["tly"], b["brx"], b["bry"], b["id"], b.get("area", 0)) for b in blobs]
        )
        header = BlobsHeader(self._envelope(seq, stamp), width, height)
        return self._send(header, bytes(items))

    def write_bottle(self, value, seq=None, stamp=None) -> int:
        """Sends a Bottle (a list, or its text)."""
        self._check("bottle")
        text = value if isinstance(value, str) else _bottle.to_text(value)
        return self._send(BottleHeader(self._envelope(seq, stamp)), text.encode("utf-8"))

    def close(self):
        """Releases the port (also done when the object is collected)."""
        self._wake.delete()
        self._publisher.delete()


def _rpc_service(domain: Domain, port: str, create: bool):
    builder = (
        domain.node.service_builder(iox2.ServiceName.new(port))
        .request_response(iox2.Slice[ctypes.c_uint8], iox2.Slice[ctypes.c_uint8])
    )
    if create:
        return builder.max_clients(16).max_servers(2).open_or_create()
    return builder.open()


class RpcClient:
    """The calling end of an RPC port: :meth:`call` sends a Bottle and returns the reply."""

    def __init__(self, domain: Domain, port: str):
        self.port = port
        self._service = _opened(
            port,
            "no such RPC port (is its module running?)",
            lambda: _rpc_service(domain, port, create=False),
        )
        if self._service.dynamic_config.number_of_servers == 0:
            raise PortError(f"{port}: nobody serves this RPC port")
        self._client = (
            self._service.client_builder()
            .initial_max_slice_len(256)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )
        self._requests = domain._events(port + "#req").notifier_builder().create()
        self._replies = domain._events(port + "#rep").listener_builder().create()

    def call_text(self, text: str, timeout: float = 5.0) -> str:
        """Sends ``text`` as is and returns the reply text; raises :class:`PortError` on
        timeout or when the server is gone."""
        data = text.encode("utf-8")
        request = self._client.loan_slice_uninit(max(1, len(data)))
        ctypes.memmove(request.payload_ptr, data or b" ", max(1, len(data)))
        pending = request.assume_init().send()
        self._requests.notify()
        deadline = time.monotonic() + timeout
        try:
            while True:
                reply = pending.receive()
                if reply is not None:
                    try:
                        return _copy(reply.payload_ptr, reply.payload().len()).decode("utf-8")
                    finally:
                        reply.delete()
                if not pending.is_connected:
                    raise PortError(f"{self.port}: the server went away")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise PortError(f"{self.port}: no reply within {timeout} s")
                self._replies.timed_wait(_duration(min(left, 0.02)))
        finally:
            pending.delete()

    def call(self, request, timeout: float = 5.0) -> list:
        """Sends ``request`` (a Bottle as a list, or its text) and returns the reply Bottle."""
        text = request if isinstance(request, str) else _bottle.to_text(request)
        return _bottle.parse(self.call_text(text, timeout))


class RpcServer:
    """The serving end of an RPC port: :meth:`serve` answers requests with a handler."""

    def __init__(self, domain: Domain, port: str):
        self.port = port
        self._service = _opened(
            port, "cannot open the RPC port", lambda: _rpc_service(domain, port, create=True)
        )
        if self._service.dynamic_config.number_of_servers > 0:
            raise PortError(f"{port}: another process already serves this port")
        self._server = (
            self._service.server_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )
        self._requests = domain._events(port + "#req").listener_builder().create()
        self._replies = domain._events(port + "#rep").notifier_builder().create()

    def serve(self, handler, timeout: float = 0.1) -> int:
        """Waits up to ``timeout`` seconds for requests and answers each with
        ``handler(bottle) -> bottle``; a request that is not a Bottle, or a handler that
        raises, is answered ``[nack] "why"``. Returns the number answered."""
        if not self._server.has_requests:
            self._requests.timed_wait(_duration(timeout))
        answered = 0
        while True:
            active = self._server.receive()
            if active is None:
                break
            try:
                text = _copy(active.payload_ptr, active.payload().len()).decode("utf-8", "replace")
                try:
                    reply = handler(_bottle.parse(text.strip()))
                except Exception as e:
                    reply = [_bottle.Vocab("nack"), f"{type(e).__name__}: {e}"]
                out = (reply if isinstance(reply, str) else _bottle.to_text(reply)).encode("utf-8")
                response = active.loan_slice_uninit(max(1, len(out)))
                ctypes.memmove(response.payload_ptr, out or b" ", max(1, len(out)))
                response.assume_init().send()
                answered += 1
            finally:
                active.delete()
        if answered:
            self._replies.notify()
        return answered
