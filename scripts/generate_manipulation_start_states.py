"""Generate the start states S0 of the InitSet manipulation domains (paper Appendix B.2).

For each task: 50 collision-free grasp poses on the handle x 5 distinct inverse-kinematics
solutions = 250 arm configurations with the gripper closed on the handle, written to
``gym_options/data/manipulation_<task>.npz`` (see gym_options/domains/manipulation/grasps.py
for the method and the rejection criteria).

    .venv/bin/python scripts/generate_manipulation_start_states.py --task all --seed 0
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gym_options.domains.manipulation.base import TASKS, make_task
from gym_options.domains.manipulation.grasps import generate_start_states

DATA = Path(__file__).resolve().parents[1] / "gym_options" / "data"


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", choices=[*TASKS, "all"], default="all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-grasps", type=int, default=50)
    p.add_argument("--n-ik", type=int, default=5)
    p.add_argument("--out-dir", type=Path, default=DATA)
    args = p.parse_args()
    names = list(TASKS) if args.task == "all" else [args.task]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    print(
        f"{'task':<6} {'states':>6} {'grasps':>6} {'tried':>6} {'dup/bad':>7} {'<5 IK':>6} {'s':>6}"
    )
    for name in names:
        spec = TASKS[name]
        env = make_task(name)
        env.reset()
        t0 = time.perf_counter()
        out = generate_start_states(
            env,
            approach=np.array(spec.approach),
            phi_max=spec.phi_max,
            bar_margin=spec.bar_margin,
            seed=args.seed,  # the same seed for every task: runs of one task reproduce
            n_grasps=args.n_grasps,
            n_ik=args.n_ik,
        )
        dt = time.perf_counter() - t0
        env.close()
        path = args.out_dir / f"manipulation_{name}.npz"
        np.savez_compressed(path, seed=np.int64(args.seed), task=np.str_(name), **out)
        tried, dups, short = out["stats"]
        print(
            f"{name:<6} {len(out['arm_qpos']):>6} {len(out['grasp_pos']):>6} {tried:>6} "
            f"{dups:>7} {short:>6} {dt:>6.1f}  -> {path}"
        )


if __name__ == "__main__":
    main()
