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


def _cpu_seconds() -> float:
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``SIRL_TEST_CPU=FILE``, each test's CPU seconds (its process and the subprocesses it waited for, so
    independent of what else the machine runs) are appended to FILE as ``seconds<TAB>test``: where the suite's
    time goes, measured on a busy machine too (docs/development.md)."""
    path = os.environ.get("SIRL_TEST_CPU")
    start = _cpu_seconds() if path else 0.0
    yield
    if path:
        with open(path, "a") as f:
            f.write(f"{_cpu_seconds() - start:.2f}\t{item.nodeid}\n")
