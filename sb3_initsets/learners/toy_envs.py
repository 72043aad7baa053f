"""Tiny options domains for tests, docs and smoke-training (exact answers, fast steps).

Description:
    ``SlipperyChainEnv``: a 1-D chain of ``n_states`` cells; cell 0 is a pit (the rollout
    fails there), the agent starts in cells 1..n-1 and moves left (0) or right (1); with
    probability ``slip`` it moves the other way. Moving right from the last cell stays put.
    Option success probabilities under any fixed policy are computed exactly by
    :meth:`SlipperyChainEnv.success_probabilities` (a linear solve), so learned initiation
    values can be checked against the truth.

    ``PointMassEnv``: a point in ``[-1, 1]^dim`` moved by ``step_size * action``
    (continuous actions, for TD3/SAC), with one option per corner (``dim=2``) or end
    (``dim=1``).

Action Space:
    Chain: ``Discrete(2)`` (0 left, 1 right). Point mass: ``Box(-1, 1, (dim,), float32)``.

Observation:
    Chain: one-hot ``Box(0, 1, (n_states,), float32)``. Point mass: the position,
    ``Box(-1, 1, (dim,), float32)``.

Goals:
    Chain: ``cell / (n_states - 1)`` in ``Box(0, 1, (1,))``, reached on that cell.
    Point mass: positions; reached within ``goal_tolerance`` (Euclidean).

Options:
    Chain (H = ``horizon``, default 100): ``reach_end`` (the last cell) and ``reach_middle``
    (cell ``n_states // 2``). Point mass (H = 30): ``corner_{i}`` at ``+-0.8`` per axis.

Start states S0:
    Chain: cells 1..n-1. Point mass: a ``5 ** dim`` grid over ``[-0.8, 0.8]^dim``.

Rewards / Termination:
    The domains have no task reward and never terminate by themselves; the chain reports
    ``failed()`` in the pit. The option views (:func:`make_chain`, :func:`make_point_mass`
    wrap in :class:`~gym_options.wrappers.OptionExecution`) add success and the horizon.

Registered Configurations:
    ``InitSet-ToyChain-v0`` and ``InitSet-ToyPointMass-v0`` (registered when this module is
    imported; ``gym.make("sb3_initsets.learners.toy_envs:InitSet-ToyChain-v0")`` imports it),
    both returning the option-execution view, like every ``InitSet-*`` id.

Snapshots hold the position only: the chain's slip draws come from the env's ``np_random``,
which a restore deliberately does not rewind (so repeated rollouts from one start state are
independent, as the Monte Carlo ground truth needs).

Examples:
    >>> env = make_chain(n_states=6, slip=0.2)
    >>> obs, info = env.reset(seed=0, options={"option": "reach_end", "start_state": 0})
    >>> obs["observation"].argmax(), env.unwrapped.success_probabilities()[0, 1].round(3)
    (1, 0.751)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import register, registry

from gym_options.domain import OptionsDomain
from gym_options.options import Option
from gym_options.registration import VIEW_REGISTRATION, ViewCreator
from gym_options.snapshots.base import Snapshot

__all__ = [
    "SlipperyChainEnv",
    "PointMassEnv",
    "make_chain",
    "make_point_mass",
    "TOY_ENV_IDS",
    "ChainIVFErrors",
    "chain_ivf_errors",
]

TOY_ENV_IDS = ("InitSet-ToyChain-v0", "InitSet-ToyPointMass-v0")


class SlipperyChainEnv(gym.Env, OptionsDomain):
    metadata = {"render_modes": []}

    def __init__(self, *, n_states: int = 8, slip: float = 0.2, horizon: int = 100) -> None:
        if (
            isinstance(n_states, bool)
            or not isinstance(n_states, (int, np.integer))
            or n_states < 3
        ):
            raise ValueError(f"n_states must be an int >= 3, got {n_states!r}")
        if not 0.0 <= slip < 0.5:
            raise ValueError(f"slip must be in [0, 0.5), got {slip}")
        self.n_states, self.slip = int(n_states), float(slip)
        self.observation_space = spaces.Box(0.0, 1.0, (self.n_states,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.goal_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.snapshot_domain = f"SlipperyChain(n_states={self.n_states}, slip={self.slip})"
        last, mid = self.n_states - 1, self.n_states // 2
        self.options = [
            Option("reach_end", goal=[1.0], horizon=horizon, info={"cell": last}),
            Option("reach_middle", goal=[mid / last], horizon=horizon, info={"cell": mid}),
        ]
        self.start_states = [
            Snapshot(self.snapshot_domain, s, label=f"cell {s}") for s in range(1, self.n_states)
        ]
        self.pos = 1

    # -- contract --------------------------------------------------------------------------
    def achieved_goal(self) -> np.ndarray:
        return np.array([self.pos / (self.n_states - 1)], np.float32)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        d = np.abs(np.asarray(achieved) - np.asarray(desired))
        return np.all(d < 0.5 / (self.n_states - 1), axis=-1)

    def failed(self) -> bool:
        return self.pos == 0

    def state_key(self) -> int:
        return int(self.pos)

    def _capture(self) -> int:
        return int(self.pos)

    def _restore(self, state: int) -> None:
        if not 1 <= int(state) < self.n_states:
            raise ValueError(f"chain cell must be in 1..{self.n_states - 1}, got {state!r}")
        self.pos = int(state)

    # -- gymnasium -------------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        o = np.zeros(self.n_states, np.float32)
        o[self.pos] = 1.0
        return o

    def observation(self) -> np.ndarray:
        return self._obs()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        idx = self._reset_to_start_state(options)
        return self._obs(), {"start_state": idx}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (left) or 1 (right), got {action!r}")
        move = 1 if int(action) == 1 else -1
        if self.np_random.random() < self.slip:
            move = -move
        if self.pos > 0:  # the pit is absorbing
            self.pos = min(self.pos + move, self.n_states - 1)
        return self._obs(), 0.0, False, False, {}

    # -- ground truth ----------------------------------------------------------------------
    def toward_goal_policy(self, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The fixed option policy: step toward the goal cell (vectorised over a batch)."""
        pos = np.asarray(obs).reshape(-1, self.n_states).argmax(1)
        cell = np.rint(np.asarray(goal).reshape(-1) * (self.n_states - 1)).astype(np.int64)
        return (pos < cell).astype(np.int64)

    def success_probabilities(
        self,
        policy: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        gamma: float = 1.0,
    ) -> np.ndarray:
        """Exact V^pi(s, g_o) = E[gamma^(T-1) 1{success}] for every option and cell, ``[O, n]``.

        Rollouts are treated as unbounded (the horizon cut-off bootstraps, as the IVF does).
        Pit and goal cells get 0 and 1. ``policy`` defaults to :meth:`toward_goal_policy`.
        """
        policy = policy or self.toward_goal_policy
        n = self.n_states
        eye = np.eye(n, dtype=np.float32)
        out = np.zeros((len(self.options), n))
        for k, opt in enumerate(self.options):
            goal_cell = int(opt.info["cell"])
            acts = policy(eye, np.repeat(opt.goal[None], n, 0))
            A, b = np.eye(n), np.zeros(n)
            for s in range(1, n):
                if s == goal_cell:
                    continue
                move = 1 if acts[s] == 1 else -1
                for m, p in ((move, 1.0 - self.slip), (-move, self.slip)):
                    s2 = min(s + m, n - 1)
                    if s2 == goal_cell:
                        b[s] += p
                    elif s2 != 0:
                        A[s, s2] -= gamma * p
            v = np.linalg.solve(A, b)
            v[goal_cell] = 1.0
            out[k] = v
        return out


