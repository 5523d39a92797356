"""Framing for gdbench's pipes to programs in another interpreter (the LeRobot interpreter).

A frame is a 4-byte big-endian length and a pickle of plain Python values (dicts, lists,
tuples, strings, numbers) in which every numpy array travels as ``("__ndarray__", dtype, shape,
bytes)``. Arrays are never pickled as numpy objects: gdbench runs numpy 1.26, the LeRobot
interpreter numpy 2, and a numpy 2 pickle does not load in numpy 1 (``numpy._core``). Both ends
are processes gdbench started on one machine. ``integrations/lerobot_env_gdbench/.../pipe.py`` is
the same format for the other interpreter (it cannot import gdbench).
"""

from __future__ import annotations

import pickle
import struct
from typing import IO, Any

import numpy as np

HEADER = struct.Struct(">I")
TAG = "__ndarray__"


def pack(value: Any) -> Any:
    """``value`` with every numpy array (and numpy scalar) made a tagged tuple or a Python number."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return (TAG, a.dtype.str, tuple(a.shape), a.tobytes())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: pack(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(pack(v) for v in value)
    return value


def unpack(value: Any) -> Any:
    """The inverse of :func:`pack`."""
    if isinstance(value, tuple) and len(value) == 4 and value[0] == TAG:
        _, dtype, shape, data = value
        return np.frombuffer(data, dtype=np.dtype(dtype)).reshape(shape).copy()
    if isinstance(value, dict):
        return {k: unpack(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(unpack(v) for v in value)
    return value


def write_frame(stream: IO[bytes], value: Any) -> None:
    body = pickle.dumps(pack(value), protocol=4)
    stream.write(HEADER.pack(len(body)) + body)
    stream.flush()


def read_frame(stream: IO[bytes]) -> Any:
    head = stream.read(HEADER.size)
    if len(head) < HEADER.size:
        raise EOFError("the pipe closed")
    (n,) = HEADER.unpack(head)
    body = stream.read(n)
    if len(body) < n:
        raise EOFError("the pipe closed inside a frame")
    return unpack(pickle.loads(body))
