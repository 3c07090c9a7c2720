"""The summary ``sirl drive`` and ``sirl evaluate`` end with (:mod:`sirl.cli.summary`): the mean and its 95%
Student-t interval, the JSON's floats rounded."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sirl.cli import main


def significant(x: float) -> int:
    return len(f"{x:.15g}".replace("-", "").replace(".", "").lstrip("0").split("e")[0].rstrip("0"))


def test_drive_json_ends_with_the_summary_and_rounds_its_floats(capsys):
    from scipy import stats

    assert main(["drive", "--route", "route03", "--driver", "random", "--episodes", "3", "--seed", "5", "--json"]) == 0
    *rows, last = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["seed"] for r in rows] == [5, 6, 7]
    s = last["summary"]
    assert s["episodes"] == 3 and s["confidence"] == 0.95
    assert set(s["metrics"]) == {"total_reward", "route_completion", "collisions", "red_lights", "driving_score"}
    floats = [v for r in rows for v in r.values() if isinstance(v, float)]
    floats += [x for m in s["metrics"].values() for x in [m["mean"], *m["ci95"]]]
    assert floats and max(significant(x) for x in floats) <= 4
    rc = np.array([r["route_completion"] for r in rows])
    half = stats.t.ppf(0.975, 2) * rc.std(ddof=1) / math.sqrt(3)
    got = s["metrics"]["route_completion"]
    assert got["mean"] == pytest.approx(rc.mean(), rel=1e-3)
    assert got["ci95"] == pytest.approx([rc.mean() - half, rc.mean() + half], rel=1e-3, abs=1e-3)


def test_drive_and_evaluate_print_the_summary_after_the_table(runs, capsys):
    run = runs / "sac"
    assert main(["drive", "--route", "route03", "--driver", "random", "--episodes", "2", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    assert "mean over 2 episodes with its 95% confidence interval (Student-t)" in out
    assert all(label in out for label in ("TR", "RC", "collisions", "red lights", "driving score"))
    assert main(["evaluate", str(run), "--json"]) == 0
    *rows, last = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 1 and last["summary"]["episodes"] == 1
    assert last["summary"]["metrics"]["driving_score"]["ci95"] is None, "no interval from one episode"
