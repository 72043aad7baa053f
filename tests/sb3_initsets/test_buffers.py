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


# --- found by mutation testing (scripts/mutate.py buffers) ---------------------------------


class _SpaceEnv(gym.Env):
    """An env with SPACE's observations: only there to give VecNormalize its spaces."""

    observation_space = SPACE
    action_space = spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {k: np.zeros(s.shape, np.float32) for k, s in SPACE.spaces.items()}, {}

    def step(self, action):
        return self.reset()[0], 0.0, False, False, {}


def _fill_two_envs(*buffers, steps=30):
    """Row r = 2 t + e (step t, env e): observation r, next observation r + 0.5, action r % 3,
    reward r, done r % 5 == 0, truncated r % 10 == 0, option r % 4, success r % 3 == 0."""
    rng = np.random.default_rng(0)
    for t in range(steps):
        r = np.array([2 * t, 2 * t + 1])
        goal = rng.random((2, 2), dtype=np.float32)
        ach = rng.random((2, 2), dtype=np.float32)
        obs = {
            "observation": r[:, None].astype(np.float32),
            "achieved_goal": ach,
            "desired_goal": goal,
        }
        nxt = {**obs, "observation": obs["observation"] + 0.5, "achieved_goal": ach + 1}
        infos = [
            {"option": int(x % 4), "is_success": x % 3 == 0, "TimeLimit.truncated": x % 10 == 0}
            for x in r
        ]
        for rb in buffers:
            rb.add(obs, nxt, (r % 3)[:, None], r.astype(np.float32), r % 5 == 0, infos)


def test_samples_of_several_envs_keep_each_row_together():
    rb = OptionReplayBuffer(100, SPACE, spaces.Discrete(3), n_envs=2, n_options=4)
    _fill_two_envs(rb)
    s = rb.sample(500)
    r = s.observations["observation"][:, 0].long()
    assert set(r.tolist()) == set(range(60))  # both envs' rows are drawn
    assert torch.equal(s.next_observations["observation"][:, 0], r.float() + 0.5)
    assert torch.equal(s.actions[:, 0], r % 3)
    assert torch.equal(s.rewards[:, 0], r.float())
    # SB3's rule: a done that is a time-limit cut-off is not a termination
    assert torch.equal(s.dones[:, 0], ((r % 5 == 0) & (r % 10 != 0)).float())
    assert torch.equal(s.options[:, 0], r % 4) and s.options.dtype == torch.int64
    assert torch.equal(s.cumulants[:, 0], (r % 3 == 0).float())
    assert s.cumulants.dtype == torch.float32 and s.rewards.dtype == torch.float32
    shapes = {f: tuple(getattr(s, f).shape) for f in ("actions", "dones", "rewards", "options")}
    assert shapes == {f: (500, 1) for f in shapes} and s.cumulants.shape == (500, 1)


def test_samples_are_normalized_like_the_dict_replay_buffer_under_vecnormalize():
    from stable_baselines3.common.buffers import DictReplayBuffer
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    vn = VecNormalize(DummyVecEnv([_SpaceEnv]))
    for k, (mean, var) in {"observation": (10, 100), "achieved_goal": (0.5, 4)}.items():
        vn.obs_rms[k].mean[:], vn.obs_rms[k].var[:] = mean, var
    vn.obs_rms["desired_goal"].mean[:] = -1.0
    vn.ret_rms.var = np.float64(100.0)
    ours = OptionReplayBuffer(100, SPACE, spaces.Discrete(3), n_envs=2)
    ref = DictReplayBuffer(100, SPACE, spaces.Discrete(3), n_envs=2)
    _fill_two_envs(ours, ref)
    np.random.seed(3)  # noqa: NPY002 - SB3 samples with the global generator
    a = ours.sample(200, env=vn)
    np.random.seed(3)  # noqa: NPY002
    b = ref.sample(200, env=vn)
    for k in SPACE.spaces:
        assert torch.equal(a.observations[k], b.observations[k])
        assert torch.equal(a.next_observations[k], b.next_observations[k])
    for f in ("actions", "dones", "rewards"):
        assert torch.equal(getattr(a, f), getattr(b, f)), f
    # the normalisation did something: observation (r - 10) / 10, reward r / 10 (unclipped)
    r = torch.round(a.observations["observation"][:, 0] * 10 + 10)
    assert not torch.equal(a.observations["observation"][:, 0], r)
    torch.testing.assert_close(a.rewards[:, 0], r / 10)
    assert torch.equal(a.actions[:, 0], r.long() % 3)
    assert torch.equal(a.options[:, 0], r.long() % 4)


def test_n_options_is_checked_and_the_last_option_id_is_in_range():
    for bad in (0, -1, True, 1.5, "2"):
        msg = f"n_options must be a positive int or None, got {bad!r}"
        with pytest.raises(ValueError, match=re.escape(msg)):
            OptionReplayBuffer(10, SPACE, spaces.Discrete(3), n_options=bad)
    rb = OptionReplayBuffer(10, SPACE, spaces.Discrete(3), n_options=np.int64(1))
    assert rb.n_options == 1 and type(rb.n_options) is int
    rb.add(
        _obs(0),
        _obs(1),
        np.array([[0]]),
        np.zeros(1),
        np.zeros(1),
        [{"option": 0, "is_success": True}],
    )
    rb = OptionReplayBuffer(10, SPACE, spaces.Discrete(3), n_options=2)
    for o in (2, -1):  # option ids are 0..n_options - 1
        with pytest.raises(ValueError, match=re.escape("is outside 0..1")):
            info = {"option": o, "is_success": False}
            rb.add(_obs(0), _obs(1), np.array([[0]]), np.zeros(1), np.zeros(1), [info])
    msg = (
        "OptionReplayBuffer: info lacks 'is_success'; store transitions of an option-execution "
        "view (gym.make('InitSet-...'))"
    )
    with pytest.raises(KeyError, match=re.escape(msg)):
        rb.add(_obs(0), _obs(1), np.array([[0]]), np.zeros(1), np.zeros(1), [{"option": 0}])


def test_her_buffer_without_virtual_samples_returns_the_stored_fields():
    # n_sampled_goal=0: HER's ratio is 0, every sample is real and the virtual part is empty
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make("InitSet-FourRooms-Symbolic-v0", horizon=4)])
    rb = OptionHerReplayBuffer(
        100, venv.observation_space, venv.action_space, env=venv, n_sampled_goal=0
    )
    obs = venv.reset()
    for t in range(12):
        nxt, r, done, infos = venv.step(np.array([t % 3]))
        infos = [{**infos[0], "option": t % 3, "is_success": t % 3 == 1}]
        rb.add(obs, nxt, np.array([[t % 3]]), r, done, infos)
        obs = nxt
    s = rb.sample(40)
    assert s.options.shape == s.cumulants.shape == (40, 1)
    t = s.actions[:, 0].long()  # action t % 3 at step t: option t % 3 as well
    assert torch.equal(s.options[:, 0], t)
    assert s.cumulants.dtype == torch.float32
    assert torch.equal(s.cumulants[:, 0], (t == 1).float())  # success: option 1 here
    with pytest.raises(
        NotImplementedError, match=re.escape("OptionHerReplayBuffer does not support VecNormalize")
    ):
        rb.sample(4, env=object())
