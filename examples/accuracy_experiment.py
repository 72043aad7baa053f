"""Algorithm 1 from Python: compare initiation learners on FourRooms and plot the result.

    python examples/accuracy_experiment.py --episodes 10

Expected output: not measured for this script at its default budget (10 episodes x 3
methods did not fit the shared machine's time before the accuracy experiment's rewrite for
issue 11, which changes it); the measured table of the same experiment at 20 episodes and 3
seeds (``initsets main``) is in docs/results.md. It prints one table per method, then the
comparison (final initiation accuracy and true/predicted set size per method).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy
from sb3_initsets.experiments.plots import compare_runs

from _common import run_from_command_line


@dataclass
class Config:
    methods: list[str] = field(default_factory=lambda: ["binary", "weighted", "gvf"])
    """Initiation learners to compare (see sb3_initsets.experiments.accuracy.METHODS)."""
    episodes: int = 10
    """Algorithm-1 episodes; each executes every option from every start state."""
    seed: int = 0
    out: str = "runs/example"
    """Where each run and the comparison plots go."""
    overrides: dict = field(default_factory=dict)
    """Extra AccuracyConfig fields (e.g. a shorter horizon through env_kwargs)."""
    threads: int = 1
    """torch threads (small networks run fastest on one)."""


def main(cfg: Config) -> str:
    torch.set_num_threads(cfg.threads)
    dirs = []
    for method in cfg.methods:
        d = Path(cfg.out) / method
        res = run_accuracy(
            AccuracyConfig(method=method, episodes=cfg.episodes, seed=cfg.seed, **cfg.overrides), d
        )
        print(f"\n{method}\n{res.table()}")
        dirs.append(d)
    table = compare_runs(dirs, Path(cfg.out) / "compare")
    print("\n" + table)
    return table


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "episodes", "out", "threads")
