"""The experiments that ``initsets sweep`` (and anything else generic) can run, by name.

An entry names an experiment's config dataclass and its run function by import path, so looking
an experiment up imports nothing heavy until it is used. Adding an experiment is one
:func:`register_experiment` call. What an entry needs:

- ``config``: a dataclass with ``method`` and ``seed`` fields and the fields named by
  ``env_key`` (the env or task: a grid axis) and ``budget_key`` (the run's length), a
  ``from_dict(dict) -> config`` classmethod and a ``__post_init__`` that refuses bad values with
  a message naming them; ``dataclasses.asdict`` of it must be JSON.
- ``run``: ``run(cfg, out_dir, *, resume=True, progress=True, tensorboard=None)`` that writes
  the run's files into ``out_dir`` and continues from its own checkpoint when ``resume`` is
  true (a thin adapter where the experiment's own function has another signature).
- ``results``: ``results(config_dict, out_dir) -> dict | None``: the run's curves when
  ``out_dir`` holds the *complete* run of these settings, else None (the sweep skips the
  trials it finds complete). The dict holds ``config`` (for grouping: method, seed, env, bonus)
  and the curve keys of ``metrics``. Leave it None for the default: ``metrics.json`` holding
  ``config`` equal to the trial's and ``episodes_done`` equal to its ``budget_key`` value.
- ``methods``: the import path of the tuple of valid ``method`` values.
- ``metrics``: the curve keys that ``initsets compare`` aggregates, with their axis labels (the
  first is the headline).
- ``bonus_key`` (the dotted config path that ``--bonus`` sets, None: no bonus scale) and
  ``bonus_methods`` (the methods it applies to; None: all).
- ``marker`` (a file that only this experiment's run directories hold) and ``load``
  (``load(out_dir) -> dict``: the run's ``config`` and curves read from its own files, complete
  or not): how ``initsets compare DIR...`` tells a run directory's experiment
  (:func:`detect_experiment`) and reads it without a sweep's trial settings.
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gym_options.errors import suggest

__all__ = [
    "ExperimentRunner",
    "EXPERIMENTS",
    "get_experiment",
    "register_experiment",
    "detect_experiment",
]


def _load(path: str) -> Any:
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class ExperimentRunner:
    """One experiment: where its config class, run function and method names live."""

    name: str
    config: str
    """``"package.module:ConfigClass"``."""
    run: str
    """``"package.module:run_function"``."""
    methods: str
    """``"package.module:METHODS"``."""
    metrics: dict[str, str] = field(
        default_factory=lambda: {
            "overall_accuracy": "accuracy over S0 x O",
            "overall_true_size": "true initiation-set size",
        }
    )
    """Curve key (of ``metrics.json`` or ``results``) -> axis label, compared across runs (the
    first is the headline)."""
    bonus_key: str | None = "learner_kwargs.bonus_scale"
    """Dotted config path that ``--bonus`` sets (None: the experiment has no bonus scale)."""
    bonus_methods: tuple[str, ...] | None = None
    """The methods ``--bonus`` applies to (None: every method); the others get one trial."""
    env_key: str = "env_id"
    """Config field of the env (task) axis: ``--env A B`` puts each one's trials in a subdir."""
    budget_key: str = "episodes"
    """Config field holding the run's length (episodes, environment steps)."""
    results: str | None = None
    """``"package.module:function"`` (see the module docstring); None: ``metrics.json``."""
    tensorboard: bool = True
    """Whether the run function writes TensorBoard scalars (``--tensorboard``)."""
    marker: str = "metrics.json"
    """A file only this experiment's run directories hold (:func:`detect_experiment`)."""
    load: str = "sb3_initsets.experiments.compare:load_run"
    """``"package.module:function"``: ``function(out_dir) -> dict``, the run's ``config`` and
    curves from its own files (for ``initsets compare DIR...``)."""

    def config_class(self) -> type:
        return _load(self.config)

    def run_function(self) -> Callable[..., Any]:
        return _load(self.run)

    def method_names(self) -> tuple[str, ...]:
        return tuple(_load(self.methods))

    def has_bonus(self, method: str) -> bool:
        """Whether ``--bonus`` scales apply to ``method``."""
        return self.bonus_key is not None and (
            self.bonus_methods is None or method in self.bonus_methods
        )

    def run_results(self, config: dict[str, Any], out_dir: str | os.PathLike) -> dict | None:
        """The curves of the complete run of ``config`` in ``out_dir``; None if not complete."""
        if self.results is not None:
            return _load(self.results)(config, out_dir)
        path = Path(out_dir) / "metrics.json"
        if not path.exists():
            return None
        try:
            m = json.loads(path.read_text())
        except json.JSONDecodeError:  # cut off mid-write
            return None
        if m.get("config") != config or m.get("episodes_done") != config.get(self.budget_key):
            return None
        return m

    def load_run(self, out_dir: str | os.PathLike) -> dict[str, Any]:
        """The ``config`` and curves of the run in ``out_dir`` (its ``dir`` added)."""
        return {**_load(self.load)(out_dir), "dir": str(out_dir)}


