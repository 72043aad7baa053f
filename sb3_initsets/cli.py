"""The ``initsets`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _demo(args: argparse.Namespace) -> int:
    from sb3_initsets.experiments.controllers import four_rooms_controller_success

    res = four_rooms_controller_success(seed=args.seed)
    n0 = res.success["bfs"].shape[0]
    print(f"InitSet-FourRooms: fraction of the {n0} start states from which each option succeeds within H=50")
    print(res.table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="initsets", description="Learn initiation sets of options.")
    sub = p.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="FourRooms ground truth: BFS and random controllers from every start state")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
