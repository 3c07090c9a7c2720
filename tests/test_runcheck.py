"""A run directory against what it claims (:mod:`sirl.common.runcheck`): a ``model.zip`` of another method than
``run.json`` names is refused (exit 2), naming both."""

from __future__ import annotations

import json

import pytest

from sirl.cli import main
from tests.helpers import copy_run, one_line


@pytest.mark.parametrize("method", ["sac", "kl", "residual"])
def test_a_model_of_another_class_than_run_json_says_is_refused(method, runs, tmp_path, capsys):
    sirl_zip = copy_run(runs, "sirl", tmp_path / "a")  # a SIRL model.zip under run.json saying `method`
    spec = json.loads((sirl_zip / "run.json").read_text())
    (sirl_zip / "run.json").write_text(json.dumps({**spec, "agent": {**spec["agent"], "method": method}}))
    assert main(["evaluate", str(sirl_zip), "--route", "route03"]) == 2
    err = one_line(capsys)
    assert "'sirl'" in err and repr(method) in err and "run.json" in err, err
    if method == "sac":  # and the reverse: run.json says sirl beside a SAC model.zip
        sac_zip = copy_run(runs, "sac", tmp_path / "b")
        spec = json.loads((sac_zip / "run.json").read_text())
        (sac_zip / "run.json").write_text(json.dumps({**spec, "agent": {**spec["agent"], "method": "sirl"}}))
        assert main(["evaluate", str(sac_zip), "--route", "route03"]) == 2
        err = one_line(capsys)
        assert "'sac'" in err and "'sirl'" in err and "run.json" in err, err
