"""OptionReplayBuffer / OptionHerReplayBuffer: option ids and initiation cumulants per transition."""

from __future__ import annotations

import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import DQN, TD3

import gym_options  # noqa: F401
from sb3_initsets.buffers import (
    OptionHerReplayBuffer,
    OptionReplayBuffer,
    OptionReplayBufferSamples,
)
from sb3_initsets.learners.toy_envs import make_point_mass

SPACE = spaces.Dict(
    {
        "observation": spaces.Box(0, 100, (1,), np.float32),
        "achieved_goal": spaces.Box(0, 1, (2,), np.float32),
        "desired_goal": spaces.Box(0, 1, (2,), np.float32),
    }
)


def _obs(i):
    return {
        "observation": np.array([[i]], np.float32),
        "achieved_goal": np.zeros((1, 2), np.float32),
        "desired_goal": np.zeros((1, 2), np.float32),
    }


def test_samples_carry_the_option_and_cumulant_of_their_transition():
    rb = OptionReplayBuffer(50, SPACE, spaces.Discrete(3), n_options=4)
    for i in range(20):
        info = {"option": i % 4, "is_success": i % 5 == 4}
        rb.add(
            _obs(i),
            _obs(i + 1),
            np.array([[0]]),
            np.array([float(info["is_success"])]),
            np.array([i % 5 == 4]),
            [info],
        )
    s = rb.sample(64)
    assert isinstance(s, OptionReplayBufferSamples) and s.discounts is None
    i = s.observations["observation"][:, 0].long()
    assert torch.equal(s.options[:, 0], i % 4)
    assert torch.equal(s.cumulants[:, 0], (i % 5 == 4).float())


def test_bad_infos_are_refused():
    rb = OptionReplayBuffer(10, SPACE, spaces.Discrete(3), n_options=2)
    with pytest.raises(KeyError, match=re.escape("OptionReplayBuffer: info lacks 'option'")):
        rb.add(_obs(0), _obs(1), np.array([[0]]), np.zeros(1), np.zeros(1), [{"is_success": False}])
    with pytest.raises(ValueError, match=re.escape("info['option'] = 3 is outside 0..1")):
        rb.add(
            _obs(0),
            _obs(1),
            np.array([[0]]),
            np.zeros(1),
            np.zeros(1),
            [{"option": 3, "is_success": False}],
        )


def test_dqn_trains_with_the_option_buffer():
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=OptionReplayBuffer,
        replay_buffer_kwargs={"n_options": 4},
        learning_starts=50,
        buffer_size=1000,
        policy_kwargs={"net_arch": [32]},
        seed=0,
    )
    model.learn(200)
    rb = model.replay_buffer
    assert model._n_updates > 0
    # round-robin sampler: option = episode index % 4, and cumulant = reward = success
    np.testing.assert_array_equal(rb.cumulants[:200], rb.rewards[:200])
    assert set(np.unique(rb.options[:200]).tolist()) == {0, 1, 2, 3}


@pytest.mark.parametrize(
    "algo, make",
    [
        (DQN, lambda: gym.make("InitSet-FourRooms-Symbolic-v0")),
        (TD3, lambda: make_point_mass(goal_tolerance=0.3)),
    ],
)
def test_her_relabelled_cumulants_are_success_under_the_new_goal(algo, make):
    env = make()
    model = algo(
        "MultiInputPolicy",
        env,
        replay_buffer_class=OptionHerReplayBuffer,
        replay_buffer_kwargs={
            "n_options": env.unwrapped.n_options if hasattr(env.unwrapped, "n_options") else None
        },
        learning_starts=120,
        buffer_size=2000,
        policy_kwargs={"net_arch": [32]},
        seed=0,
    )
    model.learn(250)
    s = model.replay_buffer.sample(256)
    dom = env.unwrapped
    hit = dom.goal_reached(
        s.next_observations["achieved_goal"].numpy(), s.observations["desired_goal"].numpy()
    )
    np.testing.assert_array_equal(s.cumulants[:, 0].numpy(), hit.astype(np.float32))
    assert s.cumulants.sum() > 0 and s.options.shape == (256, 1)
    assert s.options.min() >= 0 and s.options.max() < len(dom.options)
    rb = pickle.loads(pickle.dumps(model.replay_buffer))  # drops the env like HerReplayBuffer
    assert rb.env is None and np.array_equal(rb.options, model.replay_buffer.options)


def test_her_buffer_range_checks_option_ids_and_refuses_vecnormalize():
    # mutation survivors: n_options not reaching the HER buffer's range check; and since sample
    # refuses VecNormalize, the env argument never reaches SB3's normalisation (equivalent)
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([lambda: gym.make("InitSet-FourRooms-Symbolic-v0")])
    space = venv.observation_space
    rb = OptionHerReplayBuffer(100, space, venv.action_space, env=venv, n_options=2)
    obs = venv.reset()
    info = {"option": 5, "is_success": False}
    with pytest.raises(ValueError, match=re.escape("info['option'] = 5 is outside 0..1")):
        rb.add(obs, obs, np.array([[0]]), np.zeros(1), np.zeros(1), [info])
    rb.add(obs, obs, np.array([[0]]), np.zeros(1), np.zeros(1), [{**info, "option": 1}])
    assert rb.options[0, 0] == 1 and rb.pos == 1
    with pytest.raises(NotImplementedError, match="VecNormalize"):
        rb.sample(4, env=VecNormalize(venv))
