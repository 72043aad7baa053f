"""Rainbow DQN for Stable-Baselines3, with every component switchable.

Classes:
    RainbowDQN: ``OffPolicyAlgorithm`` combining prioritized replay, n-step returns, double-Q
        targets, dueling heads, a C51 distributional head and noisy layers.

Functions:
    categorical_projection: the exact C51 projection of a shifted, scaled categorical
        distribution back onto a fixed support.

References: Hessel et al., "Rainbow: Combining Improvements in Deep Reinforcement Learning",
AAAI 2018; Bellemare et al., "A Distributional Perspective on RL", ICML 2017 (Algorithm 1).
Default hyperparameters follow the initiation-sets paper, Appendix D, Table 3 (replay buffer
3e5, replay start 1024, learning rate 1e-4), and Rainbow elsewhere.
"""

from __future__ import annotations

import difflib
import warnings
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule, get_parameters_by_name, polyak_update
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer
from torch.nn import functional as F

from sb3_initsets.common.fused_adam import FusedAdamStep
from sb3_initsets.common.prioritized_buffer import (
    DictPrioritizedReplayBuffer,
    PrioritizedReplayBuffer,
)
from sb3_initsets.rainbow.policies import (
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
    RainbowNetwork,
    RainbowPolicy,
)

__all__ = ["RainbowDQN", "categorical_projection", "PLAIN_DQN"]

#: The component switches that make RainbowDQN plain DQN (``RainbowDQN(..., **PLAIN_DQN)``).
PLAIN_DQN: dict[str, Any] = dict(
    prioritized_replay=False,
    n_steps=1,
    double_q=False,
    dueling=False,
    distributional=False,
    noisy=False,
)

SelfRainbowDQN = TypeVar("SelfRainbowDQN", bound="RainbowDQN")

_PRIORITIZED_BUFFERS = (PrioritizedReplayBuffer, DictPrioritizedReplayBuffer)
# Settings RainbowDQN owns; they must not be set a second time in replay_buffer_kwargs
_OWNED_BUFFER_KWARGS = ("n_steps", "gamma", "prioritized", "alpha", "beta", "eps")
_ARCH_KWARGS = ("dueling", "distributional", "n_atoms", "v_min", "v_max", "noisy", "noisy_std")


def categorical_projection(
    next_probs: th.Tensor,
    rewards: th.Tensor,
    dones: th.Tensor,
    discounts: th.Tensor | float,
    support: th.Tensor,
    *,
    bounds: tuple[float, float] | None = None,
) -> th.Tensor:
    """Project ``r + discount * (1 - done) * z`` (with probabilities ``next_probs``) onto ``support``.

    Exact categorical projection (Bellemare et al., 2017, Algorithm 1): each shifted atom is
    clipped to ``[v_min, v_max]`` and its mass split between the two neighbouring atoms in
    proportion to closeness; an atom that lands exactly on a support point keeps all its mass.

    :param next_probs: probabilities over the support, shape ``(batch, n_atoms)``.
    :param rewards: (n-step) rewards, shape ``(batch, 1)``.
    :param dones: 1 where the episode terminated, shape ``(batch, 1)``.
    :param discounts: bootstrap discounts, shape ``(batch, 1)`` or a float.
    :param support: evenly spaced atoms ``v_min ... v_max``, shape ``(n_atoms,)``.
    :param bounds: ``(float(support[0]), float(support[-1]))`` if the caller has them already
        (saves reading two scalars out of the tensor on every call).
    :return: projected probabilities, shape ``(batch, n_atoms)``; rows sum to the input rows.

    Examples:
        >>> import torch as th
        >>> support = th.tensor([-1.0, 0.0, 1.0])
        >>> p = th.tensor([[0.2, 0.3, 0.5]])
        >>> categorical_projection(p, th.tensor([[0.5]]), th.tensor([[0.0]]), 1.0, support)
        tensor([[0.1000, 0.2500, 0.6500]])
    """
    batch_size, n_atoms = next_probs.shape
    v_min, v_max = bounds if bounds is not None else (float(support[0]), float(support[-1]))
    delta_z = (v_max - v_min) / (n_atoms - 1)
    target_z = rewards + (1.0 - dones) * discounts * support.unsqueeze(0)
    # clipping Tz to [v_min, v_max] is clipping b to [0, n_atoms - 1]
    b = ((target_z - v_min) / delta_z).clamp_(0, n_atoms - 1)
    lower = b.floor()
    # The upper neighbour is taken as lower + 1 even when b is integral: the lower atom's weight
    # (lower + 1) - b is then exactly 1 and the upper one's, b - lower, exactly 0 (a zero added
    # one slot to the right, into a padding slot past the last row), so each atom keeps all its
    # mass without a ceil/equality test; for non-integral b, lower + 1 is ceil(b) exactly.
    # With 0 <= b <= n_atoms - 1 both differences are exact (Sterbenz), so (lower + 1) - b is
    # 1 - (b - lower) to the bit.
    upper_fraction = b - lower
    lower_weight = next_probs * (1.0 - upper_fraction)
    upper_weight = next_probs * upper_fraction
    flat_lower = (lower.long() + _row_offsets(batch_size, n_atoms, next_probs.device)).view(-1)
    projected = th.zeros(batch_size * n_atoms + 1, dtype=next_probs.dtype, device=next_probs.device)
    projected.index_add_(0, flat_lower, lower_weight.view(-1))
    projected.index_add_(0, flat_lower + 1, upper_weight.view(-1))
    return projected[:-1].view(batch_size, n_atoms)


