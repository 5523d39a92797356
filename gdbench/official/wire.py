"""What both ends of the official benchmark's pipe share: its frames and the state digest.

Imported by gdbench's side (:mod:`gdbench.official.client`) and by the worker in the benchmark's
interpreter (relatively, as the worker's parent package), so it needs the standard library and
numpy only.

Requests go on the worker's stdin, replies on its original stdout (anything the benchmark prints
goes to stderr instead). Each frame is a 4-byte big-endian length and a pickle: a request
``(method, kwargs)``, a reply ``("ok", value)`` or ``("error", type name, message, traceback)``.
Both ends are gdbench's own processes on one machine.
"""

from __future__ import annotations

import hashlib
import io
import pickle
import struct
from typing import Any

import numpy as np

HEADER = struct.Struct(">I")


def read_frame(stream: io.BufferedReader) -> Any:
    head = stream.read(HEADER.size)
    if len(head) < HEADER.size:
        raise EOFError("the pipe closed")
    (n,) = HEADER.unpack(head)
    body = stream.read(n)
    if len(body) < n:
        raise EOFError("the pipe closed inside a frame")
    return pickle.loads(body)


def write_frame(stream: io.BufferedWriter, value: Any) -> None:
    body = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(HEADER.pack(len(body)) + body)
    stream.flush()


def state_digest(state: np.ndarray) -> str:
    """Content hash of a state vector, as gdbench hashes its frozen trials (sha256 of float64 bytes, 16 hex)."""
    return hashlib.sha256(np.ascontiguousarray(state, dtype="<f8").tobytes()).hexdigest()[:16]
