"""Where a dsc run's second option looks for its subgoals from the task start: the candidates'
distances, their IVF values and the expected distance of the sampled subgoal.

usage: python scripts/dsc_diag/subgoals.py RUN_DIR   (issue 12, docs/results-dsc.md)
"""

import json
import sys

import numpy as np
import torch as th

from sb3_initsets.skill_chaining.config import PRESETS
from sb3_initsets.skill_chaining.experiment import run_dsc

th.set_num_threads(1)
out = sys.argv[1]
cfg = json.load(open(f"{out}/config.json"))
base = PRESETS[cfg["preset"]].to_dict()
ov = {k: v for k, v in cfg["config"].items() if base.get(k) != v and k != "method"}
dsc = run_dsc(
    cfg["env_id"], cfg["method"], cfg["episodes"], cfg["seed"], out,
    preset=cfg["preset"], overrides=ov, progress=False,
)  # fmt: skip
s0 = dsc.start_obs
cand, p = dsc.subgoal_probabilities(0, s0)  # option_1's parent is the goal option (0)
d = np.linalg.norm(cand - s0[:2], axis=1)
v = dsc.ivf.value(np.broadcast_to(s0, (len(cand), len(s0))).copy(), cand)
print(
    "candidates",
    len(cand),
    "distance percentiles 0/10/50/90",
    np.percentile(d, [0, 10, 50, 90]).round(1),
)
print("IVF percentiles 0/10/50/90/100", np.percentile(v, [0, 10, 50, 90, 100]).round(3))
print(
    "expected sampled distance",
    (p * d).sum().round(2),
    "corr(IVF, -distance)",
    np.corrcoef(v, -d)[0, 1].round(3),
)
for o in dsc.chain.options:
    print(o.name, "rollouts", o.rollouts, "successes", o.successes)
