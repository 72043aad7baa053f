"""The experiments that ``initsets sweep`` (and anything else generic) can run, by name.

An entry names an experiment's config dataclass and its run function by import path, so looking
an experiment up imports nothing heavy until it is used. Adding an experiment is one line in
``EXPERIMENTS`` (or one :func:`register_experiment` call). What an entry needs:

- ``config``: a dataclass with ``method``, ``seed`` and ``env_id`` fields, a
  ``from_dict(dict) -> config`` classmethod (tolerating unknown keys) and a ``__post_init__`` that
  refuses bad values with a message naming them; ``dataclasses.asdict`` of it must be JSON.
- ``run``: ``run(cfg, out_dir, *, resume=True, progress=True, tensorboard=None)`` that writes
  ``metrics.json`` into ``out_dir`` (holding ``config`` and ``episodes_done``) and continues from
  its own checkpoint when ``resume`` is true.
- ``methods``: the import path of the tuple of valid ``method`` values.
- ``metrics``: the ``metrics.json`` keys holding per-episode curves that ``initsets compare``
  aggregates, with their axis labels.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gym_options.errors import suggest

__all__ = ["ExperimentRunner", "EXPERIMENTS", "get_experiment", "register_experiment"]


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
    """``metrics.json`` curve key -> axis label, compared across runs (the first is headline)."""
    bonus_key: str | None = "learner_kwargs.bonus_scale"
    """Dotted config path that ``--bonus`` sets (None: the experiment has no bonus scale)."""

    def config_class(self) -> type:
        return _load(self.config)

    def run_function(self) -> Callable[..., Any]:
        return _load(self.run)

    def method_names(self) -> tuple[str, ...]:
        return tuple(_load(self.methods))


EXPERIMENTS: dict[str, ExperimentRunner] = {}


def register_experiment(runner: ExperimentRunner) -> ExperimentRunner:
    """Add (or replace) an experiment under ``runner.name``; returns it."""
    EXPERIMENTS[runner.name] = runner
    return runner


_ACC = "sb3_initsets.experiments.accuracy"
register_experiment(
    ExperimentRunner(
        "accuracy", f"{_ACC}:AccuracyConfig", f"{_ACC}:run_accuracy", f"{_ACC}:METHODS"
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
