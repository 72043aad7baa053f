"""The shared goal-conditioned TD3 (a UVFA over ``[observation, goal]``) of skill chaining.

An SB3 :class:`~stable_baselines3.TD3` whose observation is the state concatenated with the
goal; every option uses it with its own goal. Transitions come from option rollouts: each one
is stored twice, with the pursued goal and with the rollout's final achieved goal (the
reference's HER), rewards -1 / 0 by the domain's goal test, ``done`` where the goal is reached.
Every transition of the rollout is kept in both copies (not only those up to the first reach).

Classes:
    GoalTD3: acting (greedy, Gaussian noise, epsilon-greedy), storing rollouts, training.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.logger import configure
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["GoalTD3", "BoxScaler"]


class BoxScaler(BaseFeaturesExtractor):
    """Maps each input entry affinely from its Box bounds to [-1, 1] (entries with an infinite
    bound pass unchanged).

    With raw point-maze coordinates (tens of units) half of the trained actor's outputs were
    saturated and it had learned no goal direction; whether scaling fixes that is not yet
    measured. Bounds must be real ranges (placeholder bounds such as +-1e4 flatten those entries
    to ~0). The centre and scale are not learned and not saved (``state_dict`` is unchanged).
    """

    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, int(np.prod(observation_space.shape)))
        lo = np.asarray(observation_space.low, np.float64).ravel()
        hi = np.asarray(observation_space.high, np.float64).ravel()
        finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        lo, hi = np.where(finite, lo, -1.0), np.where(finite, hi, 1.0)  # unbounded: x -> x
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        self.register_buffer("_centre", th.as_tensor(centre, dtype=th.float32), persistent=False)
        self.register_buffer("_scale", th.as_tensor(half, dtype=th.float32), persistent=False)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return (observations.flatten(1) - self._centre) / self._scale


class _SpacesEnv(gym.Env):
    """A placeholder env that only carries spaces (SB3 builds its networks from them)."""

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # noqa: ANN201
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any):  # noqa: ANN201
        raise NotImplementedError("GoalTD3's placeholder env is never stepped")


class GoalTD3:
    """One TD3 over ``[s, g]`` shared by every option (see the module docstring).

    Args:
        observation_space: the domain's (1-D Box) observation space.
        goal_space: the goal Box.
        action_space: a 1-D Box.
        goal_reached: vectorised ``(achieved, desired) -> bool``.
        net_arch, learning_rate, batch_size, buffer_size, tau, gamma, target_policy_noise,
            target_noise_clip, policy_delay: SB3 TD3's.
        action_noise: Gaussian exploration std (in actions scaled to [-1, 1]).
        scale_inputs: the networks see ``[s, g]`` mapped to [-1, 1] by the spaces' bounds
            (:class:`BoxScaler`; only where the bounds are real ranges); False (default) feeds
            raw values.
        her_future_goals: k > 0 adds HER's "future" relabelling (Andrychowicz et al. 2017):
            every transition ``t`` is also stored with ``k`` goals achieved at uniformly drawn
            later steps ``t' in [t + 1, T]`` of the same rollout. 0 (default) stores only the
            reference's two copies (pursued goal, final achieved goal).
        seed: seeds the networks and the exploration.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        goal_space: spaces.Box,
        action_space: spaces.Box,
        goal_reached: Callable[[np.ndarray, np.ndarray], np.ndarray],
        *,
        net_arch: tuple[int, ...] = (256, 256),
        learning_rate: float = 3e-4,
        batch_size: int = 256,
        buffer_size: int = 1_000_000,
        tau: float = 5e-3,
        gamma: float = 0.99,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_delay: int = 2,
        action_noise: float = 0.1,
        scale_inputs: bool = False,
        her_future_goals: int = 0,
        seed: int | None = None,
    ) -> None:
        if isinstance(her_future_goals, bool) or not isinstance(
            her_future_goals, (int, np.integer)
        ):
            raise TypeError(f"her_future_goals must be an int, got {her_future_goals!r}")
        if her_future_goals < 0:
            raise ValueError(f"her_future_goals must be >= 0, got {her_future_goals}")
        self.her_future_goals = int(her_future_goals)
        self.obs_dim = int(np.prod(observation_space.shape))
        self.goal_dim = int(goal_space.shape[0])
        low = np.concatenate([observation_space.low.ravel(), goal_space.low]).astype(np.float32)
        high = np.concatenate([observation_space.high.ravel(), goal_space.high]).astype(np.float32)
        joint = spaces.Box(low, high, dtype=np.float32)
        self.action_space = action_space
        self._lo, self._hi = (
            action_space.low.astype(np.float32),
            action_space.high.astype(np.float32),
        )
        self.goal_reached = goal_reached
        self.model = TD3(
            "MlpPolicy",
            _SpacesEnv(joint, action_space),
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=0,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            policy_delay=policy_delay,
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            policy_kwargs={
                "net_arch": list(net_arch),
                **({"features_extractor_class": BoxScaler} if scale_inputs else {}),
            },
            seed=seed,
            device="cpu",
        )
        self.model.set_logger(configure(None, [""]))
        self.action_noise = float(action_noise)
        self.rng = np.random.default_rng(seed)
        self.batch_size = int(batch_size)
        self.n_updates = 0
        self._credit = 0.0

    # -- acting --------------------------------------------------------------------------
    def _joint(self, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, np.float32).reshape(-1, self.obs_dim)
        g = np.broadcast_to(np.asarray(goal, np.float32), (len(o), self.goal_dim))
        return np.concatenate([o, g], axis=1)

    @th.no_grad()
    def greedy(self, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """pi(s, g) for a batch, in the action space's units, shape ``[N, A]``."""
        scaled = self.model.actor(th.as_tensor(self._joint(obs, goal))).numpy()
        return self._lo + (scaled + 1.0) * 0.5 * (self._hi - self._lo)

    def act(self, obs: np.ndarray, goal: np.ndarray, *, epsilon: float) -> np.ndarray:
        """One exploring action: uniform with probability ``epsilon``, else pi + N(0, sigma)."""
        if self.rng.random() < epsilon:
            return self.random_action()
        a = self.greedy(obs, goal)[0]
        noise = self.rng.normal(0.0, self.action_noise, a.shape) * 0.5 * (self._hi - self._lo)
        return np.clip(a + noise, self._lo, self._hi).astype(np.float32)

    def random_action(self) -> np.ndarray:
        return self.rng.uniform(self._lo, self._hi).astype(np.float32)

    # -- storing and training ------------------------------------------------------------
    def add_rollout(
        self,
        observations: np.ndarray,
        achieved: np.ndarray,
        actions: np.ndarray,
        goal: np.ndarray,
    ) -> None:
        """Store ``s_0..s_T`` twice: with ``goal`` and with the final achieved goal."""
        T = len(actions)
        if T == 0:
            return
        obs = np.asarray(observations, np.float32).reshape(T + 1, self.obs_dim)
        ag = np.asarray(achieved, np.float32)
        act = np.asarray(actions, np.float32)
        scaled = 2.0 * (act - self._lo) / (self._hi - self._lo) - 1.0
        goals = [np.asarray(goal, np.float32), ag[-1]]
        # (state, next state, action, next achieved goal, goal) per stored copy
        parts = [
            (obs[:-1], obs[1:], scaled, ag[1:], np.broadcast_to(g, (T, self.goal_dim)))
            for g in goals
        ]
        if self.her_future_goals:
            # HER "future": k goals per transition, achieved at a later step t' in [t+1, T]
            t = np.repeat(np.arange(T), self.her_future_goals)
            future = t + 1 + (self.rng.random(len(t)) * (T - t)).astype(np.int64)
            parts.append((obs[t], obs[t + 1], scaled[t], ag[t + 1], ag[future]))
        o, no, a, nag, g = (np.concatenate(v) for v in zip(*parts))
        # a transition that reaches its goal gets reward 0 and ends its TD target there;
        # nothing after it is dropped (the rollout may pass its final position, or a child's
        # subgoal, before it ends)
        hit = np.asarray(self.goal_reached(nag, g), bool)
        self._extend(
            np.concatenate([o, g], 1),
            np.concatenate([no, g], 1),
            a,
            np.where(hit, 0.0, -1.0).astype(np.float32),
            hit.astype(np.float32),
        )

    def _extend(
        self, x: np.ndarray, nx: np.ndarray, a: np.ndarray, r: np.ndarray, done: np.ndarray
    ) -> None:
        """Write ``N`` transitions into the SB3 replay at once (ring order, as ``add`` does)."""
        buf = self.model.replay_buffer
        n, size = len(x), buf.buffer_size
        if n > size:  # only the newest ``size`` survive a wrap, as with ``add``
            x, nx, a, r, done = x[-size:], nx[-size:], a[-size:], r[-size:], done[-size:]
            buf.pos = (buf.pos + n - size) % size
            n = size
        idx = (buf.pos + np.arange(n)) % size
        buf.observations[idx, 0] = x
        buf.next_observations[idx, 0] = nx
        buf.actions[idx, 0] = a
        buf.rewards[idx, 0] = r
        buf.dones[idx, 0] = done
        if buf.handle_timeout_termination:
            buf.timeouts[idx, 0] = 0.0
        if buf.pos + n >= size:
            buf.full = True
        buf.pos = (buf.pos + n) % size

    def train(self, steps: float) -> int:
        """Run ``steps`` (fractional steps accumulate) gradient steps once the replay can fill
        a batch; returns how many ran."""
        self._credit += steps
        n = int(self._credit)
        if n < 1 or self.model.replay_buffer.size() < self.batch_size:
            return 0
        self._credit -= n
        self.model.train(gradient_steps=n, batch_size=self.batch_size)
        self.n_updates += n
        return n

    @property
    def policy_fn(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """``(obs, goals) -> pi(s, g)`` on batches, for the IVF."""

        def pi(obs: np.ndarray, goals: np.ndarray) -> th.Tensor:
            with th.no_grad():
                x = np.concatenate(
                    [np.asarray(obs, np.float32).reshape(len(goals), -1), goals], axis=1
                )
                scaled = self.model.actor(th.as_tensor(x))
            lo, hi = th.as_tensor(self._lo), th.as_tensor(self._hi)
            return lo + (scaled + 1.0) * 0.5 * (hi - lo)

        return pi
