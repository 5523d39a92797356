"""The wire format of the openpi / GaussianDream policy-server protocol: msgpack with numpy.

numpy arrays travel as msgpack maps ``{b"__ndarray__": True, b"data": bytes, b"dtype": str,
b"shape": shape}`` and numpy scalars as ``{b"__npgeneric__": True, b"data": item, b"dtype": str}``
(docs/protocols.md section 1, byte-compatible with ``openpi_client.msgpack_numpy``). Object, void and
complex dtypes are refused in both directions: nothing is ever unpickled.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

from gdbench.errors import WireError

_REFUSED_KINDS = ("O", "V", "c")
# the largest frame either side accepts by default (bytes): the libero convention's request is ~0.6 MB,
# gdbench's with depth and a frame history a few MB, a reply a few KB
MAX_FRAME = 16 * 2**20


def _default(obj: Any) -> Any:
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in _REFUSED_KINDS:
        raise WireError(f"cannot send an array of dtype {obj.dtype} (object, void and complex are refused)")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": np.ascontiguousarray(obj).tobytes(), b"dtype": obj.dtype.str,
                b"shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    if isinstance(obj, tuple):
        return list(obj)
    raise WireError(f"cannot send a value of type {type(obj).__name__}")


def _hook(obj: dict[Any, Any]) -> Any:
    if b"__ndarray__" in obj:
        dtype = _dtype(obj.get(b"dtype"))
        shape = obj.get(b"shape")
        data = obj.get(b"data")
        if not isinstance(data, bytes) or not isinstance(shape, (list, tuple)):
            raise WireError("malformed ndarray: needs bytes 'data' and a 'shape' list")
        try:
            return np.ndarray(buffer=data, dtype=dtype, shape=tuple(int(s) for s in shape)).copy()
        except (TypeError, ValueError) as e:
            raise WireError(f"malformed ndarray (dtype {dtype}, shape {shape}, {len(data)} bytes): {e}") from None
    if b"__npgeneric__" in obj:
        return _dtype(obj.get(b"dtype")).type(obj.get(b"data"))
    return obj


def _dtype(raw: Any) -> np.dtype:
    try:
        dtype = np.dtype(raw.decode() if isinstance(raw, bytes) else raw)
    except TypeError:
        raise WireError(f"malformed ndarray dtype {raw!r}") from None
    if dtype.kind in _REFUSED_KINDS:
        raise WireError(f"refusing an array of dtype {dtype} (object, void and complex are never decoded)")
    return dtype


def packb(obj: Any) -> bytes:
    """Encode a message (dicts, lists, str, numbers, numpy arrays and scalars)."""
    return msgpack.packb(obj, default=_default, use_bin_type=True)


def unpackb(data: bytes) -> Any:
    """Decode a message; raises :class:`WireError` on anything that is not msgpack-numpy."""
    try:
        return msgpack.unpackb(data, object_hook=_hook, raw=False, strict_map_key=False)
    except WireError:
        raise
    except (msgpack.UnpackException, ValueError, TypeError) as e:
        raise WireError(f"not a msgpack message ({type(e).__name__}: {e})") from None
