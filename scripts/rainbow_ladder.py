"""Differential experiment: from DQN to full RainbowDQN, one component at a time.

Every variant runs the accuracy protocol (method ``always``: every pair trains the policy) with
the same network, schedule and data regime; only the option policy's components change. Per
sweep it records the behaviour policy's success (``true_size``, what the protocol scores: noisy
acting for RainbowDQN, epsilon-greedy for DQN) and the greedy success of the same network
(mean weights, no epsilon) on every scored pair, measured after the sweep's updates.

Usage:
    python scripts/rainbow_ladder.py --variants dqn,plain,full --seeds 0,1,2 \
        --out runs/ladder [--preset quick] [--stride 4] [--episodes 4] [--net 256,256]

Writes ``<out>/<variant>-s<seed>/`` (the run's metrics) and ``<out>/<variant>-s<seed>.json``
(true size and greedy success per sweep, wall time).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from gym_options.domain import find_domain
from sb3_initsets.experiments.accuracy import (
    AccuracyConfig,
    AlwaysInitiate,
    run_accuracy,
    scored_pairs,
)
from sb3_initsets.experiments.rollouts import BatchRollouts

_PLAIN = dict(
    n_steps=1,
    prioritized_replay=False,
    distributional=False,
    noisy=False,
    double_q=False,
    dueling=False,
    max_grad_norm=10.0,  # SB3 DQN's default
)
_FULL: dict[str, Any] = {}  # GoalPolicy's RAINBOW_DEFAULTS (Table 3)

#: variant -> (agent, GoalPolicy overrides)
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "dqn": ("dqn", {}),
    "plain": ("rainbow", _PLAIN),
    "plain+c51": ("rainbow", {**_PLAIN, "distributional": True}),
    "plain+noisy": ("rainbow", {**_PLAIN, "noisy": True}),
    "plain+per": ("rainbow", {**_PLAIN, "prioritized_replay": True}),
    "plain+nstep": ("rainbow", {**_PLAIN, "n_steps": 3}),
    "plain+double+dueling": ("rainbow", {**_PLAIN, "double_q": True, "dueling": True}),
    "full": ("rainbow", _FULL),
    "full-noisy": ("rainbow", {"noisy": False}),
    "full+eps": ("rainbow", {}),  # noisy nets plus DQN's epsilon schedule (noisy_epsilon)
    "full-sigma2": ("rainbow", {"noisy_std": 2.0}),
    "full-c51": ("rainbow", {"distributional": False}),
    "full-per": ("rainbow", {"prioritized_replay": False}),
    "full-nstep": ("rainbow", {"n_steps": 1}),
}


class GreedyProbe(AlwaysInitiate):
    """``always`` initiation that, at each sweep's end, rolls out the greedy policy on every pair.

    ``update`` is called once per sweep after the sweep's policy updates, with the policy's
    ``act_on`` (a bound method of the GoalPolicy), which is how the probe reaches the network.
    """

    def __init__(self, cfg: AccuracyConfig) -> None:
        super().__init__(cfg.seed)
        domain = find_domain(gym.make(cfg.env_id, **cfg.env_kwargs))
        valid = scored_pairs(domain)
        valid[np.arange(len(valid)) % cfg.start_state_stride != 0] = False
        self.pairs = [(s, o) for s, o in zip(*np.nonzero(valid))]
        self.rollouts = BatchRollouts(
            lambda: find_domain(gym.make(cfg.env_id, **cfg.env_kwargs)), min(256, len(self.pairs))
        )
        self.greedy_success: list[float] = []
        self.noise_stats: list[dict[str, float]] = []

    def update(self, policy=None, *, n_updates=None) -> dict[str, float]:
        gp = policy.__self__
        trajs = self.rollouts.run(self.pairs, gp.greedy)
        self.greedy_success.append(float(np.mean([t.success for t in trajs])))
        out = {"greedy_success": self.greedy_success[-1]}
        if gp.noisy:
            out.update(noise_vs_gap(gp))
        self.noise_stats.append({k: v for k, v in out.items() if k != "greedy_success"})
        return out


@th.no_grad()
def noise_vs_gap(gp, n_states: int = 1024, draws: int = 16) -> dict[str, float]:
    """On states of the policy's replay: the mean network's action gap (best minus second-best
    Q), the spread the noise adds to Q, and how often a noisy action is the greedy one."""
    buf = gp.model.replay_buffer
    idx = np.random.default_rng(0).integers(0, buf.size(), n_states)
    obs = buf._get_samples(idx).observations
    q_net = gp.model.q_net
    mean_q = q_net.q_values(obs, use_noise=False)
    top2 = mean_q.topk(2, dim=1).values
    greedy = mean_q.argmax(1)
    noisy = th.stack([q_net.q_values(obs, per_sample_noise=True) for _ in range(draws)])
    agree = (noisy.argmax(-1) == greedy).float().mean()
    return {
        "action_gap": float((top2[:, 0] - top2[:, 1]).mean()),
        "noise_q_sd": float(noisy.std(0).mean()),
        "noisy_is_greedy": float(agree),
        "mean_q": float(mean_q.max(1).values.mean()),
    }


def run_one(variant: str, seed: int, out: Path, args: argparse.Namespace) -> dict[str, Any]:
    agent, kw = VARIANTS[variant]
    overrides: dict[str, Any] = dict(
        method="always",
        agent=agent,
        seed=seed,
        episodes=args.episodes,
        start_state_stride=args.stride,
        checkpoint_every=0,
        policy_kwargs={"net_arch": args.net, **kw},
    )
    if variant == "full+eps":
        overrides["noisy_epsilon"] = True
    cfg = AccuracyConfig.from_preset(args.preset, **overrides)
    probe = GreedyProbe(cfg)
    t = time.perf_counter()
    res = run_accuracy(cfg, out / f"{variant}-s{seed}", resume=False, progress=False, learner=probe)
    row = {
        "variant": variant,
        "seed": seed,
        "true_size": [round(float(v), 4) for v in res.overall_true_size],
        "greedy_success": [round(v, 4) for v in probe.greedy_success],
        "policy_updates": [h.get("policy_updates", 0.0) for h in res.train],
        "noise": probe.noise_stats,
        "wall_s": round(time.perf_counter() - t, 1),
    }
    (out / f"{variant}-s{seed}.json").write_text(json.dumps(row))
    return row


def summarize(out: Path, sweeps: int | None = None) -> str:
    """A Markdown table of every ``<variant>-s<seed>.json`` in ``out``: per-sweep means over
    seeds of the behaviour success (true size) and the greedy success, plus per-seed values at
    the last sweep shown (``sweeps``: the first that many; default: as many as every seed has)."""
    rows: dict[str, list[dict[str, Any]]] = {}
    for f in sorted(out.glob("*-s*/metrics.json")):  # written after every sweep
        m = json.loads(f.read_text())
        variant, seed = f.parent.name.rsplit("-s", 1)
        r = {
            "seed": int(seed),
            "true_size": m["overall_true_size"],
            "greedy_success": [t["greedy_success"] for t in m["train"]],
        }
        rows.setdefault(variant, []).append(r)
    lines = [
        "| option policy | seeds | true size per sweep (mean) | greedy success per sweep (mean) "
        "| final true size per seed | final greedy per seed |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    fmt = lambda xs: ", ".join(f"{v:.3f}" for v in xs)  # noqa: E731
    for v in VARIANTS:
        rs = rows.get(v)
        if not rs:
            continue
        n = min(len(r["true_size"]) for r in rs) if sweeps is None else sweeps
        rs = [r for r in rs if len(r["true_size"]) >= n]
        if not rs:
            continue
        ts = np.mean([r["true_size"][:n] for r in rs], axis=0)
        gs = np.mean([r["greedy_success"][:n] for r in rs], axis=0)
        lines.append(
            f"| {v} | {','.join(str(r['seed']) for r in rs)} | {fmt(ts)} | {fmt(gs)} "
            f"| {fmt([r['true_size'][n - 1] for r in rs])} "
            f"| {fmt([r['greedy_success'][n - 1] for r in rs])} |"
        )
    return "\n".join(lines)


def plot(out: Path, path: Path, variants: list[str]) -> None:
    """True size and greedy success per sweep, mean over seeds with the seeds' range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for v in variants:
        runs = [json.loads(f.read_text()) for f in sorted(out.glob(f"{v}-s*.json"))]
        if not runs:
            continue
        for ax, key in zip(axes, ("true_size", "greedy_success")):
            n = min(len(r[key]) for r in runs)
            a = np.array([r[key][:n] for r in runs])
            x = np.arange(n)
            (line,) = ax.plot(x, a.mean(0), label=f"{v} ({len(runs)} seeds)")
            ax.fill_between(x, a.min(0), a.max(0), color=line.get_color(), alpha=0.15)
    axes[0].set(title="behaviour policy (true size)", xlabel="sweep", ylabel="success over pairs")
    axes[1].set(title="greedy policy", xlabel="sweep")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variants", default="dqn,plain,full")
    p.add_argument("--seeds", default="0")
    p.add_argument("--out", type=Path, default=Path("runs/ladder"))
    p.add_argument("--preset", default="quick")
    p.add_argument("--stride", type=int, default=4)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--net", default="256,256")
    p.add_argument("--summarize", action="store_true", help="print the table of --out and exit")
    p.add_argument("--sweeps", type=int, default=None, help="with --summarize: sweeps shown")
    p.add_argument(
        "--plot", type=Path, default=None, help="with --summarize: also a PNG of --variants"
    )
    args = p.parse_args()
    if args.summarize:
        print(summarize(args.out, args.sweeps))
        if args.plot:
            plot(args.out, args.plot, args.variants.split(","))
        return
    args.net = [int(v) for v in args.net.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in [int(s) for s in args.seeds.split(",")]:
        for v in args.variants.split(","):
            if v not in VARIANTS:
                raise SystemExit(f"unknown variant {v!r}; choose from {list(VARIANTS)}")
            row = run_one(v, seed, args.out, args)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
