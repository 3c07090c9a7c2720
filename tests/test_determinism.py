"""Same seed, same numbers: two runs of a seed end with byte-equal ``episodes.csv`` and equal network tensors (SIRL
and SAC); another seed's ``episodes.csv`` differs."""

from __future__ import annotations

import pytest

from tests.helpers import assert_same_run, train, train_kwargs


@pytest.mark.parametrize("method", ["sirl", "sac"])
def test_same_seed_same_episodes_and_parameters(method, tmp_path):
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        train(method, "route03", 200, seed, tmp_path / name, **train_kwargs(method))
    assert_same_run(tmp_path / "a", tmp_path / "b")
    assert (tmp_path / "a" / "episodes.csv").read_bytes() != (tmp_path / "c" / "episodes.csv").read_bytes()
