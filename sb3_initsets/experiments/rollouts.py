"""Batched option rollouts: many (start state, option) pairs stepped in lockstep.

Every live rollout's observation goes through one policy call per step (one network forward for
the whole batch), which is what makes an Algorithm-1 sweep over |S0| x |O| pairs fast.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from gym_options.domain import OptionsDomain, find_domain
from gym_options.wrappers import FixedSampler, OptionExecution

__all__ = ["Trajectory", "BatchRollouts"]

#: maps a batch of HER-style observations ``{key: [N, ...]}`` to N actions.
ActFn = Callable[[dict[str, np.ndarray]], np.ndarray]


@dataclass
class Trajectory:
    """One option rollout: observations ``[T+1, ...]`` per key, actions ``[T]``, outcome."""

    start_state: int
    option: int
    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    success: bool
    keys: list[Any]
    terminated: bool = False

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def dones(self) -> np.ndarray:
        """True on the last transition when it ended the rollout by termination (not by H)."""
        d = np.zeros(len(self.actions), dtype=bool)
        if len(d) and self.terminated:
            d[-1] = True
        return d


class BatchRollouts:
    """Runs option rollouts from chosen start states on a pool of copies of one options domain.

    Args:
        make_domain: builds a fresh options domain (e.g. ``lambda: gym.make(id).unwrapped``).
        n_envs: pool size; pairs beyond it run in successive chunks. ``n_envs=1`` is the
            sequential baseline (one policy call per step per rollout).
    """

    def __init__(self, make_domain: Callable[[], gym.Env], n_envs: int) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.views = [OptionExecution(make_domain(), sampler=FixedSampler()) for _ in range(n_envs)]
        self.domains: list[OptionsDomain] = [find_domain(v) for v in self.views]
        self.observation_space = self.views[0].observation_space

    @property
    def domain(self) -> OptionsDomain:
        return self.domains[0]

    def start_observations(self, pairs: Sequence[tuple[int, int]]) -> dict[str, np.ndarray]:
        """Observations at the start of each pair's rollout (what an initiation decision sees)."""
        out: dict[str, list[np.ndarray]] = {k: [] for k in self.observation_space.spaces}
        view = self.views[0]
        for s0, o in pairs:
            obs, _ = view.reset(options={"option": o, "start_state": s0})
            for k, v in obs.items():
                out[k].append(v)
        return {k: np.stack(v) for k, v in out.items()}

    def start_keys(self, pairs: Sequence[tuple[int, int]]) -> list[Any]:
        keys = []
        for s0, o in pairs:
            self.views[0].reset(options={"option": o, "start_state": s0})
            keys.append(self.domains[0].state_key())
        return keys

    def run(self, pairs: Sequence[tuple[int, int]], act: ActFn) -> list[Trajectory]:
        """Roll out every ``(start_state, option)`` pair to termination or its horizon."""
        trajs: list[Trajectory] = []
        n = len(self.views)
        for lo in range(0, len(pairs), n):
            trajs.extend(self._run_chunk(pairs[lo : lo + n], act))
        return trajs

    def _run_chunk(self, pairs: Sequence[tuple[int, int]], act: ActFn) -> list[Trajectory]:
        m = len(pairs)
        views, domains = self.views[:m], self.domains[:m]
        H = max(domains[0].options[o].horizon for _, o in pairs)
        space = self.observation_space.spaces
        obs_buf = {k: np.zeros((m, H + 1, *sp.shape), dtype=sp.dtype) for k, sp in space.items()}
        act_shape = views[0].action_space.shape
        actions = np.zeros((m, H, *act_shape), dtype=views[0].action_space.dtype)
        rewards = np.zeros((m, H), dtype=np.float32)
        length = np.zeros(m, dtype=np.int64)
        success = np.zeros(m, dtype=bool)
        terminated = np.zeros(m, dtype=bool)
        keys: list[list[Any]] = [[] for _ in range(m)]
        for i, (v, d, (s0, o)) in enumerate(zip(views, domains, pairs)):
            obs, _ = v.reset(options={"option": o, "start_state": s0})
            for k in space:
                obs_buf[k][i, 0] = obs[k]
            keys[i].append(d.state_key())
        live = np.arange(m)
        t = 0
        while live.size:
            batch = {k: obs_buf[k][live, t] for k in space}
            a = np.asarray(act(batch))
            still = []
            for j, i in enumerate(live):
                obs, r, term, trunc, info = views[i].step(a[j])
                for k in space:
                    obs_buf[k][i, t + 1] = obs[k]
                actions[i, t] = a[j]
                rewards[i, t] = r
                keys[i].append(domains[i].state_key())
                if term or trunc:
                    length[i] = t + 1
                    success[i] = info["is_success"]
                    terminated[i] = term
                else:
                    still.append(i)
            live = np.asarray(still, dtype=np.int64)
            t += 1
        return [
            Trajectory(
                start_state=s0,
                option=o,
                observations={k: obs_buf[k][i, : length[i] + 1].copy() for k in space},
                actions=actions[i, : length[i]].copy(),
                rewards=rewards[i, : length[i]].copy(),
                success=bool(success[i]),
                keys=keys[i],
                terminated=bool(terminated[i]),
            )
            for i, (s0, o) in enumerate(pairs)
        ]
