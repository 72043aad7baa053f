"""Algorithm 1 from Python: compare initiation learners on FourRooms and plot the result.

    python examples/accuracy_experiment.py --episodes 10

Expected output at ``--episodes 1`` (the default is 10), seed 0, 478 s on 2 shared CPU cores with other jobs running (the blank lines between the tables are left out):

    binary
    option          accuracy  true size  predicted
    top_left           0.552      0.054      0.494
    top_right          0.533      0.050      0.494
    bottom_left        0.050      0.039      0.988
    bottom_right       0.035      0.035      1.000
    all                0.292      0.044      0.744
    weighted
    option          accuracy  true size  predicted
    top_left           0.552      0.054      0.494
    top_right          0.533      0.050      0.494
    bottom_left        0.050      0.039      0.988
    bottom_right       0.035      0.035      1.000
    all                0.292      0.044      0.744
    gvf
    option          accuracy  true size  predicted
    top_left           0.050      0.050      1.000
    top_right          0.058      0.058      1.000
    bottom_left        0.039      0.039      1.000
    bottom_right       0.058      0.058      1.000
    all                0.051      0.051      1.000
    last episode, over 1 task(s); [95% CI]: stratified bootstrap, 2000 resamples, seed 0
    method                   runs            IQM accuracy           mean accuracy           IQM true size          mean true size
    binary                      1    0.292 [0.292, 0.292]    0.292 [0.292, 0.292]    0.044 [0.044, 0.044]    0.044 [0.044, 0.044]
    weighted                    1    0.292 [0.292, 0.292]    0.292 [0.292, 0.292]    0.044 [0.044, 0.044]    0.044 [0.044, 0.044]
    gvf                         1    0.051 [0.051, 0.051]    0.051 [0.051, 0.051]    0.051 [0.051, 0.051]    0.051 [0.051, 0.051]
    probability of improvement, accuracy: P(X > Y)
      binary > weighted                            0.500 [0.500, 0.500]
      binary > gvf                                 1.000 [1.000, 1.000]
      weighted > gvf                               1.000 [1.000, 1.000]

Measured at one episode because one Algorithm-1 episode (every option from every one of the
260 start states) took 121-156 s per method on the loaded machine, so the default 10 episodes x
3 methods would take over an hour. One episode shows the output, not the comparison: binary
and weighted are identical after it, both far below the accuracy of a classifier that admits
nothing (the true sets hold 4-5% of the start states), and gvf admits everything. The measured
comparison at 20 episodes and 3 seeds (``initsets main``) is in docs/results.md. The script
also writes each run and the comparison plots under ``--out`` (default ``runs/example``).

    python examples/accuracy_experiment.py --episodes 1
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