class PointMassEnv(gym.Env, OptionsDomain):
    metadata = {"render_modes": []}

    def __init__(
        self,
        *,
        dim: int = 2,
        step_size: float = 0.1,
        goal_tolerance: float = 0.15,
        horizon: int = 30,
    ) -> None:
        if dim not in (1, 2):
            raise ValueError(f"dim must be 1 or 2, got {dim!r}")
        if step_size <= 0 or goal_tolerance <= 0:
            raise ValueError(
                f"step_size and goal_tolerance must be > 0, got {step_size} and {goal_tolerance}"
            )
        self.dim, self.step_size, self.goal_tolerance = (
            int(dim),
            float(step_size),
            float(goal_tolerance),
        )
        box = spaces.Box(-1.0, 1.0, (self.dim,), np.float32)
        self.observation_space, self.action_space, self.goal_space = box, box, box
        self.snapshot_domain = f"PointMass(dim={self.dim})"
        corners = (
            np.array(np.meshgrid(*[[-0.8, 0.8]] * self.dim, indexing="ij")).reshape(self.dim, -1).T
        )
        self.options = [
            Option(f"corner_{i}", goal=c, horizon=horizon) for i, c in enumerate(corners)
        ]
        grid = np.array(np.meshgrid(*[np.linspace(-0.8, 0.8, 5)] * self.dim, indexing="ij"))
        grid = grid.reshape(self.dim, -1).T.astype(np.float32)
        self.start_states = [
            Snapshot(self.snapshot_domain, p.copy(), label=str(np.round(p, 2).tolist()))
            for p in grid
        ]
        self.pos = np.zeros(self.dim, np.float32)

    def achieved_goal(self) -> np.ndarray:
        return self.pos.copy()

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        d = np.asarray(achieved, np.float32) - np.asarray(desired, np.float32)
        return np.linalg.norm(d, axis=-1) < self.goal_tolerance

    def _capture(self) -> np.ndarray:
        return self.pos.copy()

    def _restore(self, state: np.ndarray) -> None:
        s = np.asarray(state, np.float32)
        if s.shape != (self.dim,):
            raise ValueError(f"point-mass state must have shape ({self.dim},), got {s.shape}")
        self.pos = np.clip(s, -1.0, 1.0).astype(np.float32)

    def observation(self) -> np.ndarray:
        return self.pos.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        idx = self._reset_to_start_state(options)
        return self.pos.copy(), {"start_state": idx}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, np.float32).reshape(self.dim), -1.0, 1.0)
        self.pos = np.clip(self.pos + self.step_size * a, -1.0, 1.0).astype(np.float32)
        return self.pos.copy(), 0.0, False, False, {}


