"""IVFCallback settings side by side: one DQN + HER run on FourRooms, one callback per setting.

Every callback sees the same transitions and bootstraps with the same greedy policy, so the
error against the policy's Monte Carlo success (from every start state, every option) compares
the settings alone. docs/learners.md ("IVFCallback's defaults, and why") quotes its output.

    python scripts/ivf_defaults_sweep.py --steps 20000 --seed 0
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401 - registers InitSet-*
from sb3_initsets.callbacks import FORMER_CALLBACK_IVF_DEFAULTS, IVFCallback
from sb3_initsets.evaluation import start_state_success, start_state_values, value_error

TABLE4 = {"gamma": 0.99, "learning_rate": 1e-4, "tau": 5e-3}
SETTINGS = {
    "Table 4, cut-offs bootstrap": dict(ivf_kwargs=TABLE4, horizon_is_failure=False),
    "gamma 1, cut-offs fail": dict(ivf_kwargs={**TABLE4, "gamma": 1.0}),
    "+ lr 1e-3": dict(ivf_kwargs={**TABLE4, "gamma": 1.0, "learning_rate": 1e-3}),
    "+ tau 0.05 (the former default)": dict(ivf_kwargs=FORMER_CALLBACK_IVF_DEFAULTS, train_freq=32),
    "the default (+ batch 128, lr 3e-3, bce)": dict(),
    "default, lr 3e-4, tau 0.02": dict(ivf_kwargs={"learning_rate": 3e-4, "tau": 0.02}),
    "default, bce loss": dict(ivf_kwargs={"loss": "bce"}),
    "default, batch 128, lr 3e-3": dict(ivf_kwargs={"batch_size": 128, "learning_rate": 3e-3}),
    "default, batch 256, lr 3e-3": dict(ivf_kwargs={"batch_size": 256, "learning_rate": 3e-3}),
    "default, prioritized": dict(ivf_kwargs={"prioritized": True}),
    "default, 4x updates": dict(train_freq=8),
    "default, prioritized, 4x updates": dict(ivf_kwargs={"prioritized": True}, train_freq=8),
    "default, tau 0.2": dict(ivf_kwargs={"tau": 0.2}),
    "default, 5-step": dict(n_step=5),
    "default, 10-step": dict(n_step=10),
    "default, 25-step": dict(n_step=25),
    "default, 50-step": dict(n_step=50),
}
#: examples/ivf_callback_four_rooms.py's DQN (``--example``)
EXAMPLE_DQN = dict(
    learning_rate=1e-3,
    target_update_interval=500,
    exploration_fraction=0.3,
    exploration_final_eps=0.05,
)


def on_base(kw: dict, base: str) -> dict:
    """IVFCallback kwargs over the former defaults (and schedule) when ``base`` says so."""
    if base != "former":
        return kw
    ivf_kwargs = {**FORMER_CALLBACK_IVF_DEFAULTS, **kw.get("ivf_kwargs", {})}
    return {"train_freq": 32, **kw, "ivf_kwargs": ivf_kwargs}  # the former schedule too


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--horizon", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    p.add_argument("--example", action="store_true", help="the IVF example's DQN settings")
    p.add_argument("--dqn", default="{}", help="JSON of DQN keyword overrides")
    p.add_argument(
        "--base",
        choices=["current", "former"],
        default="current",
        help="IVF settings under each setting's ivf_kwargs: the callback's defaults, or the "
        "former ones (FORMER_CALLBACK_IVF_DEFAULTS: batch 32, lr 1e-3, MSE)",
    )
    a = p.parse_args()
    torch.set_num_threads(1)
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=a.horizon)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_starts=500,
        seed=a.seed,
        **{
            **(EXAMPLE_DQN if a.example else {"exploration_fraction": 0.5}),
            **json.loads(a.dqn),
        },
    )
    cbs = {name: IVFCallback(**on_base(SETTINGS[name], a.base)) for name in a.settings}
    t = time.perf_counter()
    model.learn(a.steps, callback=list(cbs.values()))
    success = start_state_success(model, env)
    print(f"{a.steps} steps in {time.perf_counter() - t:.0f} s; MC success {success.mean():.3f}")
    print(f"(option, start state) pairs: {success.size}, successful: {int((success > 0.5).sum())}")
    print(f"{'IVFCallback setting':32s}{'mean V':>8s}{'MAE':>8s}{'MAE succ':>9s}{'MAE fail':>9s}")
    ok = success > 0.5
    for name, cb in cbs.items():
        v = start_state_values(cb.ivf, env)
        print(
            f"{name:32s}{v.mean():>8.3f}{value_error(v, success):>8.3f}"
            f"{np.abs(v - success)[ok].mean():>9.3f}{np.abs(v - success)[~ok].mean():>9.3f}"
        )


if __name__ == "__main__":
    main()
