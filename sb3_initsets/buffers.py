"""Replay buffers that keep each transition's option id and initiation cumulant.

Classes:
    OptionReplayBufferSamples: ``DictReplayBufferSamples`` plus ``options`` and ``cumulants``
        (every SB3 algorithm reads the first fields by name, so it trains unchanged).
    OptionReplayBuffer: a ``DictReplayBuffer`` that stores ``info["option"]`` and
        ``info["is_success"]`` (the initiation cumulant c) with every transition.
    OptionHerReplayBuffer: the same on top of ``HerReplayBuffer``; relabelled (virtual)
        transitions get the cumulant of the *new* goal: the domain's ``goal_reached(next
        achieved goal, new goal)``.

The goal is the ``desired_goal`` entry of the stored observation (relabelled by HER). An
initiation target built from these samples should end the bootstrap where the cumulant is 1:
``y = c + gamma * (1 - max(done, c)) * V(s', g)``, since the option terminates on reaching g.

Examples:
    >>> import gymnasium as gym, gym_options
    >>> from stable_baselines3 import DQN
    >>> model = DQN("MultiInputPolicy", gym.make("InitSet-FourRooms-Symbolic-v0"),
    ...             replay_buffer_class=OptionReplayBuffer, learning_starts=60, seed=0)
    >>> _ = model.learn(100)
    >>> s = model.replay_buffer.sample(8)
    >>> tuple(s.options.shape), tuple(s.cumulants.shape)
    ((8, 1), (8, 1))
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

__all__ = ["OptionReplayBufferSamples", "OptionReplayBuffer", "OptionHerReplayBuffer"]


class OptionReplayBufferSamples(NamedTuple):
    observations: TensorDict
    actions: th.Tensor
    next_observations: TensorDict
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor | None = None
    #: option ids, shape (batch, 1), int64.
    options: th.Tensor | None = None
    #: initiation cumulants c (1.0 where the transition reached the goal), shape (batch, 1).
    cumulants: th.Tensor | None = None


def _infos_to_arrays(infos: list[dict[str, Any]], owner: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        options = np.array([info["option"] for info in infos], dtype=np.int64)
        cumulants = np.array([info["is_success"] for info in infos], dtype=np.float32)
    except KeyError as e:
        raise KeyError(
            f"{owner}: info lacks {e.args[0]!r}; store transitions of an option-execution view "
            "(gym.make('InitSet-...'))"
        ) from None
    return options, cumulants


class _OptionFields:
    """Mixin: the option/cumulant arrays next to SB3's (buffer_size, n_envs) arrays."""

    buffer_size: int
    n_envs: int
    pos: int

    def _init_option_fields(self, n_options: int | None) -> None:
        if n_options is not None and (
            isinstance(n_options, bool)
            or not isinstance(n_options, (int, np.integer))
            or n_options < 1
        ):
            raise ValueError(f"n_options must be a positive int or None, got {n_options!r}")
        self.n_options = None if n_options is None else int(n_options)
        self.options = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        self.cumulants = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        self._store_option_fields(infos)
        super().add(  # type: ignore[misc]
            obs, next_obs, action, reward, done, infos
        )

    def _store_option_fields(self, infos: list[dict[str, Any]]) -> None:
        o, c = _infos_to_arrays(infos, type(self).__name__)
        if self.n_options is not None and (o.min() < 0 or o.max() >= self.n_options):
            raise ValueError(f"info['option'] = {int(o.max())} is outside 0..{self.n_options - 1}")
        self.options[self.pos] = o
        self.cumulants[self.pos] = c


class OptionReplayBuffer(_OptionFields, DictReplayBuffer):
    """``DictReplayBuffer`` that also stores the option id and initiation cumulant.

    :param n_options: optional number of options; option ids are range-checked when given.
    Other arguments are ``DictReplayBuffer``'s (pass them through ``replay_buffer_kwargs``).
    """

    def __init__(self, *args: Any, n_options: int | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._init_option_fields(n_options)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> OptionReplayBufferSamples:
        # the global RNG, as DictReplayBuffer does (SB3 seeds it through set_random_seed)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        obs_ = self._normalize_obs(
            {k: o[batch_inds, env_indices, :] for k, o in self.observations.items()}, env
        )
        next_obs_ = self._normalize_obs(
            {k: o[batch_inds, env_indices, :] for k, o in self.next_observations.items()}, env
        )
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        rewards = self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)
        return OptionReplayBufferSamples(
            observations={k: self.to_torch(o) for k, o in obs_.items()},
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={k: self.to_torch(o) for k, o in next_obs_.items()},
            dones=self.to_torch(dones).reshape(-1, 1),
            rewards=self.to_torch(rewards),
            options=self.to_torch(self.options[batch_inds, env_indices].reshape(-1, 1)),
            cumulants=self.to_torch(self.cumulants[batch_inds, env_indices].reshape(-1, 1)),
        )


class OptionHerReplayBuffer(_OptionFields, HerReplayBuffer):
    """``HerReplayBuffer`` that also stores the option id and initiation cumulant.

    Real transitions keep their stored cumulant; virtual (relabelled) ones get
    ``goal_reached(next_obs["achieved_goal"], new_goal)`` (looked up through the env's wrapper
    stack) as cumulant: whether the transition reaches the relabelled goal. The option id is
    kept. ``VecNormalize`` is refused (``NotImplementedError``).

    :param n_options: optional number of options; option ids are range-checked when given.
    Other arguments are ``HerReplayBuffer``'s (``env`` is injected by SB3).
    """

    def __init__(self, *args: Any, n_options: int | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._init_option_fields(n_options)
        self._parts: list[tuple[np.ndarray, np.ndarray]] = []

    def _get_real_samples(self, batch_indices, env_indices, env=None):  # type: ignore[override]
        data = super()._get_real_samples(batch_indices, env_indices, env)
        self._parts.append(
            (self.options[batch_indices, env_indices], self.cumulants[batch_indices, env_indices])
        )
        return data

    def _get_virtual_samples(self, batch_indices, env_indices, env=None):  # type: ignore[override]
        data = super()._get_virtual_samples(batch_indices, env_indices, env)
        # the cumulant is the success indicator under the new goal: the domain's goal_reached
        # (not compute_reward, which may be a -1/0 reward, e.g. reward_type="negative")
        new_goals = data.observations["desired_goal"].cpu().numpy()
        achieved = self.next_observations["achieved_goal"][batch_indices, env_indices]
        if len(batch_indices):
            c = self.env.env_method("goal_reached", achieved, new_goals, indices=[0])[0]
        else:
            c = np.zeros(0, np.float32)
        self._parts.append(
            (self.options[batch_indices, env_indices], np.asarray(c, np.float32).reshape(-1))
        )
        return data

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> OptionReplayBufferSamples:  # type: ignore[override]
        if env is not None:
            raise NotImplementedError("OptionHerReplayBuffer does not support VecNormalize")
        self._parts = []
        data = super().sample(batch_size, env)
        (o_real, c_real), (o_virt, c_virt) = self._parts
        self._parts = []
        return OptionReplayBufferSamples(
            *data,
            options=self.to_torch(np.concatenate([o_real, o_virt]).reshape(-1, 1)),
            cumulants=self.to_torch(np.concatenate([c_real, c_virt]).reshape(-1, 1)),
        )

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state.pop("_parts", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self._parts = []
