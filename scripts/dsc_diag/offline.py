"""Train a fresh GoalTD3 offline on a dsc run's replay (or an .npz saved by her_compare.py's
SAVE=), evaluated on her_compare.py's short-goal pairs every 2,000 updates.

usage: python scripts/dsc_diag/offline.py RUN_DIR|REPLAY.npz UPDATES [MAX_GOAL_DIST [MIN_GOAL_DIST]]
(the distance filters keep only transitions whose goal is that far from the state).
Diagnosis of issue 12, see docs/results-dsc.md.
"""

import json
import sys

import numpy as np
import torch as th

from gym_options.domains.medium_maze import OPEN_CELLS, cell_centre
from gym_options.domains.point_maze import PointMediumMazeEnv
from sb3_initsets.skill_chaining.config import PRESETS
from sb3_initsets.skill_chaining.experiment import run_dsc
from sb3_initsets.skill_chaining.uvfa import GoalTD3

th.set_num_threads(1)
out, UPD = sys.argv[1], int(sys.argv[2])
if out.endswith(".npz"):
    import gymnasium as gym

    from sb3_initsets.skill_chaining.dsc import RobustDSC

    c0 = PRESETS["cpu"]
    dsc = RobustDSC(gym.make("InitSet-PointMediumMaze-v0"), config=c0, seed=0)
    z = np.load(out)
    buf0 = dsc.agent.model.replay_buffer
    m = len(z["x"])
    buf0.observations[:m, 0], buf0.next_observations[:m, 0] = z["x"], z["nx"]
    buf0.actions[:m, 0], buf0.rewards[:m, 0], buf0.dones[:m, 0] = z["a"], z["r"], z["d"]
    buf0.pos = m
else:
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
T, D, TOL = 50, 2.5, 0.5


def sample_pair(rng):
    c = cell_centre(OPEN_CELLS[int(rng.integers(len(OPEN_CELLS)))])
    s = c + rng.uniform(-1.0, 1.0, 2)
    while True:
        g = s + rng.uniform(-D, D, 2)
        if np.all(np.abs(g - c) < 1.55) and np.linalg.norm(g - s) > TOL:
            return s, g.astype(np.float32)


env = PointMediumMazeEnv()
env.reset(seed=0)
erng = np.random.default_rng(1234)
PAIRS = [sample_pair(erng) for _ in range(100)]


def evaluate(policy):
    succ, cos = 0, []
    for s, g in PAIRS:
        obs, _ = env.reset(options={"xy": s})
        a0 = policy(obs, g)
        d = g - obs[:2]
        ap = np.array([a0[0], -a0[1]])
        cos.append(ap @ d / (np.linalg.norm(ap) * np.linalg.norm(d) + 1e-8))
        for _ in range(T):
            obs, *_ = env.step(policy(obs, g))
            if np.linalg.norm(obs[:2] - g) < TOL:
                succ += 1
                break
    return succ, round(float(np.mean(cos)), 3)


# print("run's actor on short goals", evaluate(lambda o, g: dsc.agent.greedy(o, g)[0]))
c = dsc.config
fresh = GoalTD3(
    dsc.observation_space,
    dsc.goal_space,
    dsc.action_space,
    dsc.goal_test,
    net_arch=c.net_arch,
    batch_size=c.batch_size,
    seed=1,
)
src, dst = dsc.agent.model.replay_buffer, fresh.model.replay_buffer
n = src.size()
MAXD = float(sys.argv[3]) if len(sys.argv) > 3 else 1e9
x = src.observations[:n, 0]
gd = np.linalg.norm(x[:, :2] - x[:, -2:], axis=1)
MIND = float(sys.argv[4]) if len(sys.argv) > 4 else -1
keep = (gd < MAXD) & (gd >= MIND)
print(
    "keep", keep.mean().round(3), "frac r=0 kept", (src.rewards[:n, 0][keep] == 0).mean().round(3)
)
n = int(keep.sum())
for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
    getattr(dst, k)[:n] = getattr(src, k)[: src.size()][keep]
dst.pos = n
done = 0
while done < UPD:
    fresh.train(2000)
    done += 2000
    print("fresh offline", done, evaluate(lambda o, g: fresh.greedy(o, g)[0]), flush=True)
