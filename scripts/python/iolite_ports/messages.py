"""The layouts of iolite's messages (``iolite_ports::message`` in Rust), as ctypes structures.

Every message is an iceoryx2 publish-subscribe sample: a ``#[repr(C)]`` user header that
starts with an :class:`Envelope`, then a payload slice. iceoryx2 compares the type names,
sizes and alignments of both with those the Rust side registered, so they are spelled here
exactly as Rust names them; the asserts below check sizes and alignments when the module is
imported.
"""

import ctypes

#: Pixel formats of ``ImageHeader.format`` and ``ImageInfo.format``.
RGB8, MONO8, FLOAT32 = 1, 2, 3

#: Bytes a pixel of each format.
BYTES_PER_PIXEL = {RGB8: 3, MONO8: 1, FLOAT32: 4}


class Envelope(ctypes.Structure):
    """YARP's envelope: sequence number and capture time (seconds)."""

    _fields_ = [("seq", ctypes.c_uint64), ("stamp", ctypes.c_double)]


class ImageInfo(ctypes.Structure):
    """One image inside a stereo frame: its stamp and geometry."""

    _fields_ = [
        ("stamp", ctypes.c_double),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("format", ctypes.c_uint32),
        ("row_bytes", ctypes.c_uint32),
    ]


def _named(name):
    """A ctypes structure class decorator giving iceoryx2 the Rust type name."""

    def wrap(cls):
        cls.type_name = staticmethod(lambda: name)
        return cls

    return wrap


@_named("iolite::ImageHeader")
class ImageHeader(ctypes.Structure):
    """Header of an ``Image``: envelope, width, height, format, row_bytes (32 B)."""

    _fields_ = [
        ("envelope", Envelope),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("format", ctypes.c_uint32),
        ("row_bytes", ctypes.c_uint32),
    ]


@_named("iolite::StereoHeader")
class StereoHeader(ctypes.Structure):
    """Header of a ``Stereo`` frame: both images and the encoders read with them (152 B)."""

    _fields_ = [
        ("envelope", Envelope),
        ("left", ImageInfo),
        ("right", ImageInfo),
        ("head", ctypes.c_double * 6),
        ("torso", ctypes.c_double * 3),
        ("head_stamp", ctypes.c_double),
        ("torso_stamp", ctypes.c_double),
    ]


class CameraView(ctypes.Structure):
    """The camera a cloud was seen from: rotation (camera to root, row-major), centre,
    intrinsics and image size (136 B); all zero when unknown."""

    _fields_ = [
        ("rotation", ctypes.c_double * 9),
        ("translation", ctypes.c_double * 3),
        ("fx", ctypes.c_double),
        ("fy", ctypes.c_double),
        ("cx", ctypes.c_double),
        ("cy", ctypes.c_double),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
    ]


@_named("iolite::CloudHeader")
class CloudHeader(ctypes.Structure):
    """Header of a ``Cloud``: envelope and camera view (152 B)."""

    _fields_ = [("envelope", Envelope), ("view", CameraView)]


@_named("iolite_ports::message::PointXyzRgb")
class PointXyzRgb(ctypes.Structure):
    """One point: x y z in metres (f32) and colour, 16 B."""

    _fields_ = [
        ("x", ctypes.c_float),
        ("y", ctypes.c_float),
        ("z", ctypes.c_float),
        ("r", ctypes.c_uint8),
        ("g", ctypes.c_uint8),
        ("b", ctypes.c_uint8),
        ("pad", ctypes.c_uint8),
    ]


@_named("iolite::JointsHeader")
class JointsHeader(ctypes.Structure):
    """Header of a ``Joints`` state: the envelope (16 B); one f64 a joint follows."""

    _fields_ = [("envelope", Envelope)]


@_named("iolite::BlobsHeader")
class BlobsHeader(ctypes.Structure):
    """Header of a ``Blobs`` list: envelope and the image size the boxes are in (24 B)."""

    _fields_ = [("envelope", Envelope), ("width", ctypes.c_uint32), ("height", ctypes.c_uint32)]


@_named("iolite_ports::message::Blob")
class Blob(ctypes.Structure):
    """One blob: its box in pixels (tlx tly brx bry), its id in the label image, its area."""

    _fields_ = [
        ("tlx", ctypes.c_double),
        ("tly", ctypes.c_double),
        ("brx", ctypes.c_double),
        ("bry", ctypes.c_double),
        ("id", ctypes.c_uint32),
        ("area", ctypes.c_uint32),
    ]


@_named("iolite::BottleHeader")
class BottleHeader(ctypes.Structure):
    """Header of a Bottle message: the envelope (16 B); UTF-8 Bottle text follows."""

    _fields_ = [("envelope", Envelope)]


for _t, _size in [
    (ImageHeader, 32),
    (StereoHeader, 152),
    (CloudHeader, 152),
    (PointXyzRgb, 16),
    (JointsHeader, 16),
    (BlobsHeader, 24),
    (Blob, 40),
    (BottleHeader, 16),
]:
    assert ctypes.sizeof(_t) == _size, (_t, ctypes.sizeof(_t))
    assert ctypes.alignment(_t) in (4, 8)

#: The kinds: header type, payload element type, and whether the data is camera-sized
#: (which sets the queue depth iolite creates the port with).
KINDS = {
    "image": (ImageHeader, ctypes.c_uint8, True),
    "stereo": (StereoHeader, ctypes.c_uint8, True),
    "cloud": (CloudHeader, PointXyzRgb, True),
    "joints": (JointsHeader, ctypes.c_double, False),
    "blobs": (BlobsHeader, Blob, False),
    "bottle": (BottleHeader, ctypes.c_uint8, False),
}
