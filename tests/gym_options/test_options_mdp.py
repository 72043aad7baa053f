"""The options-MDP view: option steps, discounting, durations and the initiation mask."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gym_options import OptionsMDP
from gym_options.domains.four_rooms import ROOM_CENTRES, FourRoomsEnv


class BFSPolicy:
    """Shortest-path controller for the goal in the observation dict."""

    def __init__(self, d: FourRoomsEnv) -> None:
        self.d = d
        self.dist = {c: d.distances_to(c) for c in ROOM_CENTRES.values()}

    def __call__(self, obs: dict) -> int:
        cell = tuple(int(v) for v in np.rint(obs["desired_goal"] * 18))
        xyd = np.array([[*self.d.agent_cell, self.d.agent_dir]])
        return int(self.d.greedy_actions(self.dist[cell], xyd)[0])


def test_option_step_runs_to_termination() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, BFSPolicy(d), gamma=0.9)
    i = d.option_names.index("top_left")
    start = [k for k, s in enumerate(d.start_states) if s.state.agent_pos == (2, 2)][0]
    obs, _ = env.reset(options={"start_state": start})
    expected = int(d.distances_to(ROOM_CENTRES["top_left"])[2, 2, 0])
    obs, ret, term, trunc, info = env.step(i)
    assert info["option_success"] and info["duration"] == expected
    assert d.agent_cell == (5, 5) and ret == 0.0  # FourRooms has no task reward
    np.testing.assert_allclose(obs, [5 / 18, 5 / 18, d.agent_dir / 3])


def test_unreachable_option_stops_at_horizon() -> None:
    d = FourRoomsEnv(obs_type="symbolic", horizon=5)
    env = OptionsMDP(d, BFSPolicy(d))
    start = [k for k, s in enumerate(d.start_states) if s.state.agent_pos == (1, 1)][0]
    env.reset(options={"start_state": start})
    _, _, _, _, info = env.step(d.option_names.index("bottom_right"))
    assert not info["option_success"] and info["duration"] == 5


def test_initiation_mask_default_predicate_and_learned() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, BFSPolicy(d), max_decisions=2)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.initiation_mask(), [True] * 4)
    d.options[1].initiation = lambda dom: dom.agent_cell[0] > 9
    start = [k for k, s in enumerate(d.start_states) if s.state.agent_pos == (1, 1)][0]
    env.reset(options={"start_state": start})
    np.testing.assert_array_equal(env.action_masks(), [True, False, True, True])
    env.initiation_fn = lambda dom, obs: obs[:1].repeat(4) > 0.5
    np.testing.assert_array_equal(env.initiation_mask(), [False] * 4)
    env.step(0)
    _, _, _, trunc, _ = env.step(0)
    assert trunc  # max_decisions


def test_sb3_model_as_option_policy() -> None:
    import gymnasium as gym
    from stable_baselines3 import DQN

    model = DQN(
        "MultiInputPolicy",
        gym.make("InitSet-FourRooms-Symbolic-v0"),
        policy_kwargs={"net_arch": [8]},
    )
    d = FourRoomsEnv(obs_type="symbolic", horizon=3)
    env = OptionsMDP(d, model)
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert 1 <= info["duration"] <= 3


def test_bad_input() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionsMDP(d, BFSPolicy(d))
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=re.escape("action 7 is not an option index in Discrete(4)")
    ):
        env.step(7)
    with pytest.raises(ValueError, match=re.escape("gamma must be in [0, 1], got 1.5")):
        OptionsMDP(d, BFSPolicy(d), gamma=1.5)
    with pytest.raises(
        TypeError, match=re.escape("option_policy must be callable or have .predict(), got 3")
    ):
        OptionsMDP(d, 3)
