"""The registry's interface (:mod:`.registry`) for the manipulation and skill-chaining runs.

Thin adapters, no experiment logic: each calls the experiment's own run function with the
settings its command (``initsets manipulation`` / ``initsets dsc``) would pass, so a sweep
trial writes exactly the files of that command, and reads a finished run's curves back from
the files the experiment writes anyway (no extra summary file).

- manipulation: the config is :class:`~.manipulation.ManipulationConfig` itself;
  :func:`run_manipulation_trial` calls :func:`~.manipulation.run_manipulation`; a run is
  complete when ``finished.json`` holds its ``steps`` and ``config.json`` its settings.
- dsc: :class:`DSCRunConfig` holds :func:`~sb3_initsets.skill_chaining.experiment.run_dsc`'s
  arguments; :func:`run_dsc_trial` calls it; a run is complete when its newest checkpoint ends
  at ``episodes`` and ``config.json`` holds the settings ``run_dsc`` records for them.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from sb3_initsets.experiments import manipulation
from sb3_initsets.experiments.manipulation import ManipulationConfig
from sb3_initsets.skill_chaining import experiment as dsc_experiment
from sb3_initsets.skill_chaining.config import METHODS as DSC_METHODS

__all__ = [
    "run_manipulation_trial",
    "manipulation_results",
    "DSCRunConfig",
    "run_dsc_trial",
    "dsc_results",
    "load_manipulation_run",
    "load_dsc_run",
]


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):  # missing, or cut off mid-write
        return None


# -- manipulation -------------------------------------------------------------------------------
def run_manipulation_trial(
    cfg: ManipulationConfig,
    out_dir: str | os.PathLike,
    *,
    resume: bool = True,
    progress: bool = True,
    tensorboard: str | os.PathLike | None = None,
) -> Path:
    """:func:`~.manipulation.run_manipulation` (which writes no TensorBoard scalars)."""
    if tensorboard is not None:
        raise ValueError("the manipulation experiment writes no TensorBoard scalars")
    return manipulation.run_manipulation(cfg, out_dir, resume=resume, progress=progress)


def manipulation_results(config: dict[str, Any], out_dir: str | os.PathLike) -> dict | None:
    """``config`` and the curves of the complete run in ``out_dir``: ``success`` (training
    success per episode, the moving average of the run's own plot), ``accuracy``,
    ``true_size``, ``predicted_size`` (per evaluation; absent when there was none)."""
    out = Path(out_dir)
    done = _json(out / "finished.json")
    if not done or done.get("steps") != config.get("steps"):
        return None
    if _json(out / "config.json") != config:
        return None
    return load_manipulation_run(out)


def load_manipulation_run(out_dir: str | os.PathLike) -> dict[str, Any]:
    """``config`` (its ``config.json``) and the curves of :func:`manipulation_results` of the
    run in ``out_dir``, complete or not (``initsets compare DIR...``)."""
    from sb3_initsets.experiments.manipulation_plots import _window, load_run, moving_average

    cfg, ep, ev = load_run(out_dir)
    res: dict[str, Any] = {"config": cfg}
    if ep:
        res["success"] = moving_average(ep["success"], _window(len(ep["success"]))).tolist()
    for key in ("accuracy", "true_size", "predicted_size"):
        if ev:
            res[key] = ev[key].tolist()
    return res


# -- robust deep skill chaining -----------------------------------------------------------------
@dataclass
class DSCRunConfig:
    """The arguments of one ``initsets dsc`` run (:func:`~sb3_initsets.skill_chaining.experiment.run_dsc`), validated as it does."""

    env_id: str = "InitSet-PointMediumMaze-v0"
    method: str = "weighted"
    seed: int = 0
    episodes: int = 150
    """Training episodes, warm-up included."""
    preset: str = "paper"
    overrides: dict[str, Any] = field(default_factory=dict)
    """:class:`~sb3_initsets.skill_chaining.config.DSCConfig` settings over the preset's."""
    checkpoint_every: int = 10
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if self.method not in DSC_METHODS:
            from gym_options.errors import suggest

            raise ValueError(
                f"Unknown method {self.method!r}; choose from {list(DSC_METHODS)}."
                f"{suggest(str(self.method), DSC_METHODS)}"
            )
        if not isinstance(self.overrides, dict):
            raise ValueError(f"overrides must be a JSON object, got {self.overrides!r}")
        if "method" in self.overrides:
            raise ValueError("overrides may not set 'method': it is the sweep's --methods axis")
        for name in ("checkpoint_every", "torch_threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        self.settings()  # refuses a bad preset, override, episode count or env id

    def settings(self) -> dict[str, Any]:
        """What :func:`~sb3_initsets.skill_chaining.experiment.run_dsc` records in ``config.json`` for these arguments."""
        return dsc_experiment.dsc_settings(
            self.env_id,
            self.method,
            self.episodes,
            self.seed,
            preset=self.preset,
            overrides=self.overrides,
        )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DSCRunConfig:
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(
                f"unknown dsc setting(s) {unknown}; DSCConfig settings go in overrides "
                "(--set '{\"gestation\": 10}')"
            )
        return cls(**d)


def run_dsc_trial(
    cfg: DSCRunConfig,
    out_dir: str | os.PathLike,
    *,
    resume: bool = True,
    progress: bool = True,
    tensorboard: str | os.PathLike | None = None,
) -> Any:
    """:func:`~sb3_initsets.skill_chaining.experiment.run_dsc` with ``cfg``'s arguments (it writes no TensorBoard scalars)."""
    if tensorboard is not None:
        raise ValueError("the dsc experiment writes no TensorBoard scalars")
    return dsc_experiment.run_dsc(
        cfg.env_id,
        cfg.method,
        cfg.episodes,
        cfg.seed,
        out_dir,
        preset=cfg.preset,
        overrides=cfg.overrides,
        progress=progress,
        resume=resume,
        checkpoint_every=cfg.checkpoint_every,
        torch_threads=cfg.torch_threads,
    )


def dsc_results(config: dict[str, Any], out_dir: str | os.PathLike) -> dict | None:
    """``config`` and ``eval_success`` (per evaluation episode) of the complete run in
    ``out_dir``."""
    out = Path(out_dir)
    latest = _json(out / "checkpoint" / "LATEST")
    if not latest or latest.get("step") != config.get("episodes"):
        return None
    try:
        want = json.loads(json.dumps(DSCRunConfig.from_dict(config).settings()))
    except (TypeError, ValueError):
        return None
    if _json(out / "config.json") != want or not (out / "episodes.jsonl").exists():
        return None
    return {**_dsc_curves(out), "config": config}


def load_dsc_run(out_dir: str | os.PathLike) -> dict[str, Any]:
    """``config`` (the settings ``run_dsc`` recorded in ``config.json``: env_id, method, seed,
    preset, episodes, config) and ``eval_success`` of the run in ``out_dir``, complete or not
    (``initsets compare DIR...``)."""
    out = Path(out_dir)
    cfg = _json(out / "config.json")
    if not isinstance(cfg, dict):
        raise ValueError(f"{out} has episodes.jsonl but no readable config.json")
    return {**_dsc_curves(out), "config": cfg}


def _dsc_curves(out: Path) -> dict[str, Any]:
    _, success = dsc_experiment.eval_curve(dsc_experiment.read_rows(out))
    return {"eval_success": success.tolist()} if len(success) else {}
