"""How the untrained option policy explores in sweep 0 of the accuracy protocol (no updates).

For each agent setting and seed, build the protocol's GoalPolicy, roll it out as it behaves
(noisy nets, or DQN's epsilon = 1 at sweep 0) from every scored pair of the ``cpu`` preset
(InitSet-FourRooms-Symbolic-v0, every 4th start state), and report: success rate, distinct
cells visited per rollout, how many rollouts get a hindsight copy and its mean length (the
policy's first replay), and on the visited states how often the noisy action is the greedy one.

Usage:
    python scripts/rainbow_first_sweep.py [--seeds 0,1,2] [--net 256,256] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import torch as th

from gym_options.domain import find_domain
from sb3_initsets.experiments.accuracy import scored_pairs
from sb3_initsets.experiments.policy import GoalPolicy
from sb3_initsets.experiments.rollouts import BatchRollouts

ENV = "InitSet-FourRooms-Symbolic-v0"

#: setting -> (agent, GoalPolicy overrides)
SETTINGS = {
    "dqn (epsilon 1)": ("dqn", {}),
    "rainbow sigma_0 0.5 (protocol)": ("rainbow", {}),
    "rainbow sigma_0 0.5, one draw per batch": ("rainbow", {}),
    "rainbow sigma_0 2": ("rainbow", {"noisy_std": 2.0}),
    "rainbow sigma_0 0.5, no C51": ("rainbow", {"distributional": False}),
}


def measure(name: str, seed: int, net: list[int]) -> dict[str, float]:
    agent, kw = SETTINGS[name]
    th.manual_seed(seed)
    np.random.seed(seed)  # noqa: NPY002
    view = gym.make(ENV)
    domain = find_domain(view)
    valid = scored_pairs(domain)
    valid[np.arange(len(valid)) % 4 != 0] = False
    pairs = list(zip(*np.nonzero(valid)))
    p = GoalPolicy(
        view.observation_space,
        view.action_space,
        domain.goal_reached,
        agent=agent,
        seed=seed,
        net_arch=net,
        **kw,
    )
    agree: list[float] = []

    def act(obs):
        if "one draw per batch" in name:  # the old acting path: one noise sample per forward
            q_net = p.model.q_net
            q_net.reset_noise()
            t = p._obs_tensor(obs)
            a = q_net.q_values(t).argmax(1).numpy()
        else:
            a = p.act(obs)
        agree.append(float((a == p.greedy(obs)).mean()))
        return a

    trajs = BatchRollouts(lambda: find_domain(gym.make(ENV)), len(pairs)).run(pairs, act)
    cells = [len({tuple(c) for c in np.rint(t.observations["achieved_goal"] * 18)}) for t in trajs]
    copies = [p.hindsight(t) for t in trajs]
    lengths = [h.length for h in copies if h is not None]
    return {
        "success": float(np.mean([t.success for t in trajs])),
        "cells_per_rollout": float(np.mean(cells)),
        "with_hindsight_copy": float(np.mean([h is not None for h in copies])),
        "copy_length": float(np.mean(lengths)) if lengths else 0.0,
        "noisy_is_greedy": float(np.mean(agree)) if agent == "rainbow" else 0.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--net", default="256,256")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    th.set_num_threads(1)
    net = [int(v) for v in args.net.split(",")]
    out = {}
    print("| setting | success | cells visited per rollout | rollouts with a hindsight copy "
          "| copy length | noisy action = greedy |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    for name in SETTINGS:
        rows = [measure(name, int(s), net) for s in args.seeds.split(",")]
        out[name] = rows
        m = {k: np.mean([r[k] for r in rows]) for k in rows[0]}
        sd = {k: np.std([r[k] for r in rows]) for k in rows[0]}
        cell = lambda k, m=m, sd=sd: f"{m[k]:.3f} ± {sd[k]:.3f}"  # noqa: E731
        print(
            f"| {name} | {cell('success')} | {cell('cells_per_rollout')} "
            f"| {cell('with_hindsight_copy')} | {cell('copy_length')} | {cell('noisy_is_greedy')} |",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
