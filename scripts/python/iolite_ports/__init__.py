"""iolite ports from Python, over iceoryx2's shared memory.

Images, disparity maps and stereo frames come as numpy arrays, point clouds as structured
numpy arrays, blob lists as lists of dicts, RPC requests and replies as Bottles (lists), so a
detector written in Python reads the cameras, calls the modules and writes results the Rust
modules read, with the envelope (sequence number, capture time) kept.

>>> import iolite_ports as io
>>> domain = io.Domain("mylab")            # or io.Domain() for $IOLITE_DOMAIN
>>> left = domain.reader("/icub/camcalib/left/out", "image")
>>> frame = left.read(timeout=1.0)          # Message(envelope, header, data) or None
>>> frame.data.shape                       # (240, 320, 3) uint8
>>> sfm = domain.rpc_client("/SFM/rpc")
>>> sfm.call(["Root", 160, 120])           # [Vocab('ack'), 0.31, -0.02, 0.05]

See README.md beside this package for what each kind carries.
"""

from .bottle import BottleError, Vocab, is_ack, parse, to_text
from .messages import FLOAT32, MONO8, RGB8
from .ports import Domain, Message, PortError, Reader, RpcClient, RpcServer, Writer

__all__ = [
    "BottleError",
    "Domain",
    "FLOAT32",
    "MONO8",
    "Message",
    "PortError",
    "RGB8",
    "Reader",
    "RpcClient",
    "RpcServer",
    "Vocab",
    "Writer",
    "is_ack",
    "parse",
    "to_text",
]
