"""The ``initsets`` command line.

initsets accuracy --env InitSet-FourRooms-Symbolic-v0 --method weighted --episodes 30 --seed 0 --out runs/w0
initsets compare runs/* --out runs/compare
initsets main            # the README's main job: binary vs weighted vs gvf on FourRooms
initsets demo            # ground truth: BFS and random controllers from every start state
initsets manipulation --task door --method weighted --steps 15000 --seed 0 --out runs/door-w0
initsets convert FILE --trust   # rewrite a pickle file of an earlier release without pickle

Errors print ``initsets: error: ...`` and exit with status 2 (``--debug`` shows the traceback);
Ctrl-C exits with status 130 after the last complete checkpoint, and rerunning the same
command resumes from it.
"""

from __future__ import annotations

import argparse
import sys
import traceback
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
    if args.no_checkpoint:
        kw["checkpoint_every"] = 0
    elif args.checkpoint_every is not None:
        kw["checkpoint_every"] = args.checkpoint_every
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
    _report_checkpoint(res)
    return 0


def _report_checkpoint(res) -> None:
    from sb3_initsets.common.rundir import format_bytes

    if res.checkpoint_bytes is not None:
        print(
            f"checkpoint: {format_bytes(res.checkpoint_bytes)} in {res.out_dir}/checkpoint "
            f"(written in {res.checkpoint_seconds:.1f} s; --checkpoint-every N or "
            "--no-checkpoint to change)"
        )


