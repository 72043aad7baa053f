"""RainbowDQN: training speed against SB3 DQN, and sample efficiency on goal-conditioned FourRooms.

Usage:
    python benchmarks/bench_rainbow.py [--speed-steps 2000] [--repeats 3] [--threads 1]
        [--steps 6000] [--seeds 0 1 2] [--eval-pairs 200] [--her] [--skip-speed] [--skip-efficiency]

(a) Speed: ``learn`` wall time of SB3 ``DQN``, ``DQN`` with fused Adam (RainbowDQN's default
    optimizer, to show how much of the gap the optimizer alone closes), ``RainbowDQN`` with every
    component off (plain DQN) and full Rainbow, all on the same env with the same shared
    settings. Each model is built and warmed up once, then timed ``--repeats`` times in
    interleaved order (A B C D A B C D ...); the best time per model is kept, which filters out
    other processes on a shared machine. Figures to quote: the ratios to SB3 DQN (target >= 0.6x).
(b) Sample efficiency: RainbowDQN (all components, Table 3 defaults) and SB3 DQN train
    goal-conditioned option policies pi(s, g) on ``InitSet-FourRooms-Symbolic-v0`` (one episode is
    one option rollout of at most 50 steps from a start state, reward 1 on reaching the room
    centre) for ``--steps`` env steps per seed; then each policy runs greedily from a fixed
    random set of ``--eval-pairs`` (option, start state) pairs and the success rate is reported
    as mean and sample std over ``--seeds``. ``--her`` gives both learners SB3's HerReplayBuffer
    ("future", 4 relabels); RainbowDQN then runs without n-step returns and prioritized replay,
    the only combination it accepts with HER (see docs/rainbow.md).

``--threads 1`` is the default: on a loaded 2-core machine torch's OpenMP pool oversubscribes the
cores and small-network timings (both sides) become noise.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_initsets import RainbowDQN
from sb3_initsets.rainbow import PLAIN_DQN

PLAIN = dict(PLAIN_DQN)
# Shared by every model of part (a)
SPEED_COMMON: dict[str, Any] = dict(
    learning_starts=100,
    buffer_size=10_000,
    batch_size=32,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=1_000,
    learning_rate=1e-4,
    policy_kwargs=dict(net_arch=[64, 64]),
)
# Part (b): paper Table 3 (replay 3e5, replay start 1024, lr 1e-4) for both learners
EFFICIENCY_COMMON: dict[str, Any] = dict(
    learning_rate=1e-4,
    buffer_size=300_000,
    learning_starts=1024,
    batch_size=32,
    train_freq=4,
    target_update_interval=1_000,
)


def speed(env_id: str, steps: int, repeats: int, seed: int) -> dict[str, float]:
    """Best-of-``repeats`` training steps/s per model, measured interleaved."""
    policy = (
        "MultiInputPolicy"
        if isinstance(gym.make(env_id).observation_space, gym.spaces.Dict)
        else "MlpPolicy"
    )
    fused = dict(
        SPEED_COMMON, policy_kwargs=dict(net_arch=[64, 64], optimizer_kwargs=dict(fused=True))
    )
    makers: dict[str, Callable[[], BaseAlgorithm]] = {
        "SB3 DQN": lambda: DQN(policy, env_id, seed=seed, **SPEED_COMMON),
        "SB3 DQN, fused Adam": lambda: DQN(policy, env_id, seed=seed, **fused),
        "RainbowDQN plain (all off)": lambda: RainbowDQN(
            policy, env_id, seed=seed, **SPEED_COMMON, **PLAIN
        ),
        "RainbowDQN full": lambda: RainbowDQN(policy, env_id, seed=seed, **SPEED_COMMON),
    }
    models = {name: make() for name, make in makers.items()}
    for model in models.values():  # warm-up: fill past learning_starts, first-call allocations
        model.learn(500)
    best = dict.fromkeys(models, float("inf"))
    for _ in range(repeats):
        for name, model in models.items():
            t = time.perf_counter()
            model.learn(steps, reset_num_timesteps=False)
            best[name] = min(best[name], time.perf_counter() - t)
    return {name: steps / seconds for name, seconds in best.items()}


def success_rate(model: BaseAlgorithm, pairs: np.ndarray) -> float:
    """Fraction of (option, start state) pairs whose greedy rollout reaches the goal."""
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    successes = 0
    for option, start in pairs:
        obs, _ = env.reset(options={"option": int(option), "start_state": int(start)})
        terminated = truncated = False
        info: dict[str, Any] = {}
        while not (terminated or truncated):
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
        successes += bool(info.get("is_success", False))
    return successes / len(pairs)


def efficiency(steps: int, seeds: list[int], n_pairs: int, her: bool) -> dict[str, list[float]]:
    import gym_options  # noqa: F401 - registers InitSet-*

    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    domain = env.get_wrapper_attr("domain")
    n_options, n_starts = len(domain.options), len(domain.start_states)
    rng = np.random.default_rng(12345)  # the same evaluation pairs for every run
    pairs = np.stack(
        [rng.integers(0, n_options, n_pairs), rng.integers(0, n_starts, n_pairs)], axis=1
    )
    rainbow_kwargs: dict[str, Any] = dict(EFFICIENCY_COMMON)
    dqn_kwargs: dict[str, Any] = dict(EFFICIENCY_COMMON)
    rainbow_name, dqn_name = "RainbowDQN (all components)", "SB3 DQN"
    if her:  # HER "future", 4 relabels; RainbowDQN then runs without n-step returns and PER
        relabel = dict(
            replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4)
        )
        rainbow_kwargs.update(relabel, n_steps=1, prioritized_replay=False)
        dqn_kwargs.update(relabel)
        rainbow_name, dqn_name = "RainbowDQN + HER (no PER/n-step)", "SB3 DQN + HER"
    env_id = "InitSet-FourRooms-Symbolic-v0"
    makers: dict[str, Callable[[int], BaseAlgorithm]] = {
        rainbow_name: lambda s: RainbowDQN(
            "MultiInputPolicy", gym.make(env_id), seed=s, **rainbow_kwargs
        ),
        dqn_name: lambda s: DQN("MultiInputPolicy", gym.make(env_id), seed=s, **dqn_kwargs),
    }
    results: dict[str, list[float]] = {name: [] for name in makers}
    for seed in seeds:
        for name, make in makers.items():
            t = time.perf_counter()
            model = make(seed)
            model.learn(steps)
            rate = success_rate(model, pairs)
            results[name].append(rate)
            print(
                f"  {name:<34} seed {seed}: success {rate:.3f}  ({time.perf_counter() - t:.0f} s)",
                flush=True,
            )
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speed-env", default="CartPole-v1", help="env of part (a)")
    p.add_argument("--speed-steps", type=int, default=2000, help="timed steps per repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steps", type=int, default=6000, help="training steps per seed, part (b)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument(
        "--eval-pairs", type=int, default=200, help="(option, start state) pairs evaluated"
    )
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    p.add_argument("--her", action="store_true", help="part (b) with HerReplayBuffer for both")
    p.add_argument("--skip-speed", action="store_true")
    p.add_argument("--skip-efficiency", action="store_true")
    a = p.parse_args()
    torch.set_num_threads(a.threads)

    if not a.skip_speed:
        print(
            f"(a) training speed on {a.speed_env}: best of {a.repeats} interleaved runs of "
            f"{a.speed_steps} steps, torch threads {a.threads}"
        )
        rates = speed(a.speed_env, a.speed_steps, a.repeats, seed=0)
        base = rates["SB3 DQN"]
        print(f"{'model':<30}{'steps/s':>10}{'vs SB3 DQN':>12}")
        for name, rate in rates.items():
            print(f"{name:<30}{rate:>10.0f}{rate / base:>11.2f}x")
        print("target: RainbowDQN >= 0.6x SB3 DQN\n")

    if not a.skip_efficiency:
        print(
            f"(b) FourRooms goal-conditioned option policies{' with HER' if a.her else ''}: "
            f"{a.steps} steps per seed, seeds {a.seeds}, "
            f"success on {a.eval_pairs} fixed (option, start state) pairs, greedy rollouts of <= 50 steps"
        )
        results = efficiency(a.steps, a.seeds, a.eval_pairs, a.her)
        print(f"{'learner':<34}{'mean':>8}{'std':>8}  per seed")
        for name, rates_ in results.items():
            std = statistics.stdev(rates_) if len(rates_) > 1 else 0.0
            print(
                f"{name:<34}{np.mean(rates_):>8.3f}{std:>8.3f}  {', '.join(f'{r:.3f}' for r in rates_)}"
            )


if __name__ == "__main__":
    main()
