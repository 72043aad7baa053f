"""Env steps per second of a RobustDSC run against plain SB3 ``TD3.learn`` with HER (one run).

Both train the same TD3 (same network, batch, one gradient step per env step) on
InitSet-PointMediumMaze-v0: the baseline through the option-execution view with SB3's
HerReplayBuffer (``final`` strategy, one relabelled goal, as DSC stores each transition with
the reached goal once), RobustDSC with its whole chain bookkeeping (option selection,
termination tests, two stored copies per transition, IVF updates, classifier refits from
scratch after every episode). The two alternate ``--repeats`` times in one process so load
drifts hit both; the figure to quote is the ratio of the medians.

Usage:
    python benchmarks/bench_dsc.py [--steps 2000] [--repeats 2] [--net 64 64] [--batch 128]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import TD3, HerReplayBuffer

import gym_options  # noqa: F401 - registers InitSet-*
from gym_options import FixedSampler, OptionExecution
from sb3_initsets.skill_chaining import PRESETS, RobustDSC


def baseline(
    steps: int, net: list[int], batch: int, horizon: int, seed: int
) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second) of plain TD3.learn with HER.

    The replay has the DSC preset's size: SB3's ``HerReplayBuffer.sample`` scans the whole
    buffer for valid episodes on every call, so TD3's default 1e6 would slow the baseline.
    """
    env = OptionExecution(
        gym.make("InitSet-PointMediumMaze-v0").unwrapped,
        sampler=FixedSampler(option=0, start_state=None),
        horizon=horizon,
        reward_type="negative",
    )
    model = TD3(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 1, "goal_selection_strategy": "final"},
        learning_starts=horizon + 1,
        buffer_size=PRESETS["cpu"].buffer_size,
        batch_size=batch,
        policy_kwargs={"net_arch": net},
        seed=seed,
    )
    model.learn(horizon + 1)  # warm-up outside the clock: the first episode, no updates
    t, c = time.perf_counter(), time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t), steps / (time.process_time() - c)


def dsc(steps: int, net: list[int], batch: int, horizon: int, seed: int) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second) of RobustDSC training episodes."""
    cfg = PRESETS["cpu"].replace(
        net_arch=tuple(net),
        batch_size=batch,
        updates_per_step=1.0,
        option_horizon=horizon,
        warmup_episodes=1,
        episode_steps=4 * horizon,
        eval_every=10**6,  # evaluation episodes are not training steps: none in the clock
    )
    run = RobustDSC(
        gym.make("InitSet-PointMediumMaze-v0"),
        eval_env=gym.make("InitSet-PointMediumMaze-Eval-v0"),
        config=cfg,
        seed=seed,
    )
    run.learn(1)  # the random warm-up episode, outside the clock
    start, t, c = run.total_steps, time.perf_counter(), time.process_time()
    while run.total_steps - start < steps:
        run.learn(1)
    done = run.total_steps - start
    return done / (time.perf_counter() - t), done / (time.process_time() - c)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--net", type=int, nargs="+", default=[64, 64])
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--horizon", type=int, default=100, help="option horizon (baseline episode)")
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    res: dict[str, list[tuple[float, float]]] = {"base": [], "ours": []}
    for r in range(a.repeats):
        res["base"].append(baseline(a.steps, a.net, a.batch, a.horizon, r))
        res["ours"].append(dsc(a.steps, a.net, a.batch, a.horizon, r))
        (bw, bc), (ow, oc) = res["base"][-1], res["ours"][-1]
        print(
            f"repeat {r}: TD3.learn+HER {bw:.1f} steps/s wall ({bc:.1f} per CPU s), RobustDSC "
            f"{ow:.1f} ({oc:.1f}); ratio wall {ow / bw:.3f}, CPU {oc / bc:.3f}",
            flush=True,
        )
    for k, name in ((0, "wall"), (1, "CPU")):
        b = float(np.median([x[k] for x in res["base"]]))
        d = float(np.median([x[k] for x in res["ours"]]))
        ratios = [o[k] / x[k] for o, x in zip(res["ours"], res["base"])]
        print(
            f"| {name} | net {a.net} batch {a.batch}, 1 update/step | TD3.learn+HER {b:.1f} | "
            f"RobustDSC {d:.1f} | per-repeat ratio median {np.median(ratios):.3f}, range "
            f"{min(ratios):.3f}-{max(ratios):.3f} |"
        )


if __name__ == "__main__":
    main()
