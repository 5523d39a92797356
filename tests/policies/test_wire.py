"""The msgpack-numpy wire format, checked against openpi_client's own codec (both directions)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from openpi_client import msgpack_numpy as peer

from gdbench.policies.wire import WireError, packb, unpackb

MESSAGE = {
    "observation/image": np.arange(2 * 4 * 4 * 3, dtype=np.uint8).reshape(2, 4, 4, 3),
    "observation/state": np.linspace(-1, 1, 8),
    "prompt": "put the bowl on the plate",
    "nested": {"f32": np.float32(1.5), "i": 3, "list": [1.0, "a"], "empty": np.zeros((0, 7))},
}


def _equal(a, b) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b)
        for k in a:
            _equal(a[k], b[k])
    elif isinstance(a, (np.ndarray, np.generic)):
        assert isinstance(b, type(a)) and a.dtype == b.dtype and np.shape(a) == np.shape(b)
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


def test_round_trip() -> None:
    _equal(MESSAGE, unpackb(packb(MESSAGE)))


def test_openpi_client_reads_ours_and_we_read_theirs() -> None:
    _equal(MESSAGE, peer.unpackb(packb(MESSAGE)))
    _equal(MESSAGE, unpackb(peer.packb(MESSAGE)))


def test_refuses_object_arrays_both_ways() -> None:
    with pytest.raises(WireError, match="object"):
        packb({"x": np.array([object()], dtype=object)})
    with pytest.raises(WireError, match="complex"):
        packb({"x": np.zeros(2, dtype=np.complex64)})
    evil = msgpack.packb({b"__ndarray__": True, b"data": b"\x80\x04N.", b"dtype": "|O", b"shape": [1]})
    with pytest.raises(WireError, match="refusing"):
        unpackb(evil)


def test_garbage_is_a_wire_error() -> None:
    with pytest.raises(WireError):
        unpackb(b"\xc1\xc1 not msgpack")
    bad_shape = msgpack.packb({b"__ndarray__": True, b"data": b"\x00" * 3, b"dtype": "<f8", b"shape": [4]})
    with pytest.raises(WireError, match="malformed ndarray"):
        unpackb(bad_shape)
