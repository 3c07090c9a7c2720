"""What ``sirl drive`` and ``sirl evaluate`` print: a row per episode, then the mean over the episodes with its 95%
Student-t confidence interval (:func:`sirl.experiments.stats.mean_ci`) of TR, RC, collisions, red lights and the
driving score. With ``--json``: a JSON object per episode, then ``{"summary": ...}``, floats to
:data:`DIGITS` significant digits (a value that is not finite as ``null``)."""

from __future__ import annotations

import json
import math

#: (metric, label) of the summary
SUMMARY = (("total_reward", "TR"), ("route_completion", "RC"), ("collisions", "collisions"),
           ("red_lights", "red lights"), ("driving_score", "driving score"))  # fmt: skip
DIGITS = 4  # significant digits of the JSON's floats
CONFIDENCE = 0.95


def rounded(value):
    """``value`` with every float to :data:`DIGITS` significant digits (``None`` where it is not finite), in
    lists and dicts too; anything else as it is."""
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(v) for v in value]
    if isinstance(value, float):
        return float(f"{value:.{DIGITS}g}") if math.isfinite(value) else None
    return value


def summary(rows: list[dict]) -> dict:
    """``{"episodes": n, "confidence": 0.95, "metrics": {metric: {"mean": m, "ci95": [low, high] or None}}}``
    over ``rows`` (no interval for fewer than 2 episodes)."""
    from sirl.experiments.stats import mean_ci

    metrics = {}
    for key, _ in SUMMARY:
        mean, half, _n = mean_ci([r[key] for r in rows if key in r], CONFIDENCE)
        metrics[key] = {"mean": mean, "ci95": [mean - half, mean + half] if math.isfinite(half) else None}
    return {"episodes": len(rows), "confidence": CONFIDENCE, "metrics": metrics}


def summary_text(s: dict) -> str:
    """The summary as lines of text (numbers to :data:`DIGITS` significant digits)."""
    n = s["episodes"]
    head = (f"mean over {n} episodes with its {s['confidence']:.0%} confidence interval (Student-t):" if n > 1
            else "mean over 1 episode (a confidence interval takes 2 or more):")  # fmt: skip
    lines = [head]
    for key, label in SUMMARY:
        m = s["metrics"][key]
        ci = "" if m["ci95"] is None else f"  [{m['ci95'][0]:.{DIGITS}g}, {m['ci95'][1]:.{DIGITS}g}]"
        lines.append(f"  {label:<14} {m['mean']:>10.{DIGITS}g}{ci}")
    return "\n".join(lines)


def print_rows(rows: list[dict], as_json: bool) -> None:
    """The episodes' rows, then their summary: JSON lines, or a table and text."""
    if as_json:
        for row in rows:
            print(json.dumps(rounded(row)), flush=True)
        print(json.dumps({"summary": rounded(summary(rows))}), flush=True)
        return
    import pandas as pd

    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.precision", 2):
        print(pd.DataFrame(rows).set_index("episode").to_string())
    print(summary_text(summary(rows)))
