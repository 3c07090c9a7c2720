"""The experiments: studies as data (``configs/``), their runs, statistics, tables, figures, probes and claims.

One module a job:

- :mod:`~sirl.experiments.config`: ``configs/`` loaded and validated (profiles, the paper's numbers, studies);
- :mod:`~sirl.experiments.grids`: the runs of a study;
- :mod:`~sirl.experiments.archive`: the finished runs' results kept in the repository (``data/PROFILE/runs/``), and
  :mod:`~sirl.experiments.manifest` its SHA-256 sums, checked at every read;
- :mod:`~sirl.experiments.stats`: means and Student-t intervals over seeds;
- :mod:`~sirl.experiments.tables`: the paper's tables; :mod:`~sirl.experiments.studies`: the studies', one module a
  study;
- :mod:`~sirl.experiments.figures`: the paper's figures and the studies';
- :mod:`~sirl.experiments.probes`: the only part that loads models and drives the env beyond evaluation;
- :mod:`~sirl.experiments.claims`: the paper's claims against one profile's tables;
- :mod:`~sirl.experiments.report`: the README's generated blocks.

A notebook loads a study, runs it and shows it::

    from sirl import experiments as X
    s = X.study("table1", "smoke")      # configs/studies/table1.yaml under the smoke profile
    s.run()                             # trains and evaluates what is not cached in runs/smoke/
    X.table1(s.evals(), s.profile.routes)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sirl.experiments.config import DEFAULT_PROFILE, Profile, Study, load_study, paper, profile, profiles
from sirl.experiments.figures import action_distributions, learning_curves, variant_curves
from sirl.experiments.grids import study_specs
from sirl.experiments.probes import (
    collision_context,
    deployments,
    ensemble_spread,
    fresh_evals,
    penalised_split,
    penalised_where,
    penalised_where_runs,
    red_light_context,
    rl_only_evals,
)
from sirl.experiments.stats import fmt, mean_ci, per_seed, summarise, verdict
from sirl.experiments.studies.ablation import ablation_table, paired_episodes
from sirl.experiments.studies.safe_sirl import (
    mechanism_effects,
    penalised_split_table,
    safe_sirl_pooled,
    safe_sirl_table,
    safe_sirl_verdicts,
    safety_ci_verdicts,
)
from sirl.experiments.studies.variants import target_entropy_table, variant_table
from sirl.experiments.tables import (
    TABLE3_METRICS,
    show,
    table1,
    table2,
    table2_variance,
    table3,
    table4,
    table4_by_route,
    tr_gain_over_sparse,
    wide,
    write_table,
)
from sirl.registry import CONFIGS

__all__ = [
    "TABLE3_METRICS", "Profile", "Study", "StudyRun", "ablation_table", "action_distributions", "collision_context",
    "deployments",
    "ensemble_spread", "fmt", "fresh_evals",
    "learning_curves", "load_study", "mean_ci", "mechanism_effects", "paired_episodes", "paper", "penalised_split",
    "penalised_split_table", "penalised_where", "penalised_where_runs",
    "per_seed", "profile", "profiles", "red_light_context",
    "rl_only_evals",
    "safe_sirl_pooled", "safe_sirl_table", "safe_sirl_verdicts", "safety_ci_verdicts", "show",
    "study", "study_specs", "summarise", "table1", "table2", "table2_variance", "table3", "table4", "table4_by_route",
    "target_entropy_table", "tr_gain_over_sparse", "variant_curves", "variant_table", "verdict", "wide", "write_table",
]  # fmt: skip


@dataclass
class StudyRun:
    """A study under a profile, with its runs and the folders its runs, tables and figures go to."""

    study: Study
    specs: list
    runs: Path
    data: Path
    figures: Path
    archive: Path  # the finished runs' results kept in the repository (:mod:`sirl.experiments.archive`)

    @property
    def profile(self) -> Profile:
        return self.study.profile

    def only(self, variants: list[str] | None) -> StudyRun:
        """Keep the runs of these variant labels (a screen of a study) and every run without a variant (the
        experts); ``None`` keeps all. A label the study does not have is a ``ValueError`` naming the allowed ones."""
        labels = {dict(s.tags).get("variant") for s in self.specs} - {None}
        unknown = sorted(set(variants or ()) - labels)
        if unknown:
            raise ValueError(f"variants: bad value {unknown!r}; allowed: labels of {sorted(labels)}")
        if variants is not None:
            self.specs = [s for s in self.specs if dict(s.tags).get("variant", variants[0]) in variants]
        return self

    def cached(self) -> StudyRun:
        """Keep only the runs finished in :attr:`runs` or archived (a partial grid, tabulated without computing);
        the finished runs not archived yet are archived (first: a save that was stopped is completed before the
        archive is checked against its manifest and restored)."""
        from sirl.runner import is_done

        self.archive_runs()
        self.restore()
        self.specs = [s for s in self.specs if is_done(s, self.runs)]
        return self

    def archived(self) -> StudyRun:
        """Every run from the archive alone (what ``make tables`` tabulates): restored into :attr:`runs`, nothing
        computed; an :class:`~sirl.errors.InputError` naming the runs neither the cache nor the archive holds."""
        from sirl.errors import InputError
        from sirl.runner import is_done

        self.restore()
        missing = [s.name() for s in self.specs if not is_done(s, self.runs)]
        if missing:
            raise InputError(f"{self.study.name} ({self.profile.name}): {len(missing)} of {len(self.specs)} runs are "
                             f"in neither {self.runs} nor {self.archive}: {', '.join(missing)}")  # fmt: skip
        return self

    def compute(
        self, compute: bool | str = True, backend: str = "local", workers: int | None = None, address: str | None = None
    ) -> StudyRun:
        """A notebook's ``compute`` parameter: ``True`` computes what is missing (:meth:`run`), ``False`` tabulates
        what is cached or archived (:meth:`cached`), ``"archive"`` tabulates every run from the archive alone or
        fails naming the runs it lacks (:meth:`archived`)."""
        if compute is True:
            return self.run(backend, workers, address)
        if compute is False:
            return self.cached()
        if compute == "archive":
            return self.archived()
        raise ValueError(f"compute: bad value {compute!r}; allowed: True, False or 'archive'")

    def restore(self) -> list[str]:
        """Copy the archived runs this cache lacks into it (:func:`sirl.experiments.archive.restore`: the archive
        checked against its manifest first); returns their names."""
        from sirl.experiments import archive

        return archive.restore(self.specs, self.runs, self.archive)

    def weighted(self) -> set[str]:
        """The runs whose actor weights the archive keeps: the learners on the study's ``weights`` routes."""
        return {s.name() for s in self.specs if s.learns and s.route in self.study.weights}

    def archive_runs(self) -> list[str]:
        """Keep the finished runs' results in :attr:`archive` (:func:`sirl.experiments.archive.save`, with the actor
        weights of :meth:`weighted`); returns the names archived now."""
        from sirl.experiments import archive

        return archive.save(self.specs, self.runs, self.archive, self.weighted())

    def run(self, backend: str = "local", workers: int | None = None, address: str | None = None,
            progress: bool | None = None) -> StudyRun:  # fmt: skip
        """Compute every run that is not cached (:func:`sirl.runner.run_grid`), then archive the finished ones
        (:meth:`archive_runs`, also when some runs fail). The archive is not restored first: what computes
        reproduces (:meth:`cached` and ``python -m sirl.experiments`` restore). ``progress``: progress bars
        (default: only in a terminal, so that executed notebooks keep no bars)."""
        import sys

        from sirl.runner import run_grid

        progress = sys.stderr.isatty() if progress is None else progress
        try:
            run_grid(self.specs, self.runs, backend=backend, workers=workers, address=address, progress=progress,
                     checkpoint_every=self.profile.checkpoint_every)  # fmt: skip
        finally:
            self.archive_runs()
        return self

    def evals(self):
        """Every evaluation episode of the study's runs."""
        from sirl.runner import eval_episodes

        return eval_episodes(self.specs, self.runs)

    def training(self):
        """Every training episode of the study's runs."""
        from sirl.runner import training_episodes

        return training_episodes(self.specs, self.runs)

    def first_episode_actions(self):
        """The executed actions and the prior of each run's first training episode."""
        from sirl.runner import first_episode_actions

        return first_episode_actions(self.specs, self.runs)

    def save(self, df, name: str):
        """``df`` as ``data/PROFILE/NAME.csv`` (atomically); returns ``df``."""
        write_table(df, self.data / f"{name}.csv")
        return df

    def __str__(self) -> str:
        p = self.profile
        learners = {s.steps for s in self.specs if s.steps}
        budget = f", {'/'.join(map(str, sorted(learners)))} env steps per training run" if learners else ""
        line = f"{self.study.name} ({p.name}): {len(self.specs)} runs, seeds {list(p.seeds)}{budget}"
        return f"{line}\n{p.caveat}" if p.caveat else line


def repo_root() -> Path:
    """The folder relative paths of the studies are taken from: the working directory, or the folder above it
    where that is ``notebooks/`` (papermill runs the notebooks there)."""
    here = Path.cwd()
    return here.parent if here.name == "notebooks" else here


def study(name: str, profile_name: str = DEFAULT_PROFILE, runs_dir: str = "runs", data_dir: str = "data",
          figures_dir: str = "figures", configs: str | Path = CONFIGS) -> StudyRun:  # fmt: skip
    """Study ``name`` (``configs/studies/NAME.yaml``) under profile ``profile_name``, with its folders.

    Relative folders are taken from the repository root (the folder above ``notebooks/`` when a notebook runs
    there); each gets the profile's name as a sub-folder, so the profiles never mix their files.
    """
    s = load_study(name, profile_name, Path(configs))
    root = repo_root()
    runs, data, figures = ((Path(d) if Path(d).is_absolute() else root / d) / profile_name
                           for d in (runs_dir, data_dir, figures_dir))  # fmt: skip
    for f in (data, figures):
        f.mkdir(parents=True, exist_ok=True)
    return StudyRun(s, study_specs(s, Path(configs)), runs, data, figures, data / "runs")
