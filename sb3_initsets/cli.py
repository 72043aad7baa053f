"""The ``initsets`` command line.

initsets accuracy --env InitSet-FourRooms-Symbolic-v0 --method weighted --episodes 30 --seed 0 --out runs/w0
initsets compare runs/* --out runs/compare
initsets main            # the README's main job: binary vs weighted vs gvf on FourRooms
initsets demo            # ground truth: BFS and random controllers from every start state
initsets --version

Every command runs torch single-threaded unless ``--threads N`` says otherwise (small networks
run several times faster on one thread than on torch's default pool; see README "Threads").
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

DEFAULT_ENV = "InitSet-FourRooms-Symbolic-v0"

# Image domains: replays sized for a 24 GB machine, a checkpoint every 5 episodes (checkpoints
# hold the replays). Montezuma's (4, 84, 84) frames are 28 kB each.
_POLICY = {"learning_rate": 5e-4, "batch_size": 128, "tau": 0.01, "target_update_interval": 1}
IMAGE_PRESETS: dict[str, dict] = {
    "InitSet-FourRooms-v0": {
        "policy_kwargs": {**_POLICY, "buffer_size": 100_000},
        "checkpoint_every": 5,
    },
    "InitSet-MontezumaRevenge-v0": {
        "policy_kwargs": {**_POLICY, "buffer_size": 30_000},
        "learner_kwargs": {
            "ivf_kwargs": {"buffer_size": 30_000},
            "classifier_kwargs": {"max_examples": 5_000},
        },
        "checkpoint_every": 5,
        "n_envs": 64,
    },
}


def _demo(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.controllers import four_rooms_controller_success

    res = four_rooms_controller_success(seed=args.seed)
    n0 = res.success["bfs"].shape[0]
    print(
        f"InitSet-FourRooms: fraction of the {n0} start states from which each option succeeds within H=50"
    )
    print(res.table())
    return 0


def _config(args: argparse.Namespace, method: str, seed: int):
    from sb3_initsets.experiments.accuracy import AccuracyConfig

    kw: dict = dict(IMAGE_PRESETS.get(args.env, {}))
    if args.policy_updates is not None:
        kw["policy_updates"] = args.policy_updates
    if args.horizon is not None:
        kw["env_kwargs"] = {"horizon": args.horizon}
    if args.n_envs is not None:
        kw["n_envs"] = args.n_envs
    return AccuracyConfig(
        env_id=args.env,
        method=method,
        episodes=args.episodes,
        seed=seed,
        agent=args.agent,
        **kw,
    )


def _accuracy(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.accuracy import run_accuracy

    res = run_accuracy(_config(args, args.method, args.seed), args.out, resume=not args.no_resume)
    print(f"\n{args.env}, method {args.method}, seed {args.seed}, episode {len(res.X) - 1}:")
    print(res.table())
    print(f"results in {args.out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.plots import compare_runs

    dirs = [d for d in args.runs if (Path(d) / "metrics.json").exists()]
    if not dirs:
        raise SystemExit(
            f"initsets compare: no run directories with metrics.json among {args.runs}"
        )
    print(compare_runs(dirs, args.out))
    print(f"plots in {args.out}")
    return 0


def _main(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.accuracy import run_accuracy
    from sb3_initsets.experiments.plots import compare_runs

    if args.image:
        args.env = "InitSet-FourRooms-v0"
    if args.montezuma:
        args.env = "InitSet-MontezumaRevenge-v0"
    out = Path(args.out)
    dirs = []
    for method in args.methods:
        for seed in args.seeds:
            d = out / f"{method}-seed{seed}"
            run_accuracy(_config(args, method, seed), d, resume=not args.no_resume)
            dirs.append(d)
    print(
        f"\n{args.env}: final episode ({args.episodes} episodes), mean ± 95% CI over {len(args.seeds)} seed(s)"
    )
    print(compare_runs(dirs, out / "compare"))
    print(f"per-run results in {out}/<method>-seed<k>/, comparison plots in {out}/compare/")
    return 0


def _add_run_args(p: argparse.ArgumentParser, *, episodes: int) -> None:
    p.add_argument("--env", default=DEFAULT_ENV, help="registered options env with start states")
    p.add_argument("--episodes", type=int, default=episodes)
    p.add_argument(
        "--agent", choices=["dqn", "rainbow"], default="dqn", help="option policy learner"
    )
    p.add_argument(
        "--n-envs",
        type=int,
        default=None,
        help="rollouts stepped in lockstep (default 256; 0 = all)",
    )
    p.add_argument(
        "--policy-updates", type=int, default=None, help="policy minibatch updates per episode"
    )
    p.add_argument(
        "--horizon", type=int, default=None, help="option horizon H (env's default if unset)"
    )
    p.add_argument(
        "--no-resume", action="store_true", help="start over even if --out holds a checkpoint"
    )


def build_parser() -> argparse.ArgumentParser:
    from sb3_initsets.experiments.accuracy import METHODS

    p = argparse.ArgumentParser(prog="initsets", description="Learn initiation sets of options.")
    sub = p.add_subparsers(dest="command", required=True)

    acc = sub.add_parser(
        "accuracy", help="Algorithm 1: initiation accuracy and true size of one method"
    )
    _add_run_args(acc, episodes=30)
    acc.add_argument("--method", choices=METHODS, default="weighted")
    acc.add_argument("--seed", type=int, default=0)
    acc.add_argument(
        "--out", required=True, help="output directory (resumed if it holds a checkpoint)"
    )
    acc.set_defaults(func=_accuracy)

    cmp_ = sub.add_parser("compare", help="overlay runs: mean and 95%% band over seeds per method")
    cmp_.add_argument("runs", nargs="+", help="run directories written by `initsets accuracy`")
    cmp_.add_argument("--out", default="runs/compare")
    cmp_.set_defaults(func=_compare)

    main = sub.add_parser("main", help="the README's main job: compare methods on FourRooms")
    _add_run_args(main, episodes=20)
    main.add_argument(
        "--methods", nargs="+", choices=METHODS, default=["binary", "weighted", "gvf"]
    )
    main.add_argument("--seeds", nargs="+", type=int, default=[0])
    main.add_argument("--out", default="runs/main")
    main.add_argument(
        "--image", action="store_true", help="84x84 image observations (InitSet-FourRooms-v0)"
    )
    main.add_argument("--montezuma", action="store_true", help="run on InitSet-MontezumaRevenge-v0")
    main.set_defaults(func=_main)

    demo = sub.add_parser(
        "demo", help="FourRooms ground truth: BFS and random controllers from every start state"
    )
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)

    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    threads_help = "torch threads (default 1: small networks run fastest single-threaded)"
    p.add_argument("--threads", type=int, default=1, help=threads_help)
    for sp in sub.choices.values():  # also accepted after the command; SUPPRESS keeps the top one
        sp.add_argument("--threads", type=int, default=argparse.SUPPRESS, help=threads_help)
    return p


def _version() -> str:
    from gym_options import __version__

    return __version__


def _set_threads(n: int) -> None:
    if n < 1:
        raise SystemExit(f"initsets: --threads must be >= 1, got {n}")
    import torch

    torch.set_num_threads(n)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _set_threads(args.threads)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
