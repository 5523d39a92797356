"""The native model's tests run torch on one thread: ``make test`` runs two test modules at once
on two cores, and torch's default of one thread per core then makes small ops contend (a 6 s test
took minutes)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread() -> Iterator[None]:
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
