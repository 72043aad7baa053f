"""The IVF on a policy that does not move: epsilon-greedy shortest paths on FourRooms.

Separates the IVF's own accuracy from the option policy's learning. The behaviour policy takes
the shortest-path action to the option's room centre with probability 1 - epsilon (a random one
otherwise); the IVF, built with IVFCallback's defaults (``CALLBACK_IVF_DEFAULTS``) and its update
schedule (``gradient_steps`` minibatches every ``train_freq`` transitions, horizon cut-offs
done), bootstraps with the *greedy* shortest-path action, so its target is the greedy policy's
success within H from s: exactly ``distance(s0, goal) <= H`` at the start states, the truth
every setting is scored against. Options and start states are drawn uniformly, as in
IVFCallback's examples. The MAE is printed at several budgets, per setting (same transitions).

    python scripts/ivf_fixed_policy.py --steps 20000 --seed 0
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

import gym_options  # noqa: F401 - registers InitSet-*
from gym_options.domains.four_rooms import SIZE
from sb3_initsets.callbacks import CALLBACK_IVF_DEFAULTS, FORMER_CALLBACK_IVF_DEFAULTS
from sb3_initsets.common.nstep import NStepWindows
from sb3_initsets.learners.ivf import IVF

#: setting -> (IVF kwargs over the callback's defaults, train_freq, gradient_steps, cut-offs
#: fail, the state includes the fraction of the horizon left[, n-step target])
ALL_SETTINGS = {
    "default": ({}, 32, 4, True, False),
    "bce": ({"loss": "bce"}, 32, 4, True, False),
    "4x updates": ({}, 8, 4, True, False),
    "bce, 4x updates": ({"loss": "bce"}, 8, 4, True, False),
    "cut-offs bootstrap": ({}, 32, 4, False, False),
    "time left in the state": ({}, 32, 4, True, True),
    "time left, 5-step": ({}, 32, 4, True, True, 5),
    "time left, 10-step": ({}, 32, 4, True, True, 10),
    "time left, 25-step": ({}, 32, 4, True, True, 25),
    "time left, batch 128": ({"batch_size": 128}, 32, 4, True, True),
    "time left, lr 3e-3": ({"learning_rate": 3e-3}, 32, 4, True, True),
    "time left, 128x128": ({"net_arch": (128, 128)}, 32, 4, True, True),
    "time left, batch 64, lr 3e-3": ({"batch_size": 64, "learning_rate": 3e-3}, 32, 4, True, True),
    "time left, batch 128, lr 3e-3, tau 0.1": (
        {"batch_size": 128, "learning_rate": 3e-3, "tau": 0.1},
        32,
        4,
        True,
        True,
    ),
    "time left, batch 128, lr 3e-3": (
        {"batch_size": 128, "learning_rate": 3e-3},
        32,
        4,
        True,
        True,
    ),
    "time left, batch 128, lr 3e-3, bce": (
        {"batch_size": 128, "learning_rate": 3e-3, "loss": "bce"},
        32,
        4,
        True,
        True,
    ),
    "time left, batch 256, lr 3e-3": (
        {"batch_size": 256, "learning_rate": 3e-3},
        32,
        4,
        True,
        True,
    ),
    "time left, batch 128, 2x fewer updates, lr 3e-3": (
        {"batch_size": 128, "learning_rate": 3e-3},
        64,
        4,
        True,
        True,
    ),
}
TIME_KEY = "time_left"


class ShortestPath:
    """Greedy shortest-path actions of every (goal, x, y, direction), looked up in batches."""

    def __init__(self, domain) -> None:
        self.cells = [o.info["cell"] for o in domain.options]
        grid = np.stack(np.meshgrid(range(SIZE), range(SIZE), range(4), indexing="ij"), -1)
        xyd = grid.reshape(-1, 3)
        ok = domain.free[xyd[:, 0], xyd[:, 1]]
        self.table = np.zeros((len(self.cells), SIZE, SIZE, 4), np.int64)
        self.dist = []
        for i, c in enumerate(self.cells):
            dist = domain.distances_to(c)
            self.dist.append(dist)
            acts = domain.greedy_actions(dist, xyd[ok])
            self.table[i][tuple(xyd[ok].T)] = acts

    def goal_index(self, goal: np.ndarray) -> np.ndarray:
        g = np.rint(np.asarray(goal) * (SIZE - 1)).astype(np.int64)
        cells = np.array(self.cells)
        return np.argmax((g[:, None, :] == cells[None]).all(-1), axis=1)

    def __call__(self, obs: dict[str, np.ndarray], goal: np.ndarray) -> np.ndarray:
        xyd = np.rint(np.asarray(obs["observation"]) * [SIZE - 1, SIZE - 1, 3]).astype(np.int64)
        gi = self.goal_index(goal)
        return self.table[gi, xyd[:, 0], xyd[:, 1], xyd[:, 2]]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--horizon", type=int, default=25)
    p.add_argument("--epsilon", type=float, default=0.3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--evals", type=int, default=4, help="budgets at which the MAE is printed")
    p.add_argument("--json", default=None)
    p.add_argument(
        "--base",
        choices=["current", "former"],
        default="current",
        help="IVF settings under each setting's overrides: the callback's defaults, or the "
        "former ones (FORMER_CALLBACK_IVF_DEFAULTS: batch 32, lr 1e-3, MSE)",
    )
    p.add_argument("--settings", nargs="+", default=list(ALL_SETTINGS), choices=list(ALL_SETTINGS))
    a = p.parse_args()
    SETTINGS = {k: ALL_SETTINGS[k] for k in a.settings}
    base = FORMER_CALLBACK_IVF_DEFAULTS if a.base == "former" else CALLBACK_IVF_DEFAULTS
    torch.set_num_threads(1)
    rng = np.random.default_rng(a.seed)
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=a.horizon, sampler="uniform")
    d = env.unwrapped
    pi = ShortestPath(d)
    plain = {k: env.observation_space[k] for k in ("observation", "achieved_goal")}
    timed = spaces.Dict({**plain, TIME_KEY: spaces.Box(0.0, 1.0, (1,), np.float32)})
    goal_space = env.observation_space["desired_goal"]
    ivfs = {
        name: IVF(
            timed if time_aware else spaces.Dict(plain),
            goal_space,
            env.action_space,
            **{**base, **kw},
            policy=pi,
            seed=a.seed,
        )
        for name, (kw, _, _, _, time_aware, *_) in SETTINGS.items()
    }
    windows = {name: NStepWindows(st[5] if len(st) > 5 else 1, 1) for name, st in SETTINGS.items()}
    # the truth: greedy shortest path succeeds from s0 iff its distance to the goal is <= H
    s0 = [(*s.state.agent_pos, s.state.agent_dir) for s in d.start_states]
    truth = np.array([[dist[x, y, r] <= a.horizon for x, y, r in s0] for dist in pi.dist], float)
    s0_obs = {
        "observation": np.array(
            [(x / (SIZE - 1), y / (SIZE - 1), r / 3) for x, y, r in s0], np.float32
        ),
        "achieved_goal": np.array([(x / (SIZE - 1), y / (SIZE - 1)) for x, y, _ in s0], np.float32),
    }

    def mae(ivf: IVF, time_aware: bool) -> dict[str, float]:
        err = []
        obs0 = {**s0_obs, TIME_KEY: np.ones((len(s0), 1), np.float32)} if time_aware else s0_obs
        for o, c in enumerate(pi.cells):
            goal = np.tile(np.array(c, np.float32) / (SIZE - 1), (len(s0), 1))
            err.append(np.abs(np.asarray(ivf.value(obs0, goal)) - truth[o]))
        e = np.stack(err)
        return {
            "mae": round(float(e.mean()), 3),
            "mae_success": round(float(e[truth > 0.5].mean()), 3),
            "mae_failure": round(float(e[truth <= 0.5].mean()), 3),
        }

    evals = set(np.linspace(a.steps / a.evals, a.steps, a.evals).astype(int).tolist())
    out: dict = {"steps": a.steps, "horizon": a.horizon, "epsilon": a.epsilon, "seed": a.seed}
    out["truth_success"] = round(float(truth.mean()), 3)
    out["budgets"] = {}
    obs, _ = env.reset(seed=a.seed)
    k = 0  # steps into the current rollout
    t0 = time.perf_counter()
    for t in range(1, a.steps + 1):
        state = {key: obs[key][None] for key in ("observation", "achieved_goal")}
        act = int(pi(state, obs["desired_goal"][None])[0])
        if rng.random() < a.epsilon:
            act = int(rng.integers(3))
        nxt, _, term, trunc, info = env.step(act)
        nstate = {key: nxt[key][None] for key in ("observation", "achieved_goal")}
        c = np.array([info["is_success"]], np.float32)
        left = np.array([[(a.horizon - k) / a.horizon]], np.float32)
        left_next = np.array([[(a.horizon - k - 1) / a.horizon]], np.float32)
        for name, (_, freq, steps, cutoff_fails, time_aware, *_) in SETTINGS.items():
            done = np.array([term or (trunc and cutoff_fails)])
            s_, n_ = state, nstate
            if time_aware:
                s_, n_ = {**state, TIME_KEY: left}, {**nstate, TIME_KEY: left_next}
            ivf = ivfs[name]
            rows = windows[name].push(
                s_, obs["desired_goal"][None], np.array([act]), n_, c, done, [term or trunc]
            )
            if rows is not None:
                ivf.add(*rows)
            if t % freq == 0 and ivf.size >= ivf.batch_size:
                ivf.update(steps)
        obs, k = nxt, k + 1
        if term or trunc:
            obs, _ = env.reset()
            k = 0
        if t in evals:
            out["budgets"][t] = {
                name: {**mae(ivfs[name], SETTINGS[name][4]), "updates": ivfs[name].n_updates}
                for name in SETTINGS
            }
            print(t, json.dumps(out["budgets"][t]), flush=True)
    out["seconds"] = round(time.perf_counter() - t0)
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
