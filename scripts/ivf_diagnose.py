"""Why does (or doesn't) IVFCallback's value track Monte Carlo success? One run, several probes.

Trains one option policy (TD3 + HER on the point mass, or DQN + HER on FourRooms) with several
IVFCallback settings attached side by side (they see the same transitions and bootstrap with
the same greedy policy, so differences are the settings' alone), then separates the causes:

- the policy's own drift: Monte Carlo success from every (option, start state) at half the
  budget and at the end, and the fraction of pairs whose outcome changed in between;
- the fit: per setting, the MAE against the final success, the MAE on the successful and on the
  failed pairs separately (a constant 0 scores well when success is rare; these two do not),
  and the AUC of V as a predictor of success;
- the update budget: the default's MAE again after extra TD updates on its own replay with the
  final, frozen policy (if that closes the gap, the IVF lags the policy; if not, the target is
  biased).

    python scripts/ivf_diagnose.py --env point --steps 3000 --seed 0
    python scripts/ivf_diagnose.py --env four_rooms --steps 20000 --seed 0
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from sb3_initsets.callbacks import FORMER_CALLBACK_IVF_DEFAULTS, IVFCallback
from sb3_initsets.evaluation import (
    start_state_success,
    start_state_values,
    success_auc,
    value_error,
)

ALL_SETTINGS = {
    "default": {},
    "no time input": {"time_aware": False},
    "bce": {"ivf_kwargs": {"loss": "bce"}},
    "former default (batch 32, lr 1e-3, MSE)": {
        "ivf_kwargs": FORMER_CALLBACK_IVF_DEFAULTS,
        "train_freq": 32,
    },
    "batch 128, lr 3e-3": {"ivf_kwargs": {"batch_size": 128, "learning_rate": 3e-3}},
    "batch 128, lr 3e-3, bce": {
        "ivf_kwargs": {"batch_size": 128, "learning_rate": 3e-3, "loss": "bce"}
    },
    "batch 128, lr 3e-3, bce, 4x updates": {
        "ivf_kwargs": {"batch_size": 128, "learning_rate": 3e-3, "loss": "bce"},
        "train_freq": 8,
    },
    "batch 128, lr 3e-3, 4x updates": {
        "ivf_kwargs": {"batch_size": 128, "learning_rate": 3e-3},
        "train_freq": 8,
    },
    "4x updates": {"train_freq": 8},
    "bce, 4x updates": {"ivf_kwargs": {"loss": "bce"}, "train_freq": 8},
    "no time input, bce, 4x updates": {
        "ivf_kwargs": {"loss": "bce"},
        "train_freq": 8,
        "time_aware": False,
    },
}


def _model(env_name: str, horizon: int | None, seed: int):
    from stable_baselines3 import DQN, TD3, HerReplayBuffer

    if env_name == "point":
        from sb3_initsets.learners.toy_envs import make_point_mass

        env = make_point_mass(horizon=horizon or 12)
        model = TD3(
            "MultiInputPolicy",
            env,
            replay_buffer_class=HerReplayBuffer,
            learning_starts=200,
            batch_size=128,
            policy_kwargs={"net_arch": [64, 64]},
            seed=seed,
        )
    else:
        import gymnasium as gym

        import gym_options  # noqa: F401 - registers InitSet-*

        env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=horizon or 25)
        model = DQN(
            "MultiInputPolicy",
            env,
            replay_buffer_class=HerReplayBuffer,
            learning_rate=1e-3,
            learning_starts=500,
            target_update_interval=500,
            exploration_fraction=0.3,
            exploration_final_eps=0.05,
            seed=seed,
        )
    return env, model


class _Midway(BaseCallback):
    """Monte Carlo success of the greedy policy once, at ``at`` steps."""

    def __init__(self, env, at: int) -> None:
        super().__init__()
        self.env, self.at, self.success = env, at, None

    def _on_step(self) -> bool:
        if self.success is None and self.num_timesteps >= self.at:
            self.success = start_state_success(self.model, self.env)
        return True


def _scores(v: np.ndarray, y: np.ndarray) -> dict:
    err = np.abs(v - y)
    return {
        "mae": round(value_error(v, y), 3),
        "mae_success": round(float(err[y > 0.5].mean()), 3) if (y > 0.5).any() else None,
        "mae_failure": round(float(err[y <= 0.5].mean()), 3) if (y <= 0.5).any() else None,
        "auc": None if (a := success_auc(v, y)) is None else round(a, 3),
        "mean_v": round(float(v.mean()), 3),
    }


def on_base(kw: dict, base: str) -> dict:
    """IVFCallback kwargs over the former defaults (and schedule) when ``base`` says so."""
    if base != "former":
        return kw
    ivf_kwargs = {**FORMER_CALLBACK_IVF_DEFAULTS, **kw.get("ivf_kwargs", {})}
    return {"train_freq": 32, **kw, "ivf_kwargs": ivf_kwargs}  # the former schedule too


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", choices=["point", "four_rooms"], default="point")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--horizon", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--extra-updates", type=int, default=2000)
    p.add_argument("--json", default=None, help="also write the results here")
    p.add_argument("--settings", nargs="+", default=list(ALL_SETTINGS), choices=list(ALL_SETTINGS))
    p.add_argument(
        "--base",
        choices=["current", "former"],
        default="current",
        help="IVF settings under each setting's ivf_kwargs: the callback's defaults, or the "
        "former ones (FORMER_CALLBACK_IVF_DEFAULTS: batch 32, lr 1e-3, MSE)",
    )
    a = p.parse_args()
    SETTINGS = {k: ALL_SETTINGS[k] for k in a.settings}
    torch.set_num_threads(1)
    env, model = _model(a.env, a.horizon, a.seed)
    cbs = {name: IVFCallback(**on_base(kw, a.base)) for name, kw in SETTINGS.items()}
    mid = _Midway(env, a.steps // 2)
    t0 = time.perf_counter()
    model.learn(a.steps, callback=[*cbs.values(), mid])
    y = start_state_success(model, env)
    out: dict = {"env": a.env, "steps": a.steps, "seed": a.seed, "learn_s": 0.0}
    out["learn_s"] = round(time.perf_counter() - t0)
    out["success"] = round(float(y.mean()), 3)
    out["success_per_option"] = y.mean(1).round(3).tolist()
    if mid.success is not None:
        out["success_midway"] = round(float(mid.success.mean()), 3)
        out["changed_since_midway"] = round(float((mid.success != y).mean()), 3)
    out["settings"] = {}
    for name, cb in cbs.items():
        v = start_state_values(cb.ivf, env)
        out["settings"][name] = {**_scores(v, y), "updates": cb.ivf.n_updates}
    first = next(iter(cbs))
    ivf = cbs[first].ivf
    ivf.update(a.extra_updates, policy=cbs[first].greedy_policy)
    out[f"{first} + extra updates, frozen policy"] = {
        **_scores(start_state_values(ivf, env), y),
        "updates": ivf.n_updates,
    }
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
