"""Turn a plain Gymnasium env into an options env with start states, then run both views.

MountainCar has no options. Here we declare one option ("reach the flag": position >= 0.5), a
snapshot backend for its two-number state, and start states along the valley; then run the
option-execution view with a random policy from each start state, and the options-MDP view.

    python examples/options_for_your_env.py

Expected output (seed 0; under a second of CPU on one core, no torch involved):

    start x=-1.10: random policy reaches the flag: False
    start x=-0.89: random policy reaches the flag: False
    start x=-0.67: random policy reaches the flag: False
    start x=-0.46: random policy reaches the flag: False
    start x=-0.24: random policy reaches the flag: False
    start x=-0.03: random policy reaches the flag: False
    start x=+0.19: random policy reaches the flag: False
    start x=+0.40: random policy reaches the flag: False
    options-MDP step: success True after 40 steps, return -33.1

A random policy never builds up the momentum MountainCar needs within H = 200 steps; the
option policy of the options-MDP step (push in the direction of motion) reaches the flag.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from gym_options import Option, OptionExecution, OptionsEnv, OptionsMDP
from gym_options.snapshots.base import SnapshotBackend


class MountainCarBackend(SnapshotBackend):
    """MountainCar's whole state is (position, velocity)."""

    name = "mountaincar"

    def capture(self, env):
        return np.array(env.unwrapped.state, dtype=np.float64)

    def restore(self, env, state):
        env.unwrapped.state = np.array(state, dtype=np.float64)

    def observe(self, env):
        return np.array(env.unwrapped.state, dtype=np.float32)


@dataclass
class Config:
    n_start_states: int = 8
    """Start states spread over the valley floor, at rest."""
    horizon: int = 200
    """H: primitive steps per option rollout."""
    seed: int = 0


def make_env(cfg: Config) -> OptionsEnv:
    env = OptionsEnv(
        gym.make("MountainCar-v0").unwrapped,
        [
            Option(
                "reach_flag",
                goal=[0.5],
                horizon=cfg.horizon,
                termination=lambda d, g: d.unwrapped.state[0] >= g[0],
            )
        ],
        achieved_goal=lambda e: np.array([e.state[0]]),
        goal_space=gym.spaces.Box(-1.2, 0.6, (1,), np.float32),
        backend=MountainCarBackend(),
        goal_tolerance=0.05,
    )
    env.reset(seed=cfg.seed)
    for x in np.linspace(-1.1, 0.4, cfg.n_start_states):
        env.unwrapped.state = np.array([x, 0.0])
        env.add_start_state()
    return env


def main(cfg: Config) -> list[bool]:
    env = make_env(cfg)
    view = OptionExecution(env)
    rng = np.random.default_rng(cfg.seed)
    outcomes = []
    for i in range(len(env.start_states)):
        obs, info = view.reset(options={"option": 0, "start_state": i})
        start = float(obs["achieved_goal"][0])
        done = False
        while not done:
            obs, r, term, trunc, info = view.step(int(rng.integers(3)))
            done = term or trunc
        outcomes.append(bool(info["is_success"]))
        print(f"start x={start:+.2f}: random policy reaches the flag: {info['is_success']}")

    # the options-MDP view: one action = run the option's policy (here: push with the velocity)
    mdp = OptionsMDP(env, lambda o: 2 if o["observation"][1] >= 0 else 0, max_decisions=3)
    mdp.reset(options={"start_state": 0})
    _, ret, _, _, info = mdp.step(0)
    print(
        f"options-MDP step: success {info['option_success']} after {info['duration']} steps, return {ret:.1f}"
    )
    outcomes.append(bool(info["option_success"]))
    return outcomes


if __name__ == "__main__":
    main(Config())
