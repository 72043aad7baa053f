"""IVFCallback settings side by side: one DQN + HER run on FourRooms, one callback per setting.

Every callback sees the same transitions and bootstraps with the same greedy policy, so the
error against the policy's Monte Carlo success (from every start state, every option) compares
the settings alone. docs/learners.md ("IVFCallback's defaults, and why") quotes its output.

    python scripts/ivf_defaults_sweep.py --steps 20000 --seed 0
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401 - registers InitSet-*
from sb3_initsets.callbacks import IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values, value_error

TABLE4 = {"gamma": 0.99, "learning_rate": 1e-4, "tau": 5e-3}
SETTINGS = {
    "Table 4, cut-offs bootstrap": dict(ivf_kwargs=TABLE4, horizon_is_failure=False),
    "gamma 1, cut-offs fail": dict(ivf_kwargs={**TABLE4, "gamma": 1.0}),
    "+ lr 1e-3": dict(ivf_kwargs={**TABLE4, "gamma": 1.0, "learning_rate": 1e-3}),
    "+ tau 0.05 (the default)": dict(),
    "default, lr 3e-4, tau 0.02": dict(ivf_kwargs={"learning_rate": 3e-4, "tau": 0.02}),
    "default, bce loss": dict(ivf_kwargs={"loss": "bce"}),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--horizon", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    torch.set_num_threads(1)
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=a.horizon)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_starts=500,
        exploration_fraction=0.5,
        seed=a.seed,
    )
    cbs = {name: IVFCallback(**kw) for name, kw in SETTINGS.items()}
    t = time.perf_counter()
    model.learn(a.steps, callback=list(cbs.values()))
    success = start_state_success(model, env)
    print(f"{a.steps} steps in {time.perf_counter() - t:.0f} s; MC success {success.mean():.3f}")
    print(f"{'IVFCallback setting':32s}{'mean V':>8s}{'MAE':>8s}")
    for name, cb in cbs.items():
        v = start_state_values(cb.ivf, env)
        print(f"{name:32s}{v.mean():>8.3f}{value_error(v, success):>8.3f}")


if __name__ == "__main__":
    main()
