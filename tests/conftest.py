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


class Runs:
    """The run directories of :func:`runs`, each trained the first time a test asks for it (``runs / NAME``)."""

    def __init__(self, root) -> None:
        self.root, self.made = root, set()

    def __truediv__(self, name: str):
        import contextlib
        import io

        from sirl.cli import main
        from tests.helpers import QUICK_KW, Crash, quick_run, train

        out = self.root / name
        if name not in self.made:
            said = io.StringIO()  # not the output of the test that asked first (it may read its own with capsys)
            with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
                if name == "crashed":
                    with pytest.raises(RuntimeError):
                        train("sac", "route03", 30, 1, out, checkpoint_every=10, callbacks=[Crash(25)], **QUICK_KW)
                else:
                    assert main(quick_run(out, *{"sac": ["sac"], "sirl": ["sirl", "--n-agents", "2"]}[name])) == 0, (
                        said.getvalue()
                    )
            self.made.add(name)
        return out


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """Small runs shared by the tests that read them (copy one to change it: ``tests.helpers.copy_run``), the quick
    run of ``tests.helpers.quick_run``: ``runs / "sac"`` and ``runs / "sirl"`` (2 agents) finished, ``runs /
    "crashed"`` a SAC run interrupted after its checkpoint of step 20. Each is trained once per pytest process, and
    only where a test asks for it."""
    return Runs(tmp_path_factory.mktemp("runs"))
