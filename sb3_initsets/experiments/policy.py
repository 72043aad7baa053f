"""The shared goal-conditioned option policy pi_theta(s, g) of the accuracy experiment.

A thin driver around an SB3 off-policy Q-learning algorithm (DQN, or RainbowDQN) that acts on
batches (one forward for every live rollout), takes whole trajectories into the algorithm's own
replay buffer (with HER-style "future" relabelling done here, vectorised), and trains between
sweeps with the algorithm's own ``train``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.logger import configure

from sb3_initsets.experiments.rollouts import Trajectory

__all__ = ["GoalPolicy"]

AGENTS = ("dqn", "rainbow")


class GoalPolicy:
    """Goal-conditioned epsilon-greedy Q policy over HER-style Dict observations.

    Args:
        observation_space: the option-execution view's Dict space.
        action_space: Discrete.
        goal_reached: the domain's vectorised success test (for relabelled rewards).
        agent: ``"dqn"`` (SB3 DQN) or ``"rainbow"`` (:class:`sb3_initsets.RainbowDQN`).
        her_k: relabelled copies per transition with goals achieved later in the same rollout.
        Others are the algorithm's usual settings (Table 3: replay 3e5, start 1024, lr 1e-4);
        ``algo_kwargs`` go to the algorithm's constructor unchanged (e.g. ``tau``).
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        action_space: gym.spaces.Discrete,
        goal_reached: Any,
        *,
        agent: str = "dqn",
        seed: int = 0,
        buffer_size: int = 300_000,
        learning_starts: int = 1024,
        learning_rate: float = 1e-4,
        batch_size: int = 32,
        gamma: float = 0.99,
        target_update_interval: int = 500,
        her_k: int = 4,
        net_arch: Sequence[int] = (64, 64),
        device: str = "cpu",
        **algo_kwargs: Any,
    ) -> None:
        if agent not in AGENTS:
            raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
        if not isinstance(action_space, gym.spaces.Discrete):
            raise TypeError(f"GoalPolicy needs a Discrete action space, got {action_space}")
        self.goal_reached = goal_reached
        self.her_k = her_k
        self.batch_size = batch_size
        self.learning_starts = learning_starts
        self.rng = np.random.default_rng(seed)
        # pi(s, g): the achieved goal is a function of s, so the network sees s and g only
        self._obs_keys = ["observation", "desired_goal"]
        space = gym.spaces.Dict({k: observation_space[k] for k in self._obs_keys})
        env = _SpacesEnv(space, action_space)
        kwargs: dict[str, Any] = dict(
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            learning_rate=learning_rate,
            batch_size=batch_size,
            gamma=gamma,
            target_update_interval=target_update_interval,
            policy_kwargs={"net_arch": list(net_arch)},
            seed=seed,
            device=device,
            **algo_kwargs,
        )
        if agent == "dqn":
            self.model = DQN(
                "MultiInputPolicy", env, replay_buffer_class=DictReplayBuffer, **kwargs
            )
        else:
            from sb3_initsets.rainbow import RainbowDQN

            self.model = RainbowDQN("MultiInputPolicy", env, **kwargs)
        self.model.set_logger(configure(None, [""]))
        self.model._n_calls = 0

    # -- acting ---------------------------------------------------------------------------
    def greedy(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Greedy actions for a batch ``{"observation", "desired_goal"[, ...]}`` (one forward)."""
        self.model.policy.set_training_mode(False)
        batch = {k: obs[k] for k in self._obs_keys}
        return self.model.policy.predict(batch, deterministic=True)[0].reshape(-1)

    def act(self, obs: dict[str, np.ndarray], epsilon: float) -> np.ndarray:
        """Epsilon-greedy actions for a batch: one network forward for all of it."""
        a = self.greedy(obs)
        if epsilon > 0:
            explore = self.rng.random(len(a)) < epsilon
            a[explore] = self.rng.integers(self.model.action_space.n, size=int(explore.sum()))
        return a

    # -- learning -------------------------------------------------------------------------
    def add(self, trajectories: Sequence[Trajectory]) -> int:
        """Add trajectories (and their HER relabels) to the replay buffer; returns transitions."""
        n_added = 0
        for tr in trajectories:
            T = len(tr)
            if T == 0:
                continue
            obs = {k: tr.observations[k][:-1] for k in self._obs_keys}
            nxt = {k: tr.observations[k][1:] for k in self._obs_keys}
            achieved = tr.observations["achieved_goal"]
            cut = np.zeros(T, dtype=bool)
            cut[-1] = not tr.terminated  # the horizon cut the rollout: a timeout, not a terminal
            self._extend(obs, nxt, tr.actions, tr.rewards, tr.dones, cut)
            n_added += T
            for _ in range(self.her_k):
                # goal = achieved goal at a uniformly drawn later step of the same rollout
                future = self.rng.integers(np.arange(T) + 1, T + 1)
                goal = achieved[future]
                reached = np.asarray(self.goal_reached(achieved[1:], goal), dtype=bool)
                o2 = dict(obs, desired_goal=goal)
                n2 = dict(nxt, desired_goal=goal)
                self._extend(
                    o2, n2, tr.actions, reached.astype(np.float32), reached, cut & ~reached
                )
                n_added += T
        return n_added

    def _extend(self, obs, nxt, actions, rewards, dones, timeouts) -> None:
        """Append transitions; ``timeouts`` marks rollout ends cut by the horizon."""
        buf = self.model.replay_buffer
        if type(buf) is not DictReplayBuffer:  # other buffers (PER, n-step) need their own add
            # every rollout end is an episode end for the buffer, so n-step windows stop there;
            # a horizon cut is stored SB3's way, done + TimeLimit.truncated (it bootstraps)
            ends = np.asarray(dones, bool) | np.asarray(timeouts, bool)
            for t in range(len(actions)):
                buf.add(
                    {k: v[t : t + 1] for k, v in obs.items()},
                    {k: v[t : t + 1] for k, v in nxt.items()},
                    np.asarray(actions[t : t + 1]),
                    np.asarray(rewards[t : t + 1]),
                    ends[t : t + 1],
                    [{"TimeLimit.truncated": bool(timeouts[t])}],
                )
            return
        n = len(actions)
        idx = (buf.pos + np.arange(n)) % buf.buffer_size  # vectorised insert, wrapping around
        for k in obs:
            buf.observations[k][idx, 0] = obs[k]
            buf.next_observations[k][idx, 0] = nxt[k]
        buf.actions[idx, 0] = np.asarray(actions).reshape(n, -1)
        buf.rewards[idx, 0] = rewards
        buf.dones[idx, 0] = dones
        buf.timeouts[idx, 0] = False
        if buf.pos + n >= buf.buffer_size:
            buf.full = True
        buf.pos = int((buf.pos + n) % buf.buffer_size)

    def update(self, gradient_steps: int, progress_remaining: float = 1.0) -> float | None:
        """Run ``gradient_steps`` minibatch updates once the buffer holds ``learning_starts``.

        ``progress_remaining`` (1 at the start of the experiment, 0 at its end) drives the
        algorithm's schedules, e.g. RainbowDQN's importance-sampling beta.
        """
        if gradient_steps <= 0 or self.model.replay_buffer.size() < self.learning_starts:
            return None
        self.model._current_progress_remaining = float(progress_remaining)
        for _ in range(gradient_steps):
            self.model.train(gradient_steps=1, batch_size=self.batch_size)
            self.model._on_step()  # target-network schedule
        return float(self.model.logger.name_to_value.get("train/loss", np.nan))

    # -- persistence (pickle-free: sb3_initsets.common.sb3_state) ---------------------------
    def state_dict(self) -> dict[str, Any]:
        """The resumable state: networks, optimizer, counters, replay and this driver's RNG."""
        from sb3_initsets.common.sb3_state import off_policy_state

        return {"model": off_policy_state(self.model), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into a GoalPolicy built with the same settings."""
        from sb3_initsets.common.sb3_state import load_off_policy_state

        load_off_policy_state(self.model, state["model"])
        self.rng.bit_generator.state = state["rng"]

    def save(self, path: str) -> None:
        """Write :meth:`state_dict` to ``path`` (an initsets file: no pickle)."""
        from sb3_initsets.common.serialization import save

        save(path, self.state_dict(), kind="sb3_initsets.GoalPolicy")

    def load_state(self, path: str) -> None:
        """Restore a file written by :meth:`save` into this (identically built) GoalPolicy."""
        from sb3_initsets.common.serialization import load

        self.load_state_dict(load(path, kind="sb3_initsets.GoalPolicy"))


class _SpacesEnv(gym.Env):
    """A placeholder env carrying only spaces: SB3 needs one to build the algorithm."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}
