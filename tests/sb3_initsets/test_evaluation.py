"""Monte Carlo success per start state against the FourRooms shortest-path ground truth."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import gym_options  # noqa: F401 - registers InitSet-*
from gym_options.domains.four_rooms import SIZE
from sb3_initsets.evaluation import start_state_success, start_state_values, value_error
from sb3_initsets.learners.ivf import IVF


class ShortestPath:
    """SB3-style ``predict`` on batched Dict observations: BFS actions toward desired_goal."""

    def __init__(self, domain) -> None:
        self.domain = domain
        self.dist = {o.info["cell"]: domain.distances_to(o.info["cell"]) for o in domain.options}

    def predict(self, obs, deterministic=True):
        xyd = np.rint(obs["observation"] * [SIZE - 1, SIZE - 1, 3]).astype(np.int64)
        cells = np.rint(obs["desired_goal"] * (SIZE - 1)).astype(np.int64)
        out = np.empty(len(xyd), np.int64)
        for i, (c, s) in enumerate(zip(map(tuple, cells), xyd)):
            out[i] = self.domain.greedy_actions(self.dist[c], s[None])[0]
        return out, None


def test_success_matches_shortest_path_distances() -> None:
    H = 10
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=H)
    d = env.unwrapped
    success = start_state_success(ShortestPath(d), env, start_states=np.arange(0, 260, 13))
    cells = [d.start_states[i].state.agent_pos for i in range(0, 260, 13)]
    truth = np.array(
        [[d.distances_to(o.info["cell"])[x, y, 0] <= H for x, y in cells] for o in d.options]
    )
    assert success.shape == (4, 20)
    np.testing.assert_array_equal(success, truth)
    assert 0 < success.mean() < 1


def test_values_shape_and_error() -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    state = spaces.Dict({k: env.observation_space[k] for k in ("observation", "achieved_goal")})
    ivf = IVF(state, env.observation_space["desired_goal"], env.action_space, seed=0)
    v = start_state_values(ivf, env, start_states=[0, 5, 9])
    assert v.shape == (4, 3) and np.all((v >= 0) & (v <= 1))
    assert value_error(np.ones((2, 2)), np.zeros((2, 2))) == 1.0
    with pytest.raises(
        ValueError, match=re.escape("start_states must index S0 (0..259), got [300]")
    ):
        start_state_values(ivf, env, start_states=[300])


def test_success_auc_against_a_pairwise_count() -> None:
    from sb3_initsets.evaluation import success_auc

    # successes 0.9, 0.4 x failures 0.1, 0.4, 0.6, 0.05: 0.9 beats all 4, 0.4 beats 2, ties 1
    v, y = np.array([[0.9, 0.1, 0.4], [0.4, 0.6, 0.05]]), np.array([[1, 0, 0], [1, 0, 0]])
    assert success_auc(v, y) == pytest.approx((4 + 2 + 0.5) / 8)
    assert success_auc(1 - v, y) == pytest.approx(1 - (4 + 2 + 0.5) / 8)
    assert success_auc(v, np.zeros_like(v)) is None