EXPERIMENTS: dict[str, ExperimentRunner] = {}


def register_experiment(runner: ExperimentRunner) -> ExperimentRunner:
    """Add (or replace) an experiment under ``runner.name``; returns it."""
    EXPERIMENTS[runner.name] = runner
    return runner


_ACC = "sb3_initsets.experiments.accuracy"
_RUNS = "sb3_initsets.experiments.runners"
register_experiment(
    ExperimentRunner(
        "accuracy",
        f"{_ACC}:AccuracyConfig",
        f"{_ACC}:run_accuracy",
        f"{_ACC}:METHODS",
        bonus_methods=("optimistic-binary", "optimistic-weighted", "optimistic-gvf"),
    )
)
register_experiment(
    ExperimentRunner(
        "manipulation",
        "sb3_initsets.experiments.manipulation:ManipulationConfig",
        f"{_RUNS}:run_manipulation_trial",
        "sb3_initsets.learners.start_initiation:START_METHODS",
        metrics={
            "success": "training success of the chosen starts (moving average)",
            "accuracy": "initiation accuracy over S0 (evaluations)",
            "true_size": "true initiation-set size (evaluations)",
        },
        bonus_key="bonus",
        bonus_methods=("binary", "weighted", "gvf"),  # random draws uniformly: no bonus
        env_key="task",
        budget_key="steps",
        results=f"{_RUNS}:manipulation_results",
        tensorboard=False,
        marker="evaluations.csv",
        load=f"{_RUNS}:load_manipulation_run",
    )
)
register_experiment(
    ExperimentRunner(
        "dsc",
        f"{_RUNS}:DSCRunConfig",
        f"{_RUNS}:run_dsc_trial",
        "sb3_initsets.skill_chaining.config:METHODS",
        metrics={"eval_success": "evaluation success from the task start"},
        bonus_key=None,  # robust DSC has no count bonus
        results=f"{_RUNS}:dsc_results",
        tensorboard=False,
        marker="episodes.jsonl",
        load=f"{_RUNS}:load_dsc_run",
    )
)


def get_experiment(name: str) -> ExperimentRunner:
    """The registered experiment ``name``; a ValueError lists the known ones."""
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(
            f"Unknown experiment {name!r}; registered: {sorted(EXPERIMENTS)}."
            f"{suggest(name, list(EXPERIMENTS))} Add one with "
            "sb3_initsets.experiments.registry.register_experiment."
        ) from None


def detect_experiment(run_dir: str | os.PathLike) -> str | None:
    """The registered experiment whose run directory ``run_dir`` is, by the file only that
    experiment writes (its ``marker``); None when it holds none (not a run directory).

    A directory holding the markers of several experiments is refused (ValueError naming them).
    """
    d = Path(run_dir)
    found = [name for name, r in EXPERIMENTS.items() if (d / r.marker).is_file()]
    if len(found) > 1:
        files = ", ".join(f"{EXPERIMENTS[n].marker} ({n})" for n in found)
        raise ValueError(
            f"{d} holds the files of several experiments: {files}; give each run its own directory"
        )
    return found[0] if found else None