def make_chain(**kwargs: Any) -> gym.Env:
    """``gym.make("InitSet-ToyChain-v0", **kwargs)``: the chain's option-execution view."""
    return gym.make(TOY_ENV_IDS[0], **kwargs)


def make_point_mass(**kwargs: Any) -> gym.Env:
    """``gym.make("InitSet-ToyPointMass-v0", **kwargs)`` (uniform option/start sampling)."""
    return gym.make(TOY_ENV_IDS[1], **kwargs)


@dataclass
class ChainIVFErrors:
    """|error| of three value estimates against the exact ``V^pi``, one entry per (option, start
    cell) pair of the chain (cells other than the pit and the option's goal, option-major)."""

    learned: np.ndarray
    """The IVF that :class:`~sb3_initsets.IVFCallback` learned."""
    constant: np.ndarray
    """A constant that knows the true mean of ``V^pi`` per option."""
    untrained: np.ndarray
    """A freshly initialised IVF (same seed)."""


def chain_ivf_errors(
    seed: int = 0,
    steps: int = 2000,
    ivf_kwargs: dict[str, Any] | None = None,
    **callback_kwargs: Any,
) -> ChainIVFErrors:
    """Train an :class:`~sb3_initsets.IVFCallback` next to SB3's DQN on the slippery chain and
    compare its IVF with the exact success probabilities of the model's greedy policy.

    DQN never trains (``learning_starts`` beyond the run): it acts uniformly at random and its
    greedy policy, the one the callback's IVF evaluates (``bootstrap="policy"``), stays fixed,
    so :meth:`SlipperyChainEnv.success_probabilities` gives the IVF's target exactly. The chain
    has 7 cells, slip 0.2 and horizon 30. ``ivf_kwargs`` update the IVF's settings (a (64,)
    network, gamma 0.99, learning rate 3e-3, tau 0.05, batches of 64, seeded with ``seed`` like
    the model) and ``callback_kwargs`` the callback's (``train_freq=1, gradient_steps=2``).
    Used by ``tests/sb3_initsets/test_ivf_callback_learns.py`` and
    ``scripts/calibrate_ivf_callback.py``.
    """
    from stable_baselines3 import DQN

    from sb3_initsets.callbacks import IVFCallback
    from sb3_initsets.learners.ivf import IVF

    n_states = 7
    defaults = {"net_arch": (64,), "gamma": 0.99, "learning_rate": 3e-3, "tau": 0.05}
    ivf_kwargs = {**defaults, "batch_size": 64, "seed": seed, **(ivf_kwargs or {})}
    gamma = ivf_kwargs["gamma"]
    env = make_chain(n_states=n_states, slip=0.2, horizon=30)
    model = DQN(
        "MultiInputPolicy",
        env,
        policy_kwargs={"net_arch": [32]},
        learning_starts=10**9,
        buffer_size=5000,
        seed=seed,
    )
    cb = IVFCallback(
        ivf_kwargs=ivf_kwargs, **{"train_freq": 1, "gradient_steps": 2, **callback_kwargs}
    )
    model.learn(steps, callback=cb)
    dom: SlipperyChainEnv = env.unwrapped

    def states(onehot: np.ndarray) -> dict[str, np.ndarray]:
        cell = onehot.argmax(1)
        goal = (cell / (n_states - 1)).astype(np.float32)[:, None]
        return {"observation": onehot, "achieved_goal": goal}

    def policy(onehot: np.ndarray, goals: np.ndarray) -> np.ndarray:  # the model's greedy one
        return cb.greedy_policy(states(onehot), np.asarray(goals, np.float32)).cpu().numpy()

    truth = dom.success_probabilities(policy=policy, gamma=gamma)
    eye = np.eye(n_states, dtype=np.float32)

    def errors(ivf: Any) -> tuple[np.ndarray, np.ndarray]:
        err, const = [], []
        for k, option in enumerate(dom.options):
            starts = [s for s in range(1, n_states) if s != option.info["cell"]]
            goals = np.repeat(option.goal[None], len(starts), 0).astype(np.float32)
            v = ivf.value(states(eye[starts]), goals, policy=cb.greedy_policy)
            err.append(np.abs(v - truth[k, starts]))
            const.append(np.abs(truth[k, starts].mean() - truth[k, starts]))
        return np.concatenate(err), np.concatenate(const)

    learned, constant = errors(cb.ivf)
    untrained = IVF(cb.ivf.observation_space, cb.ivf.goal_space, cb.ivf.action_space, seed=seed)
    return ChainIVFErrors(learned, constant, errors(untrained)[0])


# gym.make returns the option-execution view (view settings pass through, see
# gym_options.registration); the point mass samples options and start states uniformly.
chain_view = ViewCreator("sb3_initsets.learners.toy_envs:SlipperyChainEnv")
point_mass_view = ViewCreator("sb3_initsets.learners.toy_envs:PointMassEnv")
if TOY_ENV_IDS[0] not in registry:
    register(
        TOY_ENV_IDS[0], entry_point="sb3_initsets.learners.toy_envs:chain_view", **VIEW_REGISTRATION
    )
if TOY_ENV_IDS[1] not in registry:
    register(
        TOY_ENV_IDS[1],
        entry_point="sb3_initsets.learners.toy_envs:point_mass_view",
        kwargs={"sampler": "uniform"},
        **VIEW_REGISTRATION,
    )