def _compare(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.plots import compare_runs

    dirs = [d for d in args.runs if (Path(d) / "metrics.json").exists()]
    if not dirs:
        raise _UsageError(
            f"initsets compare: no run directories with metrics.json among {args.runs}"
        )
    print(compare_runs(dirs, args.out))
    print(f"plots in {args.out}")
    return 0


def _main(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.accuracy import run_accuracy
    from sb3_initsets.experiments.plots import compare_runs

    if (args.image or args.montezuma) and args.env != DEFAULT_ENV:
        flag = "--image" if args.image else "--montezuma"
        raise _UsageError(f"{flag} picks the env itself: drop --env {args.env} or {flag}")
    if args.image:
        args.env = "InitSet-FourRooms-v0"
    if args.montezuma:
        args.env = "InitSet-MontezumaRevenge-v0"
    from sb3_initsets.experiments.accuracy import check_env_id

    check_env_id(args.env)
    for method in args.methods:  # every run's settings are checked before the first starts
        for seed in args.seeds:
            _config(args, method, seed)
    out = Path(args.out)
    dirs = []
    for method in args.methods:
        for seed in args.seeds:
            d = out / f"{method}-seed{seed}"
            res = run_accuracy(_config(args, method, seed), d, resume=not args.no_resume)
            _report_checkpoint(res)
            dirs.append(d)
    print(
        f"\n{args.env}: final episode ({args.episodes} episodes), mean ± 95% CI over {len(args.seeds)} seed(s)"
    )
    print(compare_runs(dirs, out / "compare"))
    print(f"per-run results in {out}/<method>-seed<k>/, comparison plots in {out}/compare/")
    return 0


def _manipulation(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.manipulation import ManipulationConfig, run_manipulation

    overrides = {"task": args.task, "method": args.method, "steps": args.steps, "seed": args.seed}
    if args.bonus is not None:
        overrides["bonus"] = args.bonus
    if args.eval_every is not None:
        overrides["eval_every"] = args.eval_every
    cfg = ManipulationConfig.from_preset(args.preset, **overrides)
    out = run_manipulation(cfg, args.out, resume=not args.no_resume, progress=not args.quiet)
    print(f"results in {out}: episodes.csv, evaluations.csv, success.png, accuracy.png, size.png")
    return 0


def _convert(args: argparse.Namespace) -> int:
    from sb3_initsets.common.convert import convert

    for path in args.files:
        print(convert(path, trust=args.trust, out=args.out if len(args.files) == 1 else None))
    return 0


class _UsageError(ValueError):
    """Conflicting or out-of-range flags."""


def _int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v

    parse.__name__ = f"integer >= {lo}"
    return parse


def _add_run_args(p: argparse.ArgumentParser, *, episodes: int) -> None:
    p.add_argument("--env", default=DEFAULT_ENV, help="registered options env with start states")
    p.add_argument("--episodes", type=_int_at_least(1), default=episodes, help="episodes to run")
    p.add_argument(
        "--agent", choices=["dqn", "rainbow"], default="dqn", help="option policy learner"
    )
    p.add_argument(
        "--n-envs",
        type=_int_at_least(0),
        default=None,
        help="rollouts stepped in lockstep (None: the env's preset or 256; 0 = all); shrunk "
        "with a warning when that many envs would not fit in memory",
    )
    p.add_argument(
        "--policy-updates",
        type=_int_at_least(0),
        default=None,
        help="policy minibatch updates per episode (None: 1000)",
    )
    p.add_argument(
        "--horizon",
        type=_int_at_least(1),
        default=None,
        help="option horizon H (None: the env's default)",
    )
    ck = p.add_mutually_exclusive_group()
    ck.add_argument(
        "--checkpoint-every",
        type=_int_at_least(1),
        default=None,
        metavar="N",
        help="write a resumable checkpoint every N episodes and after the last (None: the "
        "env's preset, else 1)",
    )
    ck.add_argument(
        "--no-checkpoint", action="store_true", help="write no checkpoint (the run cannot resume)"
    )
    p.add_argument(
        "--no-resume", action="store_true", help="start over even if --out holds a checkpoint"
    )


def build_parser() -> argparse.ArgumentParser:
    from sb3_initsets.experiments.accuracy import METHODS

    fmt = argparse.ArgumentDefaultsHelpFormatter
    p = argparse.ArgumentParser(
        prog="initsets", description="Learn initiation sets of options.", formatter_class=fmt
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = p.add_subparsers(dest="command", required=True)

    acc = sub.add_parser(
        "accuracy",
        help="Algorithm 1: initiation accuracy and true size of one method",
        formatter_class=fmt,
    )
    _add_run_args(acc, episodes=30)
    acc.add_argument("--method", choices=METHODS, default="weighted", help="initiation-set learner")
    acc.add_argument("--seed", type=_int_at_least(0), default=0, help="seeds everything")
    acc.add_argument(
        "--out", required=True, help="output directory (resumed if it holds a checkpoint)"
    )
    acc.set_defaults(func=_accuracy)

    cmp_ = sub.add_parser(
        "compare",
        help="overlay runs: mean and 95%% band over seeds per method",
        formatter_class=fmt,
    )
    cmp_.add_argument("runs", nargs="+", help="run directories written by `initsets accuracy`")
    cmp_.add_argument("--out", default="runs/compare", help="folder for the plots and CSV")
    cmp_.set_defaults(func=_compare)

    main = sub.add_parser(
        "main", help="the README's main job: compare methods on FourRooms", formatter_class=fmt
    )
    _add_run_args(main, episodes=20)
    main.add_argument(
        "--methods",
        nargs="+",
        choices=METHODS,
        default=["binary", "weighted", "gvf"],
        help="one run per method",
    )
    main.add_argument(
        "--seeds", nargs="+", type=_int_at_least(0), default=[0], help="one run per seed"
    )
    main.add_argument("--out", default="runs/main", help="one run folder per method and seed")
    which = main.add_mutually_exclusive_group()
    which.add_argument(
        "--image", action="store_true", help="84x84 image observations (InitSet-FourRooms-v0)"
    )
    which.add_argument(
        "--montezuma", action="store_true", help="run on InitSet-MontezumaRevenge-v0"
    )
    main.set_defaults(func=_main)

    from sb3_initsets.experiments.manipulation import PRESETS, TASKS
    from sb3_initsets.learners.start_initiation import START_METHODS

    man = sub.add_parser(
        "manipulation",
        help="robot experiment: TD3 on start states chosen by a learned initiation set",
    )
    man.add_argument("--task", choices=TASKS, required=True)
    man.add_argument("--method", choices=START_METHODS, required=True)
    man.add_argument(
        "--bonus",
        type=float,
        default=None,
        help="count-bonus scale c (default: 0.5 for weighted and gvf, 0 for binary and random)",
    )
    man.add_argument("--steps", type=int, default=15_000, help="environment steps")
    man.add_argument("--seed", type=int, default=0)
    man.add_argument("--preset", choices=list(PRESETS), default="paper")
    man.add_argument("--eval-every", type=int, default=None, help="episodes between evaluations")
    man.add_argument("--out", required=True, help="run directory (resumed if it has a checkpoint)")
    man.add_argument("--no-resume", action="store_true", help="start over even if --out has one")
    man.add_argument("--quiet", action="store_true", help="no progress bar")
    man.set_defaults(func=_manipulation)

    demo = sub.add_parser(
        "demo",
        help="FourRooms ground truth: BFS and random controllers from every start state",
        formatter_class=fmt,
    )
    demo.add_argument("--seed", type=_int_at_least(0), default=0, help="random controller seed")
    demo.set_defaults(func=_demo)

    conv = sub.add_parser(
        "convert",
        help="rewrite a file of an earlier release (a pickle) in the pickle-free format",
        formatter_class=fmt,
    )
    conv.add_argument("files", nargs="+", help="saved IVF / classifier / learner / callback files")
    conv.add_argument(
        "--trust",
        action="store_true",
        help="required: unpickling runs any code the file holds; only convert files you trust",
    )
    conv.add_argument(
        "--out",
        default=None,
        help="output file (None: FILE itself, the original kept as FILE.pickle-backup)",
    )
    conv.set_defaults(func=_convert)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; errors print ``initsets: error: ...`` and return 2 (130 on Ctrl-C)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if args.debug:
            traceback.print_exc()
        hint = ""
        if args.command in ("accuracy", "main") and not getattr(args, "no_checkpoint", False):
            hint = (
                " Files are whole (each is replaced atomically); rerun the same command to "
                "resume from the last checkpoint."
            )
        print(f"initsets: interrupted.{hint}", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001  (a CLI reports, --debug shows the traceback)
        if args.debug:
            traceback.print_exc()
        print(f"initsets: error: {_message(e)}", file=sys.stderr)
        if not args.debug and not _expected(e):
            print(
                "initsets: (an unexpected error: rerun with --debug for the traceback)",
                file=sys.stderr,
            )
        return 2


def _expected(e: BaseException) -> bool:
    from gymnasium.error import Error as GymError

    return isinstance(e, (ValueError, TypeError, MemoryError, OSError, GymError))


def _message(e: BaseException) -> str:
    msg = str(e) or type(e).__name__
    return msg.strip().strip('"') if isinstance(e, KeyError) else msg


if __name__ == "__main__":
    sys.exit(main())
