"""Prioritized n-step replay buffers for Stable-Baselines3 (Box and Dict observations).

Classes:
    PrioritizedReplayBuffer: ``ReplayBuffer`` with proportional prioritized sampling and
        n-step returns computed at sampling time.
    DictPrioritizedReplayBuffer: the same for ``spaces.Dict`` observations (image + goal).
    PrioritizedReplayBufferSamples, DictPrioritizedReplayBufferSamples: the sampled batches;
        SB3's ``ReplayBufferSamples`` fields plus ``weights`` (importance-sampling weights) and
        ``indices`` (handles for :meth:`PrioritizedReplayBuffer.update_priorities`).

Both buffers store one transition per (step, env) slot exactly as SB3's buffers do, so nothing
extra is kept for n-step returns: the n-step return of a sampled slot is summed over the next
``n_steps`` stored rewards of the same env, stopping at the first termination, timeout
(``TimeLimit.truncated``) or the most recent write. With ``prioritized=False`` sampling is
uniform and all weights are 1, which is SB3's ``ReplayBuffer`` / ``NStepReplayBuffer``.

References: Schaul et al., "Prioritized Experience Replay", ICLR 2016 (Sec. 3.3 proportional
prioritization, Sec. 3.4 importance sampling); Hessel et al., "Rainbow", AAAI 2018 (n-step).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

from sb3_initsets.common.sum_tree import SumTree

__all__ = [
    "DictPrioritizedReplayBuffer",
    "DictPrioritizedReplayBufferSamples",
    "PrioritizedReplayBuffer",
    "PrioritizedReplayBufferSamples",
]


#: new-transition priority writes batched before one tree update (see ``tree``)
_MAX_PENDING = 1024


class PrioritizedReplayBufferSamples(NamedTuple):
    """A sampled batch. ``rewards`` are n-step returns, ``discounts`` the bootstrap factor
    ``gamma ** k`` (``k`` = number of rewards summed), ``dones`` 1 only for a true termination
    inside the window, ``weights`` the normalised importance weights (all 1 if uniform) and
    ``indices`` the flat slot indices to pass back to ``update_priorities``."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    weights: th.Tensor
    indices: np.ndarray


class DictPrioritizedReplayBufferSamples(NamedTuple):
    """:class:`PrioritizedReplayBufferSamples` for Dict observations."""

    observations: TensorDict
    actions: th.Tensor
    next_observations: TensorDict
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    weights: th.Tensor
    indices: np.ndarray


def _check_settings(
    cls_name: str,
    n_steps: int,
    gamma: float,
    alpha: float,
    beta: float,
    eps: float,
    optimize_memory_usage: bool,
) -> None:
    if not isinstance(n_steps, (int, np.integer)) or isinstance(n_steps, bool) or n_steps < 1:
        raise ValueError(f"{cls_name} n_steps must be an integer >= 1, got {n_steps!r}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"{cls_name} gamma must be in [0, 1], got {gamma!r}")
    if not alpha >= 0.0:
        raise ValueError(f"{cls_name} alpha must be >= 0, got {alpha!r}")
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"{cls_name} beta must be in [0, 1], got {beta!r}")
    if not eps > 0.0:
        raise ValueError(f"{cls_name} eps must be > 0, got {eps!r}")
    if optimize_memory_usage:
        raise NotImplementedError(
            f"{cls_name} does not support optimize_memory_usage=True: n-step windows read "
            "next_observations of later slots, which the memory-optimised layout overwrites"
        )


