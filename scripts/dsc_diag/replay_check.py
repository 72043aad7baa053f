"""Invariants of a dsc run's TD3 replay, checked by independent computation: rewards and
terminals against the goal test, the goal on both sides of a transition, and whether the
stored actions explain the next velocities (least squares, y flipped as MuJoCo's force).

usage: python scripts/dsc_diag/replay_check.py RUN_DIR   (issue 12, docs/results-dsc.md)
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
    cfg["env_id"],
    cfg["method"],
    cfg["episodes"],
    cfg["seed"],
    out,
    preset=cfg["preset"],
    overrides=ov,
    progress=False,
)
buf = dsc.agent.model.replay_buffer
n = buf.size()
X, NX = buf.observations[:n, 0], buf.next_observations[:n, 0]
A, R, D = buf.actions[:n, 0], buf.rewards[:n, 0], buf.dones[:n, 0]
print("n", n, "reward values", np.unique(R), "frac 0", (R == 0).mean().round(4))
print("goal same in s and s'", np.allclose(X[:, 4:], NX[:, 4:]))
hit = np.linalg.norm(NX[:, :2] - NX[:, 4:], axis=1) < 0.5
print(
    "reward 0 <=> ||ag' - g|| < tol",
    np.array_equal(hit, R == 0),
    "done == hit",
    np.array_equal(D == 1, hit),
)
# dynamics: v' = a v + b * force (paper frame y flipped); least squares per axis
for ax, sign in ((0, 1), (1, -1)):
    M = np.stack([X[:, 2 + ax], sign * A[:, ax], np.ones(n)], 1)
    coef, res, *_ = np.linalg.lstsq(M, NX[:, 2 + ax], rcond=None)
    pred = M @ coef
    r2 = (
        1
        - ((NX[:, 2 + ax] - pred) ** 2).sum() / ((NX[:, 2 + ax] - NX[:, 2 + ax].mean()) ** 2).sum()
    )
    print("axis", ax, "v' ~ v, a: coef", coef.round(3), "R2", r2.round(4))
    M2 = np.stack([X[:, 2 + ax], np.ones(n)], 1)
    c2, *_ = np.linalg.lstsq(M2, NX[:, 2 + ax], rcond=None)
    p2 = M2 @ c2
    print(
        "   without a: R2",
        (
            1
            - ((NX[:, 2 + ax] - p2) ** 2).sum()
            / ((NX[:, 2 + ax] - NX[:, 2 + ax].mean()) ** 2).sum()
        ).round(4),
    )
print("obs abs max", np.abs(X[:, :4]).max(0).round(2), "vel std", X[:, 2:4].std(0).round(2))
print("actions abs>0.99", (np.abs(A) > 0.99).mean().round(3))
