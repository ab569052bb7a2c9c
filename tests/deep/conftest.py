"""Fixtures shared by the deep layer's tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def one_torch_thread():
    """Training's ``--torch-threads 1`` for the test; more threads on a loaded 2-core machine only add
    waiting. The previous thread count is restored afterwards."""
    import torch  # here, not at the top: the fidelity venv (make test-sg-physics) has no torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
