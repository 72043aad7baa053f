"""IVF-weighted against binary initiation classifiers, trained side by side on one DQN run.

One goal-conditioned DQN (with HER) trains on the FourRooms option-execution view; three
callbacks watch the same rollouts: ``IVFCallback()``, an Equation-1 weighted
``InitiationClassifierCallback(weighted=True, ivf=...)`` and a plain binary one. The truth is
the greedy policy's Monte Carlo success from every start state, per option; the example prints
each classifier's accuracy (prediction > 0.5 against that success) and the size of the set it
predicts.

    python examples/weighted_vs_binary_four_rooms.py      # 20,000 steps
    python examples/weighted_vs_binary_four_rooms.py --steps 600

Expected output (seed 0; 164 s on 2 shared CPU cores, other jobs running):

    true initiation set size (fraction of S0): 0.040
    classifier    accuracy  predicted size
    weighted         0.785           0.221
    binary           0.781           0.223
    20000 steps, 820 rollouts, 164 s

This run does not show weighted beating binary. The policy (SB3's default of one DQN gradient
step per 4 env steps; ``ivf_callback_four_rooms.py`` uses one per step) succeeds from 4% of
the (option, start state) pairs, both classifiers predict a set about five times that size,
and both score below the constant classifier that admits nothing (accuracy 0.960 here); their
0.004 difference in accuracy is no evidence either way.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN, HerReplayBuffer

import gym_options  # noqa: F401  (registers InitSet-*)
from sb3_initsets import InitiationClassifierCallback, IVFCallback
from sb3_initsets.evaluation import start_state_success

from _common import print_timed, run_from_command_line, start


@dataclass
class Config:
    steps: int = 20_000
    """Environment steps of DQN training (one episode = one option rollout)."""
    horizon: int = 25
    """Option horizon H."""
    seed: int = 0
    """Seed of the model and the env."""
    learning_starts: int = 500
    """Steps before DQN starts updating."""
    threads: int = 1
    """torch threads (small networks run fastest on one)."""


def start_observations(env: gym.Env) -> dict[str, np.ndarray]:
    """The reset observation of every (option, start state) pair, option-major."""
    n_o, n_s = env.n_options, len(env.unwrapped.start_states)
    obs = [
        env.reset(options={"option": o, "start_state": s})[0]
        for o in range(n_o)
        for s in range(n_s)
    ]
    return {k: np.stack([x[k] for x in obs]) for k in obs[0]}


def main(cfg: Config) -> dict[str, float]:
    t0 = start(cfg.threads)
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=cfg.horizon)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        learning_rate=1e-3,
        learning_starts=cfg.learning_starts,
        target_update_interval=500,
        exploration_fraction=0.3,
        exploration_final_eps=0.05,
        seed=cfg.seed,
    )
    ivf = IVFCallback()
    weighted = InitiationClassifierCallback(weighted=True, ivf=ivf)
    binary = InitiationClassifierCallback(weighted=False)
    model.learn(cfg.steps, callback=[ivf, weighted, binary])

    success = start_state_success(model, env) > 0.5  # [option, start state]
    n_o, n_s = success.shape
    obs = start_observations(env)
    options = np.repeat(np.arange(n_o), n_s)
    print(f"true initiation set size (fraction of S0): {success.mean():.3f}")
    print(f"{'classifier':12s}{'accuracy':>10s}{'predicted size':>16s}")
    out = {"true_size": float(success.mean())}
    for name, cb in (("weighted", weighted), ("binary", binary)):
        pred = (cb.predict_proba(obs, options) > 0.5).reshape(n_o, n_s)
        acc = float((pred == success).mean())
        print(f"{name:12s}{acc:>10.3f}{pred.mean():>16.3f}")
        out[name] = acc
    print_timed(f"{cfg.steps} steps, {weighted.n_rollouts} rollouts", t0)
    return out


if __name__ == "__main__":
    run_from_command_line(main, Config, __doc__, "steps", "seed", "threads")
