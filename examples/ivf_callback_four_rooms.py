"""Learn an initiation value function and weighted initiation classifiers next to SB3 DQN.

Trains a goal-conditioned DQN on the FourRooms option-execution view with HER, while
IVFCallback learns V(s, g) (the probability that an option succeeds from s) and
InitiationClassifierCallback fits one Equation-1 weighted classifier per option. Then prints, per
option, the fraction of start states the learned initiation sets admit.

    python examples/ivf_callback_four_rooms.py --steps 20000
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*)
from sb3_initsets import InitiationClassifierCallback, IVFCallback


@dataclass
class Config:
    steps: int = 20_000
    """Environment steps of DQN training (one episode = one option rollout)."""
    seed: int = 0
    """Seed of the model, the env and the learners."""
    learning_starts: int = 500
    """Steps before DQN and the IVF start updating."""


def main(cfg: Config) -> dict[str, float]:
    torch.set_num_threads(1)
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_starts=cfg.learning_starts,
        exploration_fraction=0.5,
        seed=cfg.seed,
    )
    ivf = IVFCallback()
    classifiers = InitiationClassifierCallback(weighted=True, ivf=ivf)
    model.learn(cfg.steps, callback=[ivf, classifiers])

    domain = env.unwrapped
    admitted = {}
    for o, option in enumerate(domain.options):
        states, goals = [], []
        for i in range(len(domain.start_states)):
            obs, _ = env.reset(options={"option": o, "start_state": i})
            states.append(obs)
        batch = {k: np.stack([s[k] for s in states]) for k in ("observation", "achieved_goal")}
        goals = np.stack([s["desired_goal"] for s in states])
        v = ivf.ivf.value(batch, goals)
        admitted[option.name] = float((v > 0.5).mean())
        print(
            f"{option.name:14s} IVF admits {admitted[option.name]:.2f} of S0 (mean V {v.mean():.3f})"
        )
    return admitted


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=Config.steps)
    p.add_argument("--seed", type=int, default=Config.seed)
    a = p.parse_args()
    main(Config(steps=a.steps, seed=a.seed))
