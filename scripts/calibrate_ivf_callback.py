"""Calibrate ``test_ivf_callback_learns_the_success_probabilities_of_the_greedy_policy``.

Runs the test's setting (DQN that never trains on the 7-cell slippery chain, IVFCallback with
bootstrap="policy") for several seeds and prints, per seed, the learned IVF's error against the
exact success probabilities of the model's greedy policy, next to two learners that do not
learn: a constant that knows the true mean, and the untrained IVF.

Usage:
    python scripts/calibrate_ivf_callback.py [--steps 2000] [--seeds 0 1 2] [--lr 3e-3] ...
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from stable_baselines3 import DQN

from sb3_initsets.callbacks import IVFCallback
from sb3_initsets.learners.ivf import IVF
from sb3_initsets.learners.toy_envs import make_chain

N, GAMMA = 7, 0.99


def _states(onehot: np.ndarray) -> dict[str, np.ndarray]:
    cell = onehot.argmax(1)
    return {"observation": onehot, "achieved_goal": (cell / (N - 1)).astype(np.float32)[:, None]}


def errors(ivf: IVF, cb: IVFCallback, dom) -> tuple[np.ndarray, np.ndarray]:
    def policy(onehot, goals):
        return cb.greedy_policy(_states(onehot), np.asarray(goals, np.float32)).cpu().numpy()

    truth = dom.success_probabilities(policy=policy, gamma=GAMMA)
    eye = np.eye(N, dtype=np.float32)
    err, const = [], []
    for k, option in enumerate(dom.options):
        starts = [s for s in range(1, N) if s != option.info["cell"]]
        goals = np.repeat(option.goal[None], len(starts), 0).astype(np.float32)
        v = ivf.value(_states(eye[starts]), goals, policy=cb.greedy_policy)
        err.append(np.abs(v - truth[k, starts]))
        const.append(np.abs(truth[k, starts].mean() - truth[k, starts]))
    return np.concatenate(err), np.concatenate(const)


def run(seed: int, a: argparse.Namespace) -> None:
    t0, c0 = time.time(), time.process_time()
    env = make_chain(n_states=N, slip=0.2, horizon=30)
    model = DQN(
        "MultiInputPolicy",
        env,
        policy_kwargs={"net_arch": [32]},
        learning_starts=10**9,
        buffer_size=5000,
        seed=seed,
    )
    ivf_kwargs = {"net_arch": (64,), "gamma": GAMMA, "learning_rate": a.lr, "tau": a.tau}
    cb = IVFCallback(
        ivf_kwargs={**ivf_kwargs, "batch_size": 64, "seed": seed},
        train_freq=a.train_freq,
        gradient_steps=a.gradient_steps,
    )
    model.learn(a.steps, callback=cb)
    err, const = errors(cb.ivf, cb, env.unwrapped)
    untrained = IVF(cb.ivf.observation_space, cb.ivf.goal_space, cb.ivf.action_space, seed=seed)
    u, _ = errors(untrained, cb, env.unwrapped)
    print(
        f"seed {seed}: learned mean {err.mean():.3f} max {err.max():.3f} | constant mean "
        f"{const.mean():.3f} | untrained mean {u.mean():.3f} max {u.max():.3f} | "
        f"{time.time() - t0:.0f} s wall, {time.process_time() - c0:.1f} s CPU",
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--train-freq", type=int, default=1)
    p.add_argument("--gradient-steps", type=int, default=2)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--tau", type=float, default=0.05)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    a = p.parse_args()
    th.set_num_threads(1)
    for s in a.seeds:
        run(s, a)


if __name__ == "__main__":
    main()
