"""The notebook runner (``python -m sirl.experiments.execute``): its parameters and its refusals; the smoke notebooks
it runs are in ``tests/test_notebooks.py``."""

from __future__ import annotations

import pytest

from sirl.experiments.execute import IPCKernelManager, main, parse_value


@pytest.mark.parametrize(
    ("text", "value"),
    [("2", 2), ("0.5", 0.5), ("False", False), ("None", None), ("null", None), ("archive", "archive"),
     ('["paper", "(f) TD3+BC term"]', ["paper", "(f) TD3+BC term"]), ("a: [b", "a: [b")],
)  # fmt: skip
def test_parameters_are_read_as_papermill_reads_them(text, value):
    assert parse_value(text) == value


def test_a_missing_notebook_is_refused_naming_it(capsys, tmp_path):
    assert main(["no_such_notebook", str(tmp_path / "out.ipynb")]) == 2
    err = capsys.readouterr().err
    assert "no_such_notebook" in err and "table1_driving_performance" in err
    assert not (tmp_path / "out.ipynb").exists()


def test_the_kernel_listens_on_ipc_sockets():
    assert IPCKernelManager().transport == "ipc"