class _PrioritizedNStepMixin:
    """Sampling, priority bookkeeping and n-step returns shared by the Box and Dict buffers."""

    # provided by ReplayBuffer / DictReplayBuffer
    buffer_size: int
    n_envs: int
    pos: int
    full: bool
    rewards: np.ndarray
    dones: np.ndarray
    timeouts: np.ndarray

    n_steps: int
    gamma: float
    prioritized: bool
    alpha: float
    beta: float
    eps: float
    max_priority: float
    _tree: SumTree | None
    _pending_positions: list[int]
    _slot_offsets: np.ndarray

    def _setup_prioritized(
        self,
        n_steps: int,
        gamma: float,
        prioritized: bool,
        alpha: float,
        beta: float,
        eps: float,
    ) -> None:
        self.n_steps = int(n_steps)
        self.gamma = float(gamma)
        self.prioritized = bool(prioritized)
        self.alpha = float(alpha)
        self.beta = float(beta)
        self.eps = float(eps)
        self.max_priority = 1.0
        self._tree = SumTree(self.buffer_size * self.n_envs) if self.prioritized else None
        # Step positions written since the last flush; their priorities are set in one batch
        # update right before the tree is read (see ``tree``), not one tree walk per add.
        self._pending_positions: list[int] = []
        self._slot_offsets = np.arange(self.n_envs, dtype=np.int64)
        self._step_range = np.arange(self.n_steps, dtype=np.int64)
        self._step_discounts = self.gamma ** np.arange(self.n_steps, dtype=np.float32)

    # -- bookkeeping --------------------------------------------------------------------------

    @property
    def tree(self) -> SumTree | None:
        """The priority sum tree (``None`` when uniform), with every added transition in it."""
        self._flush_new_priorities()
        return self._tree

    def _flush_new_priorities(self) -> None:
        if self._pending_positions and self._tree is not None:
            positions = np.asarray(self._pending_positions, dtype=np.int64)
            self._pending_positions.clear()
            slots = (positions[:, None] * self.n_envs + self._slot_offsets[None, :]).reshape(-1)
            self._tree.update(slots, self.max_priority**self.alpha)

    def _set_new_priorities(self, pos: int) -> None:
        """New transitions get the largest priority seen so far (Schaul et al., Alg. 1)."""
        if self._tree is not None:
            self._pending_positions.append(pos)
            if len(self._pending_positions) >= _MAX_PENDING:  # bounded even if nobody samples
                self._flush_new_priorities()

    def _reset_priorities(self) -> None:
        self.max_priority = 1.0
        self._pending_positions.clear()
        if self._tree is not None:
            self._tree.clear()

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set the priority of sampled slots to ``(priority + eps) ** alpha``.

        :param indices: ``samples.indices`` of a batch returned by :meth:`sample`.
        :param priorities: new raw priorities (|TD error| or the distributional loss), >= 0.
        :raises ValueError: on a negative or non-finite priority.
        """
        tree = self.tree
        if tree is None:
            return
        priorities = np.abs(np.asarray(priorities, dtype=np.float64).reshape(-1)) + self.eps
        largest = float(priorities.max())
        if not largest < np.inf:  # a NaN makes the max NaN, an inf makes it inf
            raise ValueError(
                f"Priorities must be finite, got {priorities[~np.isfinite(priorities)][0]}"
            )
        self.max_priority = max(self.max_priority, largest)
        tree.update(indices, priorities**self.alpha)

    # -- sampling -----------------------------------------------------------------------------

    def _as_tensor(self, array: np.ndarray) -> th.Tensor:
        # Every array of a batch is already a fresh copy (fancy indexing or arithmetic), so the
        # tensor can share its memory: one copy per field instead of SB3's two.
        return self.to_torch(array, copy=False)  # type: ignore[attr-defined]

    def _tensor_maker(self) -> Any:
        """``_as_tensor``, or on the CPU ``th.from_numpy`` (the same shared memory as SB3's
        ``as_tensor``, at a fraction of the per-call cost: every field of a batch is a fresh
        ndarray)."""
        if self.device.type == "cpu":  # type: ignore[attr-defined]
            return th.from_numpy
        return self._as_tensor

    def _sample_slots(
        self, batch_size: int, beta: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Draw slots; return (step indices, env indices, flat indices, importance weights)."""
        n_stored = (self.buffer_size if self.full else self.pos) * self.n_envs
        if n_stored == 0:
            raise ValueError(
                f"Cannot sample {batch_size} transitions from an empty {type(self).__name__}"
            )
        tree = self.tree
        if tree is None:
            flat = np.random.randint(0, n_stored, size=batch_size)  # noqa: NPY002  (SB3 seeds the global RNG)
            weights = np.ones(batch_size, dtype=np.float32)
        else:
            if not 0.0 <= beta <= 1.0:
                raise ValueError(f"beta must be in [0, 1], got {beta!r}")
            flat = tree.sample(batch_size)
            # w_i = (N P(i))^-beta / max_j w_j; the largest weight belongs to the smallest
            # priority, so N and the total cancel: w_i = (p_i / p_min)^-beta
            weights = ((tree[flat] / tree.min) ** (-beta)).astype(np.float32)
        step_inds, env_inds = np.divmod(flat, self.n_envs)
        return step_inds, env_inds, flat, weights

    def add(
        self,
        obs: Any,
        next_obs: Any,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:  # type: ignore[override]
        pos = self.pos
        super().add(obs, next_obs, action, reward, done, infos)  # type: ignore[misc]
        self._set_new_priorities(pos)

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        self._reset_priorities()

    def sample(
        self, batch_size: int, env: VecNormalize | None = None, *, beta: float | None = None
    ) -> Any:  # type: ignore[override]
        """Draw ``batch_size`` transitions.

        :param batch_size: number of transitions.
        :param env: VecNormalize to normalise observations and rewards, if any.
        :param beta: importance-sampling exponent; ``None`` uses ``self.beta``.
        :return: the batch, with n-step returns, discounts, weights and indices.
        """
        step_inds, env_inds, flat, weights = self._sample_slots(
            batch_size, self.beta if beta is None else beta
        )
        return self._get_samples(  # type: ignore[attr-defined]
            step_inds, env, env_indices=env_inds, weights=weights, flat_indices=flat
        )

    def _slot_defaults(
        self,
        batch_inds: np.ndarray,
        env_indices: np.ndarray | None,
        weights: np.ndarray | None,
        flat_indices: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fill what a direct ``_get_samples`` call (SB3's uniform path) leaves out."""
        if env_indices is None:
            env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002  (SB3 seeds the global RNG)
        if weights is None:
            weights = np.ones(len(batch_inds), dtype=np.float32)
        if flat_indices is None:
            flat_indices = batch_inds * self.n_envs + env_indices
        return env_indices, weights, flat_indices

    def _n_step_targets(
        self, step_inds: np.ndarray, env_inds: np.ndarray, env: VecNormalize | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """n-step return, bootstrap discount, effective done and last slot of each window.

        The window starting at slot ``t`` covers ``t, t+1, ..., t+n-1`` of the same env and
        stops (inclusive) at the first slot that is done, timed out, or the newest write (whose
        successor is not stored yet). ``done`` is 1 only when the stopping slot terminated for
        real, so timeouts and the newest write bootstrap from their ``next_observation``.
        """
        if self.n_steps == 1:
            rewards = self._normalize_reward(self.rewards[step_inds, env_inds].reshape(-1, 1), env)  # type: ignore[attr-defined]
            dones = (
                self.dones[step_inds, env_inds] * (1.0 - self.timeouts[step_inds, env_inds])
            ).reshape(-1, 1)
            discounts = np.full((len(step_inds), 1), self.gamma, dtype=np.float32)
            return rewards, discounts, dones.astype(np.float32), step_inds

        newest = (self.pos - 1) % self.buffer_size
        window = step_inds[:, None] + self._step_range  # (B, n)
        window %= self.buffer_size
        env_col = env_inds[:, None]
        dones_seq = self.dones[window, env_col]
        timeouts_seq = self.timeouts[window, env_col]
        stops = np.logical_or(dones_seq, timeouts_seq)  # the flags are 0 or 1
        stops |= window == newest
        stops[:, -1] = True  # a window never runs past n steps
        last = stops.argmax(axis=1)  # first stop, inclusive
        mask = self._step_range <= last[:, None]
        rewards_seq = self._normalize_reward(self.rewards[window, env_col], env)  # type: ignore[attr-defined]
        returns = (rewards_seq * self._step_discounts * mask).sum(axis=1, keepdims=True)
        discounts = _bootstrap_discounts(self.gamma, self.n_steps).take(last)[:, None]
        rows = np.arange(len(step_inds))
        last_slots = window[rows, last]
        final_dones = dones_seq[rows, last] * (1.0 - timeouts_seq[rows, last])
        return (
            returns.astype(np.float32, copy=False),
            discounts,
            final_dones.reshape(-1, 1).astype(np.float32, copy=False),
            last_slots,
        )


@functools.lru_cache(maxsize=16)
def _bootstrap_discounts(gamma: float, n_steps: int) -> np.ndarray:
    """``gamma ** k`` in float32 for a window of ``k = 1 .. n_steps`` rewards (index ``k - 1``)."""
    table = gamma ** np.arange(1, n_steps + 1, dtype=np.float32)
    table.flags.writeable = False
    return table


class PrioritizedReplayBuffer(_PrioritizedNStepMixin, ReplayBuffer):
    """Replay buffer with proportional prioritized replay and n-step returns.

    Priorities live in a :class:`~sb3_initsets.common.sum_tree.SumTree` with one leaf per
    (step, env) slot; a new transition gets the largest priority seen so far. Sampling is
    stratified over ``batch_size`` equal segments of the total priority, and each sample carries
    the importance weight ``(N P(i)) ** -beta`` divided by the largest weight in the buffer.

    :param buffer_size: max number of transitions (split evenly over ``n_envs``).
    :param observation_space: observation space (not ``spaces.Dict``).
    :param action_space: action space.
    :param device: PyTorch device for sampled tensors.
    :param n_envs: number of parallel environments.
    :param optimize_memory_usage: must be False.
    :param handle_timeout_termination: bootstrap through ``TimeLimit.truncated`` ends.
    :param n_steps: length of the n-step return (1 = one-step TD).
    :param gamma: discount used to sum the n-step return.
    :param prioritized: proportional prioritized sampling; False samples uniformly.
    :param alpha: priority exponent (0 = uniform); the paper's value for Rainbow is 0.5.
    :param beta: default importance-sampling exponent, used when ``sample`` gets no ``beta``.
    :param eps: added to every priority so that no transition gets probability 0.

    Examples:
        >>> import numpy as np
        >>> from gymnasium import spaces
        >>> buf = PrioritizedReplayBuffer(8, spaces.Box(-1, 1, (2,)), spaces.Discrete(2), n_steps=2)
        >>> for t in range(3):
        ...     obs = np.full((1, 2), t, dtype=np.float32)
        ...     buf.add(obs, obs + 1, np.array([0]), np.array([1.0]), np.array([t == 2]), [{}])
        >>> batch = buf.sample(4, beta=1.0)
        >>> batch.rewards.shape, batch.weights.shape
        (torch.Size([4, 1]), torch.Size([4]))
        >>> buf.update_priorities(batch.indices, np.zeros(4))
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        *,
        n_steps: int = 1,
        gamma: float = 0.99,
        prioritized: bool = True,
        alpha: float = 0.5,
        beta: float = 0.4,
        eps: float = 1e-6,
    ) -> None:
        if isinstance(observation_space, spaces.Dict):
            raise TypeError(
                "PrioritizedReplayBuffer does not take Dict observations, "
                f"got {observation_space}; use DictPrioritizedReplayBuffer"
            )
        _check_settings(
            type(self).__name__, n_steps, gamma, alpha, beta, eps, optimize_memory_usage
        )
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self._setup_prioritized(n_steps, gamma, prioritized, alpha, beta, eps)

    def _get_samples(  # type: ignore[override]
        self,
        batch_inds: np.ndarray,
        env: VecNormalize | None = None,
        *,
        env_indices: np.ndarray | None = None,
        weights: np.ndarray | None = None,
        flat_indices: np.ndarray | None = None,
    ) -> PrioritizedReplayBufferSamples:
        env_indices, weights, flat_indices = self._slot_defaults(
            batch_inds, env_indices, weights, flat_indices
        )
        returns, discounts, dones, last = self._n_step_targets(batch_inds, env_indices, env)
        as_tensor = self._tensor_maker()
        return PrioritizedReplayBufferSamples(
            observations=as_tensor(
                self._normalize_obs(self.observations[batch_inds, env_indices], env)
            ),  # type: ignore[arg-type]
            actions=as_tensor(self.actions[batch_inds, env_indices]),
            next_observations=as_tensor(
                self._normalize_obs(self.next_observations[last, env_indices], env)
            ),  # type: ignore[arg-type]
            dones=as_tensor(dones),
            rewards=as_tensor(returns),
            discounts=as_tensor(discounts),
            weights=as_tensor(weights),
            indices=flat_indices,
        )


class DictPrioritizedReplayBuffer(_PrioritizedNStepMixin, DictReplayBuffer):
    """:class:`PrioritizedReplayBuffer` for ``spaces.Dict`` observations (e.g. image + goal).

    Every key of the observation (``observation``, ``achieved_goal``, ``desired_goal``, an image,
    ...) is stored and gathered alike; the n-step window and priorities work per slot exactly
    as in the Box buffer. Parameters are those of :class:`PrioritizedReplayBuffer`.

    Goal relabelling (HER) is not done here: see ``docs/rainbow.md`` for why HER is combined
    only with one-step, uniform replay.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        *,
        n_steps: int = 1,
        gamma: float = 0.99,
        prioritized: bool = True,
        alpha: float = 0.5,
        beta: float = 0.4,
        eps: float = 1e-6,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(
                f"DictPrioritizedReplayBuffer requires a Dict observation space, got {observation_space}"
            )
        _check_settings(
            type(self).__name__, n_steps, gamma, alpha, beta, eps, optimize_memory_usage
        )
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self._setup_prioritized(n_steps, gamma, prioritized, alpha, beta, eps)

    def _get_samples(  # type: ignore[override]
        self,
        batch_inds: np.ndarray,
        env: VecNormalize | None = None,
        *,
        env_indices: np.ndarray | None = None,
        weights: np.ndarray | None = None,
        flat_indices: np.ndarray | None = None,
    ) -> DictPrioritizedReplayBufferSamples:
        env_indices, weights, flat_indices = self._slot_defaults(
            batch_inds, env_indices, weights, flat_indices
        )
        returns, discounts, dones, last = self._n_step_targets(batch_inds, env_indices, env)
        obs = self._normalize_obs(
            {k: v[batch_inds, env_indices] for k, v in self.observations.items()}, env
        )
        next_obs = self._normalize_obs(
            {k: v[last, env_indices] for k, v in self.next_observations.items()}, env
        )
        assert isinstance(obs, dict) and isinstance(next_obs, dict)
        as_tensor = self._tensor_maker()
        return DictPrioritizedReplayBufferSamples(
            observations={k: as_tensor(v) for k, v in obs.items()},
            actions=as_tensor(self.actions[batch_inds, env_indices]),
            next_observations={k: as_tensor(v) for k, v in next_obs.items()},
            dones=as_tensor(dones),
            rewards=as_tensor(returns),
            discounts=as_tensor(discounts),
            weights=as_tensor(weights),
            indices=flat_indices,
        )
