"""The ``initsets`` command line.

initsets accuracy --env InitSet-FourRooms-Symbolic-v0 --method weighted --episodes 30 --seed 0 --out runs/w0
initsets compare runs/* --out runs/compare
initsets sweep accuracy --methods binary weighted --seeds 0 1 2 --out runs/sweep   # on Ray Tune
initsets main            # the README's main job: binary vs weighted vs gvf on FourRooms
initsets demo            # ground truth: BFS and random controllers from every start state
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

    res = run_accuracy(
        _config(args, args.method, args.seed),
        args.out,
        resume=not args.no_resume,
        tensorboard=args.tensorboard,
    )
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
    print(compare_runs(dirs, args.out, reps=args.reps, seed=args.bootstrap_seed))
    print(f"tables (CSV) and plots in {args.out}")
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
            tb = None if args.tensorboard is None else Path(args.tensorboard) / d.name
            run_accuracy(_config(args, method, seed), d, resume=not args.no_resume, tensorboard=tb)
            dirs.append(d)
    print(f"\n{args.env}: final episode ({args.episodes} episodes), {len(args.seeds)} seed(s)")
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


_TB_HELP = "write TensorBoard scalars per episode into this directory (the sweep extra)"


# --- initsets sweep -----------------------------------------------------------------------
def _accuracy_sweep_args(p: argparse.ArgumentParser) -> None:
    _add_run_args(p, episodes=30)
    p.add_argument("--env", nargs="+", default=[DEFAULT_ENV], help="one or more envs (tasks)")


def _accuracy_sweep_config(args: argparse.Namespace, method: str, seed: int, env: str | None):
    from dataclasses import asdict

    return asdict(_config(argparse.Namespace(**{**vars(args), "env": env}), method, seed))


# experiment name -> (add its run flags to a parser, (args, method, seed, env) -> config dict).
# An experiment registered in sb3_initsets.experiments.registry without an entry here takes its
# settings from --set KEY=JSON only.
SWEEP_FLAGS = {"accuracy": (_accuracy_sweep_args, _accuracy_sweep_config)}


def _sweep(args: argparse.Namespace) -> int:
    import json

    from sb3_initsets.experiments import sweep as sw
    from sb3_initsets.experiments.compare import compare_runs
    from sb3_initsets.experiments.registry import get_experiment

    runner = get_experiment(args.experiment)
    if getattr(args, "no_resume", False):
        raise SystemExit("initsets sweep: a sweep always resumes; use another --out to start over")
    sets = {}
    for kv in args.set or []:
        key, sep, val = kv.partition("=")
        if not sep:
            raise SystemExit(f"initsets sweep: --set {kv!r} is not KEY=VALUE (e.g. episodes=5)")
        try:
            sets[key] = json.loads(val)
        except json.JSONDecodeError:
            sets[key] = val  # a bare string
    build = SWEEP_FLAGS.get(args.experiment, (None, None))[1]

    def base_for(method: str, seed: int, env: str | None) -> dict:
        d = build(args, method, seed, env) if build else {}
        for key, val in sets.items():
            sw._set_dotted(d, key, val)
        return d

    envs = getattr(args, "env", None)
    try:
        trials = sw.plan_trials(
            runner,
            None,
            args.out,
            methods=args.methods,
            seeds=args.seeds,
            bonuses=args.bonus,
            envs=envs if isinstance(envs, list) else None,
            base_for=base_for,
        )
        if args.dry_run:
            sw.check_settings(args.out, runner.name, trials)
            print(f"{len(trials)} trial(s) of {runner.name}; dry run, nothing started:")
            print(sw.format_plan(trials))
            return 0
        rep = sw.run_sweep(
            runner.name,
            trials,
            args.out,
            address=args.address,
            cpus=args.cpus,
            tensorboard=args.tensorboard,
        )
    except sw.SweepError as e:
        raise SystemExit(f"initsets sweep: {e}") from None
    print(
        f"\n{len(rep.trials)} trial(s): {len(rep.skipped)} already complete, "
        f"{len(rep.finished)} finished now, {len(rep.failed)} failed ({rep.seconds:.0f} s)"
    )
    for name, err in rep.failed.items():
        print(f"FAILED {name}: {err}")
    done = [t.out_dir for t in trials if sw.trial_done(t)]
    if done:
        try:
            print(compare_runs(done, Path(args.out) / "compare", metrics=runner.metrics))
        except ValueError as e:  # e.g. a failed trial left a method without runs on an env
            print(f"no comparison: {e}")
        print(f"per-trial results in {args.out}/<trial>/, comparison in {args.out}/compare/")
    return 1 if rep.failed else 0


def _add_sweep_parser(sub) -> None:
    from sb3_initsets.experiments.registry import EXPERIMENTS

    sweep = sub.add_parser("sweep", help="a grid of runs of one experiment on Ray Tune")
    exps = sweep.add_subparsers(dest="experiment", required=True)
    for name, runner in EXPERIMENTS.items():
        p = exps.add_parser(name, conflict_handler="resolve", help=f"sweep {name} runs")
        add_flags = SWEEP_FLAGS.get(name, (None, None))[0]
        if add_flags is not None:
            add_flags(p)
        p.add_argument("--methods", nargs="+", required=True, help="grid axis: methods")
        p.add_argument("--seeds", nargs="+", type=int, default=[0], help="grid axis: seeds")
        if runner.bonus_key is not None:
            p.add_argument(
                "--bonus",
                nargs="+",
                type=float,
                default=None,
                help="grid axis for the optimistic- methods: count-bonus scales c",
            )
        p.add_argument("--set", action="append", metavar="KEY=JSON", help="any config field")
        p.add_argument("--out", required=True, help="sweep directory: one subdir per trial")
        p.add_argument(
            "--address", default=None, help="existing Ray cluster: auto | host:port | ray://..."
        )
        p.add_argument("--cpus", type=int, default=None, help="local Ray CPUs (default: all)")
        p.add_argument("--tensorboard", default=None, help=_TB_HELP + ", one subdir per trial")
        p.add_argument("--dry-run", action="store_true", help="list the trials, start nothing")
        p.set_defaults(func=_sweep)
        if runner.bonus_key is None:
            p.set_defaults(bonus=None)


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
    acc.add_argument("--tensorboard", default=None, help=_TB_HELP)
    acc.set_defaults(func=_accuracy)

    cmp_ = sub.add_parser(
        "compare", help="aggregate runs per method with rliable: IQM, mean, 95%% bootstrap CIs"
    )
    cmp_.add_argument("runs", nargs="+", help="run directories written by `initsets accuracy`")
    cmp_.add_argument("--out", default="runs/compare")
    cmp_.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    cmp_.add_argument("--bootstrap-seed", type=int, default=0)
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
    main.add_argument("--tensorboard", default=None, help=_TB_HELP)
    main.set_defaults(func=_main)

    _add_sweep_parser(sub)

    demo = sub.add_parser(
        "demo", help="FourRooms ground truth: BFS and random controllers from every start state"
    )
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
