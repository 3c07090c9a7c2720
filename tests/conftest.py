"""Shared test settings."""

import os

import pytest
import torch

# pytest-xdist runs one worker per core: the runner must not hand a grid's last run the "spare" core that the
# other worker is using (tests of that rule unset the variable themselves)
os.environ.setdefault("SIRL_TORCH_THREADS", "1")


@pytest.fixture(autouse=True)
def one_torch_thread():
    """pytest-xdist runs one worker per core: more torch threads per worker would only oversubscribe them."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