_ROW_OFFSETS: dict[tuple[int, int, th.device], th.Tensor] = {}


def _row_offsets(rows: int, width: int, device: th.device) -> th.Tensor:
    """``arange(rows)[:, None] * width`` (flat index of each row's first element), cached."""
    key = (rows, width, device)
    offsets = _ROW_OFFSETS.get(key)
    if offsets is None:
        if len(_ROW_OFFSETS) > 64:
            _ROW_OFFSETS.clear()
        offsets = _ROW_OFFSETS[key] = (th.arange(rows, device=device) * width).unsqueeze(1)
    return offsets


def _cat_obs(a: Any, b: Any) -> Any:
    """Stack two observation batches (tensors or dicts of tensors) along the batch axis."""
    if isinstance(a, dict):
        return {k: th.cat((a[k], b[k])) for k in a}
    return th.cat((a, b))


class RainbowDQN(OffPolicyAlgorithm):
    """Rainbow DQN (Hessel et al., 2018) with each of its six components switchable.

    ``prioritized_replay``, ``n_steps``, ``double_q``, ``dueling``, ``distributional`` and
    ``noisy`` turn the components on and off; with all off (``n_steps=1``) this is SB3's DQN:
    uniform replay, one-step Huber-loss targets from the max of the target network, epsilon-greedy.

    * Prioritized replay: proportional, sum-tree, exponent ``prioritized_replay_alpha``; the
      importance exponent anneals linearly from ``prioritized_replay_beta0`` to 1 over
      ``learn``; priorities are |TD error| or, when distributional, the KL loss.
    * n-step returns, truncated at terminations and timeouts (bootstrapping through timeouts).
    * Double-Q: the online network picks the next action, the target network evaluates it.
    * Dueling value/advantage streams; C51 with ``n_atoms`` atoms on ``[v_min, v_max]``.
    * Noisy nets: factorised Gaussian layers with ``sigma_0 = noisy_std``; the noise is
      resampled before every gradient step (online and target) and held while acting. With
      noisy layers epsilon-greedy defaults to 0.

    Dict observations (e.g. image + goal for a goal-conditioned option policy) use
    ``"MultiInputPolicy"``; prioritized n-step replay works with them. ``HerReplayBuffer`` is
    supported only with ``n_steps=1`` and ``prioritized_replay=False`` (see ``docs/rainbow.md``).

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a policy class.
    :param env: the environment (a Gymnasium env, a VecEnv or a registered id).
    :param learning_rate: learning rate or schedule (Table 3: 1e-4).
    :param buffer_size: replay capacity in transitions (Table 3: 3e5).
    :param learning_starts: transitions collected before learning (Table 3: 1024).
    :param batch_size: minibatch size.
    :param tau: target update coefficient (1 = hard copy every ``target_update_interval``).
    :param gamma: discount factor.
    :param train_freq: update every ``train_freq`` steps (or ``(n, "episode")``).
    :param gradient_steps: gradient steps per update (-1: as many as env steps collected).
    :param replay_buffer_class: ``None`` picks :class:`PrioritizedReplayBuffer` or
        :class:`DictPrioritizedReplayBuffer`; ``HerReplayBuffer`` or any other SB3 buffer only
        with ``n_steps=1`` and ``prioritized_replay=False``.
    :param replay_buffer_kwargs: extra buffer arguments (not those set here: n_steps, gamma,
        alpha, beta, eps, prioritized).
    :param optimize_memory_usage: not supported by the prioritized buffers (must be False).
    :param n_steps: length of the multi-step return (Rainbow: 3; 1 disables).
    :param target_update_interval: env steps between target updates (Rainbow: 8000).
    :param exploration_fraction: fraction of training over which epsilon is annealed.
    :param exploration_initial_eps: initial epsilon; ``None`` = 1.0, or 0.0 with noisy layers.
    :param exploration_final_eps: final epsilon; ``None`` = 0.05, or 0.0 with noisy layers.
    :param max_grad_norm: gradient clipping norm (``None``: no clipping).
    :param prioritized_replay: proportional prioritized replay (False: uniform).
    :param prioritized_replay_alpha: priority exponent alpha (0.5).
    :param prioritized_replay_beta0: importance-sampling exponent at the start (0.4), annealed
        linearly to 1 at the end of ``learn``.
    :param prioritized_replay_eps: added to every priority.
    :param double_q: double-Q targets.
    :param dueling: dueling network streams.
    :param distributional: C51 categorical value distribution.
    :param n_atoms: number of C51 atoms (51).
    :param v_min: smallest C51 atom (-10).
    :param v_max: largest C51 atom (10).
    :param noisy: factorised noisy linear layers in the head.
    :param noisy_std: ``sigma_0`` of the noisy layers (0.5).
    :param stats_window_size: episodes averaged in rollout logs.
    :param tensorboard_log: tensorboard log folder.
    :param policy_kwargs: policy arguments (``net_arch``, ``features_extractor_kwargs``, ...);
        the architecture flags above are set here, not in ``policy_kwargs``.
    :param verbose: 0 silent, 1 info, 2 debug.
    :param seed: random seed.
    :param device: torch device.
    :param _init_setup_model: build the networks and buffer now.
    :raises ValueError: on a bad setting (the message quotes it), an unknown policy name, or
        an architecture flag given twice.
    :raises TypeError: on a non-Discrete action space.
    :raises NotImplementedError: for ``HerReplayBuffer`` (or another non-prioritized buffer)
        combined with ``n_steps > 1`` or ``prioritized_replay=True``.

    Examples:
        >>> from sb3_initsets import RainbowDQN
        >>> model = RainbowDQN("MlpPolicy", "CartPole-v1", learning_starts=64, buffer_size=1000,
        ...                    policy_kwargs=dict(net_arch=[32]), seed=0)
        >>> model = model.learn(200)
        >>> action, _ = model.predict(model.env.reset(), deterministic=True)
        >>> action.shape
        (1,)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    exploration_schedule: Schedule
    beta_schedule: Schedule
    q_net: RainbowNetwork
    q_net_target: RainbowNetwork
    policy: RainbowPolicy

    def __init__(
        self,
        policy: str | type[RainbowPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 300_000,
        learning_starts: int = 1024,
        batch_size: int = 32,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 3,
        target_update_interval: int = 8000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float | None = None,
        exploration_final_eps: float | None = None,
        max_grad_norm: float | None = 10.0,
        *,
        prioritized_replay: bool = True,
        prioritized_replay_alpha: float = 0.5,
        prioritized_replay_beta0: float = 0.4,
        prioritized_replay_eps: float = 1e-6,
        double_q: bool = True,
        dueling: bool = True,
        distributional: bool = True,
        n_atoms: int = 51,
        v_min: float = -10.0,
        v_max: float = 10.0,
        noisy: bool = True,
        noisy_std: float = 0.5,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if not isinstance(n_steps, (int, np.integer)) or isinstance(n_steps, bool) or n_steps < 1:
            raise ValueError(f"RainbowDQN n_steps must be an integer >= 1, got {n_steps!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"RainbowDQN gamma must be in [0, 1], got {gamma!r}")
        if not prioritized_replay_alpha >= 0.0:
            raise ValueError(
                f"prioritized_replay_alpha must be >= 0, got {prioritized_replay_alpha!r}"
            )
        if not 0.0 <= prioritized_replay_beta0 <= 1.0:
            raise ValueError(
                f"prioritized_replay_beta0 must be in [0, 1], got {prioritized_replay_beta0!r}"
            )
        if not prioritized_replay_eps > 0.0:
            raise ValueError(f"prioritized_replay_eps must be > 0, got {prioritized_replay_eps!r}")
        if not isinstance(target_update_interval, int) or target_update_interval < 1:
            raise ValueError(
                f"target_update_interval must be an integer >= 1, got {target_update_interval!r}"
            )
        if distributional and (not isinstance(n_atoms, int) or n_atoms < 2):
            raise ValueError(f"n_atoms must be an integer >= 2, got {n_atoms!r}")
        if distributional and not v_min < v_max:
            raise ValueError(f"v_min must be < v_max, got v_min={v_min!r}, v_max={v_max!r}")
        if exploration_initial_eps is None:
            exploration_initial_eps = 0.0 if noisy else 1.0
        if exploration_final_eps is None:
            exploration_final_eps = 0.0 if noisy else 0.05
        for name, eps in (
            ("exploration_initial_eps", exploration_initial_eps),
            ("exploration_final_eps", exploration_final_eps),
        ):
            if not 0.0 <= eps <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {eps!r}")

        arch = dict(
            dueling=dueling,
            distributional=distributional,
            n_atoms=n_atoms,
            v_min=float(v_min),
            v_max=float(v_max),
            noisy=noisy,
            noisy_std=float(noisy_std),
        )
        policy_kwargs = dict(policy_kwargs or {})
        given_twice = sorted(
            k for k in _ARCH_KWARGS if k in policy_kwargs and policy_kwargs[k] != arch[k]
        )
        if given_twice:
            raise ValueError(
                f"Set {', '.join(given_twice)} as RainbowDQN arguments, not in policy_kwargs "
                f"(got policy_kwargs={policy_kwargs})"
            )
        policy_kwargs.update(arch)
        # Fused Adam (one kernel for all parameter tensors) when the user did not pick an
        # optimizer: with noisy layers there are twice as many tensors as in a plain DQN head.
        use_fused_adam = (
            "optimizer_class" not in policy_kwargs and "optimizer_kwargs" not in policy_kwargs
        )

        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=None,  # checked below, with a TypeError
            support_multi_env=True,
        )
        if env is not None and not isinstance(self.action_space, spaces.Discrete):
            raise TypeError(f"RainbowDQN requires a Discrete action space, got {self.action_space}")
        if use_fused_adam and self.device.type in ("cpu", "cuda"):
            self.policy_kwargs["optimizer_kwargs"] = {"fused": True}

        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_fraction = exploration_fraction
        self.target_update_interval = target_update_interval
        self.max_grad_norm = max_grad_norm
        self.prioritized_replay = prioritized_replay
        self.prioritized_replay_alpha = prioritized_replay_alpha
        self.prioritized_replay_beta0 = prioritized_replay_beta0
        self.prioritized_replay_eps = prioritized_replay_eps
        self.double_q = double_q
        self.dueling = dueling
        self.distributional = distributional
        self.n_atoms = n_atoms
        self.v_min = float(v_min)
        self.v_max = float(v_max)
        self.noisy = noisy
        self.noisy_std = float(noisy_std)
        # For updating the target network with multiple envs
        self._n_calls = 0
        # "epsilon" of epsilon-greedy
        self.exploration_rate = 0.0

        if _init_setup_model:
            self._setup_model()

    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        if policy_name in self.policy_aliases:
            return self.policy_aliases[policy_name]
        close = difflib.get_close_matches(policy_name, list(self.policy_aliases), n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ValueError(
            f"Unknown RainbowDQN policy {policy_name!r}; expected one of {sorted(self.policy_aliases)}.{hint}"
        )

    # -- setup --------------------------------------------------------------------------------

    def _make_replay_buffer(self) -> ReplayBuffer:
        """Pick and build the replay buffer (our prioritized n-step buffers by default)."""
        is_dict = isinstance(self.observation_space, spaces.Dict)
        if self.replay_buffer_class is None:
            self.replay_buffer_class = (
                DictPrioritizedReplayBuffer if is_dict else PrioritizedReplayBuffer
            )
        buffer_class = self.replay_buffer_class
        kwargs = dict(self.replay_buffer_kwargs)

        if issubclass(buffer_class, _PRIORITIZED_BUFFERS):
            owned = sorted(k for k in _OWNED_BUFFER_KWARGS if k in kwargs)
            if owned:
                raise ValueError(
                    f"Set {', '.join(owned)} through RainbowDQN (n_steps, gamma, prioritized_replay, "
                    "prioritized_replay_alpha/_beta0/_eps), not replay_buffer_kwargs; "
                    f"got replay_buffer_kwargs={self.replay_buffer_kwargs}"
                )
            kwargs.update(
                n_steps=self.n_steps,
                gamma=self.gamma,
                prioritized=self.prioritized_replay,
                alpha=self.prioritized_replay_alpha,
                beta=self.prioritized_replay_beta0,
                eps=self.prioritized_replay_eps,
            )
        else:
            if self.n_steps > 1 or self.prioritized_replay:
                if issubclass(buffer_class, HerReplayBuffer):
                    reason = (
                        "HER relabels desired goals when a batch is sampled, so an n-step window "
                        "would need every reward recomputed and cut where the new goal is reached, "
                        "and a stored priority would describe the original goal, not the relabelled one"
                    )
                else:
                    reason = (
                        f"{buffer_class.__name__} computes neither n-step returns nor priorities"
                    )
                raise NotImplementedError(
                    f"RainbowDQN supports replay_buffer_class={buffer_class.__name__} only with "
                    f"n_steps=1 and prioritized_replay=False (got n_steps={self.n_steps}, "
                    f"prioritized_replay={self.prioritized_replay}): {reason}. Pass n_steps=1, "
                    "prioritized_replay=False, or leave replay_buffer_class=None to use "
                    "DictPrioritizedReplayBuffer / PrioritizedReplayBuffer."
                )
            if issubclass(buffer_class, HerReplayBuffer):
                if self.env is None:
                    raise ValueError(
                        "RainbowDQN needs an environment to build a HerReplayBuffer, got env=None"
                    )
                kwargs["env"] = self.env
        return buffer_class(
            self.buffer_size,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_envs=self.n_envs,
            optimize_memory_usage=self.optimize_memory_usage,
            **kwargs,
        )

    def _setup_model(self) -> None:
        # OffPolicyAlgorithm._setup_model, except that the replay buffer is chosen here: SB3's
        # would refuse n-step Dict replay and warn that n_steps is ignored by custom buffers.
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if self.replay_buffer is None:
            self.replay_buffer = self._make_replay_buffer()
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            **self.policy_kwargs,
        )
        self.policy = self.policy.to(self.device)
        self._convert_train_freq()
        # foreach gradient clipping: one call per group of tensors instead of one per tensor
        self._clip_foreach = self.device.type in ("cpu", "cuda")

        self._create_aliases()
        # Copy running stats, see https://github.com/DLR-RM/stable-baselines3/issues/996
        self.batch_norm_stats = get_parameters_by_name(self.q_net, ["running_"])
        self.batch_norm_stats_target = get_parameters_by_name(self.q_net_target, ["running_"])
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        self.beta_schedule = LinearSchedule(self.prioritized_replay_beta0, 1.0, 1.0)
        if self.n_envs > 1 and self.n_envs > self.target_update_interval:
            warnings.warn(
                "The number of environments used is greater than the target network "
                f"update interval ({self.n_envs} > {self.target_update_interval}), "
                "therefore the target network will be updated after each call to env.step() "
                f"which corresponds to {self.n_envs} steps.",
                stacklevel=2,
            )

    def _create_aliases(self) -> None:
        self.q_net = self.policy.q_net
        self.q_net_target = self.policy.q_net_target
        # the tensors the optimizer updates, listed once (clipping walks them every step)
        self._online_parameters = list(self.q_net.parameters())

    # -- training -----------------------------------------------------------------------------

    def _on_step(self) -> None:
        """Update the target network and the exploration rate (called after every env step)."""
        self._n_calls += 1
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def train(self, gradient_steps: int, batch_size: int = 32) -> None:
        self.policy.set_training_mode(True)
        optimizer = self.policy.optimizer
        self._update_learning_rate(optimizer)
        replay_buffer = self.replay_buffer
        assert replay_buffer is not None
        prioritized_buffer = isinstance(replay_buffer, _PRIORITIZED_BUFFERS)
        update_priorities = prioritized_buffer and self.prioritized_replay
        beta = self.beta_schedule(self._current_progress_remaining)
        q_net, q_net_target = self.q_net, self.q_net_target
        n_actions = q_net.n_actions
        support = q_net_target.support
        bounds = (float(support[0]), float(support[-1])) if self.distributional else None
        # zero_grad() is "set every optimised tensor's .grad to None"; done here without its
        # per-call bookkeeping, unless the optimizer brings its own zero_grad
        zero_grad = type(optimizer).zero_grad is not th.optim.Optimizer.zero_grad
        optimized = [p for group in optimizer.param_groups for p in group["params"]]
        optimizer_step = FusedAdamStep(optimizer).step

        losses = []
        for _ in range(gradient_steps):
            if self.noisy:
                self.policy.reset_noise()
            if prioritized_buffer:
                data = replay_buffer.sample(batch_size, env=self._vec_normalize_env, beta=beta)  # type: ignore[call-arg]
            else:
                data = replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = data.discounts if data.discounts is not None else self.gamma
            actions = data.actions.reshape(-1)
            if actions.dtype != th.long:
                actions = actions.long()
            n_batch = actions.shape[0]
            # out[i, a_i] is row i * A + a_i of out flattened over (batch, action): one
            # index_select (and one backward node) instead of advanced indexing
            row_offsets = _row_offsets(n_batch, n_actions, actions.device).view(-1)

            if self.double_q:
                # one online forward for s and s' together (same noise draw): rows of s' carry
                # no loss, so they cost no gradient, and the op count of a forward is saved
                both = q_net(_cat_obs(data.observations, data.next_observations))
                current = both.flatten(0, 1).index_select(0, actions + row_offsets)
            else:
                current = (
                    q_net(data.observations).flatten(0, 1).index_select(0, actions + row_offsets)
                )
            with th.no_grad():
                target_out = q_net_target(data.next_observations)
                if self.double_q:
                    # the online net picks the next action, the target net evaluates it
                    next_actions = q_net.to_q_values(both[n_batch:]).argmax(dim=1)
                else:
                    next_actions = q_net_target.to_q_values(target_out).argmax(dim=1)
                next_out = target_out.flatten(0, 1).index_select(0, next_actions + row_offsets)
                if self.distributional:
                    target = categorical_projection(
                        F.softmax(next_out, dim=-1),
                        data.rewards,
                        data.dones,
                        discounts,
                        support,
                        bounds=bounds,
                    )
                else:
                    next_q = next_out.reshape(-1, 1)
                    target = data.rewards + (1.0 - data.dones) * discounts * next_q

            if self.distributional:
                log_probs = F.log_softmax(current, dim=-1)
                # KL(target || current); its gradient is the cross-entropy's, and it is the
                # priority Rainbow uses (Hessel et al., Sec. "Prioritized replay")
                per_sample = (th.special.xlogy(target, target) - target * log_probs).sum(dim=-1)
                priorities = per_sample.detach()
            else:
                current_q = current.reshape(-1, 1)
                per_sample = F.smooth_l1_loss(current_q, target, reduction="none").reshape(-1)
                priorities = (current_q - target).detach().abs().reshape(-1)

            weights = getattr(data, "weights", None)
            loss = (per_sample * weights).mean() if weights is not None else per_sample.mean()
            losses.append(loss.detach())

            if zero_grad:
                optimizer.zero_grad()
            else:
                for p in optimized:
                    p.grad = None
            loss.backward()
            if self.max_grad_norm is not None:
                th.nn.utils.clip_grad_norm_(
                    self._online_parameters, self.max_grad_norm, foreach=self._clip_foreach or None
                )
            optimizer_step()

            if update_priorities:
                replay_buffer.update_priorities(data.indices, priorities.cpu().numpy())  # type: ignore[union-attr]

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(th.stack(losses).mean()) if losses else float("nan"))
        if self.prioritized_replay:
            self.logger.record("train/prioritized_beta", beta)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Epsilon-greedy action (greedy and noise-free when ``deterministic``).

        :param observation: observation or batch of observations.
        :param state: unused (no recurrent policies).
        :param episode_start: unused.
        :param deterministic: greedy w.r.t. the mean network; otherwise epsilon-greedy and, with
            noisy layers, greedy w.r.t. the current noisy network.
        :return: actions and ``state``.
        """
        if not deterministic and np.random.rand() < self.exploration_rate:  # noqa: NPY002  (SB3 seeds the global RNG)
            if self.policy.is_vectorized_observation(observation):
                if isinstance(observation, dict):
                    n_batch = observation[next(iter(observation.keys()))].shape[0]
                else:
                    n_batch = observation.shape[0]
                action = np.array([self.action_space.sample() for _ in range(n_batch)])
            else:
                action = np.array(self.action_space.sample())
        else:
            action, state = self.policy.predict(observation, state, episode_start, deterministic)
        return action, state

    def learn(
        self: SelfRainbowDQN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "RainbowDQN",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRainbowDQN:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "q_net", "q_net_target", "_online_parameters"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []
