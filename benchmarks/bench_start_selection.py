"""The manipulation experiment's overhead, in one run, against the obvious baselines.

- training: environment steps per second of TD3 trained through ``SelectedStarts`` +
  ``StartSelectionCallback`` with a learner (per-episode scoring of all 250 starts, choice,
  learner update: classifier refit from scratch, IVF update) against plain ``TD3.learn`` on
  the same domain with uniform random starts, same network, batch and seed. Blocks of each are
  interleaved (``--blocks``) and the best block of each is kept (background load hits both).
- evaluation: wall time of one 250-start evaluation (``evaluate_start_states`` with the
  actor and exploration noise) against 250 plain ``reset`` + rollouts with the same actor.

    .venv/bin/python benchmarks/bench_start_selection.py --task door --method weighted \
        --steps 300 --blocks 2 [--preset cpu]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th

from sb3_initsets.experiments.manipulation import (
    DEFAULT_BONUS,
    ManipulationConfig,
    make_domain,
    make_selector,
)
from sb3_initsets.start_selection import (
    SelectedStarts,
    StartSelectionCallback,
    actor_policy,
    evaluate_start_states,
)


def _td3(env, cfg: ManipulationConfig):  # noqa: ANN001, ANN202
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    n = env.action_space.shape[0]
    return TD3(
        "MlpPolicy",
        env,
        learning_rate=cfg.learning_rate,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        action_noise=NormalActionNoise(np.zeros(n), np.full(n, cfg.exploration_std)),
        policy_kwargs={"net_arch": list(cfg.net_arch)},
        seed=cfg.seed,
        device="cpu",
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="door")
    ap.add_argument("--method", default="weighted")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--steps", type=int, default=300, help="steps per timed block")
    ap.add_argument("--blocks", type=int, default=2)
    ap.add_argument(
        "--eval-starts",
        type=int,
        default=250,
        help="start states in the evaluation comparison (fewer: a shorter run, same per-start cost)",
    )
    args = ap.parse_args()
    th.set_num_threads(1)
    # learning starts early so that the timed blocks include TD3 updates and learner fits
    cfg = ManipulationConfig.from_preset(
        args.preset, task=args.task, method=args.method, learning_starts=50,
        ivf_learning_starts=50, gestation=1,
    )  # fmt: skip
    plain_dom, sel_dom = make_domain(args.task), make_domain(args.task)
    selector = make_selector(
        sel_dom, args.method, bonus=DEFAULT_BONUS[args.method], gestation=1,
        ivf_learning_starts=50, seed=0,
    )  # fmt: skip
    plain = _td3(plain_dom, cfg)
    wrapped = SelectedStarts(sel_dom, selector)
    ours = _td3(wrapped, cfg)
    cb = StartSelectionCallback()
    # warm-up: fill past learning_starts, so both time the same regime
    plain.learn(100)
    ours.learn(100, callback=cb)
    best = {"plain": 0.0, "ours": 0.0}
    ratios = []
    for _ in range(args.blocks):
        t = time.perf_counter()
        plain.learn(args.steps, reset_num_timesteps=False)
        p_rate = args.steps / (time.perf_counter() - t)
        t = time.perf_counter()
        ours.learn(args.steps, callback=cb, reset_num_timesteps=False)
        o_rate = args.steps / (time.perf_counter() - t)
        best["plain"], best["ours"] = max(best["plain"], p_rate), max(best["ours"], o_rate)
        ratios.append(o_rate / p_rate)
        print(f"  block: plain {p_rate:.1f} steps/s, ours {o_rate:.1f}, ratio {ratios[-1]:.3f}")
    lrn = selector.scorer
    print(
        f"{args.task}/{args.method} ({args.preset}): plain TD3.learn {best['plain']:.2f} steps/s, "
        f"with start selection {best['ours']:.2f} steps/s, ratio {best['ours'] / best['plain']:.2f} "
        f"(episodes {wrapped.n_episodes}, "
        f"classifier fits {lrn.classifier.n_fits if lrn.classifier else 0}, "
        f"IVF updates {lrn.ivf.n_updates if lrn.ivf else 0}); per-block ratios median "
        f"{np.median(ratios):.3f}, range {min(ratios):.3f}-{max(ratios):.3f}"
    )
    actor = actor_policy(ours)
    pol = lambda o: actor(o[None], None)[0].numpy()  # noqa: E731
    eval_dom = make_domain(args.task)
    n = args.eval_starts
    act_shape = eval_dom.action_space.shape
    t_eval, t_plain, steps = [], [], [0, 0]
    for _ in range(2):  # interleaved twice; the same actor, noise and starts
        t = time.perf_counter()
        ok = evaluate_start_states(eval_dom, pol, n, noise_std=cfg.exploration_std, seed=0)
        t_eval.append(time.perf_counter() - t)
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        for i in range(n):  # the baseline: plain resets and rollouts
            obs, _ = eval_dom.reset(options={"start_state": i})
            done = False
            while not done:
                a = np.clip(pol(obs) + rng.normal(0, cfg.exploration_std, act_shape), -1, 1)
                obs, _, term, trunc, _ = eval_dom.step(a.astype(np.float32))
                steps[1] += 1
                done = term or trunc
        t_plain.append(time.perf_counter() - t)
    print(
        f"{n}-start evaluation {min(t_eval):.2f} s, {n} plain resets + rollouts "
        f"{min(t_plain):.2f} s ({steps[1] // 2} env steps, {int(ok.sum())} successes), "
        f"ratio (best of 2 each) {min(t_eval) / min(t_plain):.3f}, per pair "
        f"{[round(a / b, 3) for a, b in zip(t_eval, t_plain)]}"
    )


if __name__ == "__main__":
    main()
