"""The option-execution view: episodes, HER rewards, samplers, SB3 compatibility, spec rebuild."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN, HerReplayBuffer

from gym_options import FixedSampler, OptionExecution, UniformSampler
from gym_options.domains.four_rooms import FourRoomsEnv


@pytest.fixture()
def env() -> gym.Env:
    return gym.make("InitSet-FourRooms-Symbolic-v0")


def test_round_robin_covers_every_pair_in_order(env: gym.Env) -> None:
    env.reset(seed=0)
    seen = []
    for _ in range(3 * 4):
        _, info = env.reset()
        seen.append((info["start_state"], info["option"]))
    # the seeded reset was pair 0; the next ones continue Algorithm 1's order (s0 outer, o inner)
    assert seen[:7] == [(0, 1), (0, 2), (0, 3), (1, 0), (1, 1), (1, 2), (1, 3)]


def test_explicit_reset_options_and_info(env: gym.Env) -> None:
    obs, info = env.reset(options={"option": "bottom_right", "start_state": 5})
    assert info == {
        "start_state": 5,
        "option": 3,
        "is_success": False,
        "horizon": 50,
        "steps_left": 50,
    }
    np.testing.assert_allclose(obs["desired_goal"], np.array([14, 14]) / 18)
    obs, r, term, trunc, info = env.step(2)
    assert set(info) >= {"option", "start_state", "is_success", "task_reward"}
    assert info["option"] == 3 and info["start_state"] == 5


def test_horizon_truncates_as_failure() -> None:
    env = OptionExecution(FourRoomsEnv(obs_type="symbolic"), horizon=3)
    env.reset(options={"option": 3, "start_state": 0})
    outs = [env.step(0) for _ in range(3)]
    assert [o[3] for o in outs] == [False, False, True]
    assert not any(o[2] for o in outs) and not outs[-1][4]["is_success"]


def test_compute_reward_is_vectorised(env: gym.Env) -> None:
    view = env.get_wrapper_attr("compute_reward")
    ag = np.array([[5, 5], [5, 6], [14, 14]], dtype=np.float32) / 18
    dg = np.array([[5, 5], [5, 5], [14, 14]], dtype=np.float32) / 18
    np.testing.assert_array_equal(view(ag, dg, [{}] * 3), [1.0, 0.0, 1.0])
    assert view(ag[0], dg[0], {}) == 1.0


def test_samplers() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionExecution(d, sampler=FixedSampler(option=2, start_state=7))
    _, info = env.reset()
    assert (info["option"], info["start_state"]) == (2, 7)
    env.sampler.option = 1
    assert env.reset()[1]["option"] == 1
    env = OptionExecution(d, sampler=UniformSampler())
    pairs = {
        tuple(env.reset(seed=None)[1][k] for k in ("option", "start_state")) for _ in range(200)
    }
    assert len(pairs) > 150


def test_spec_rebuilds_identical_stack(env: gym.Env) -> None:
    rebuilt = gym.make(env.spec)
    assert str(rebuilt) == str(env)
    assert rebuilt.spec == env.spec
    a, _ = env.reset(seed=3)
    b, _ = rebuilt.reset(seed=3)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    custom = OptionExecution(gym.make("InitSet-FourRooms-Symbolic-v0"), horizon=7)
    again = gym.make(custom.spec)
    assert again.horizon_override == 7 and str(again) == str(custom)


def test_inner_spaces_untouched() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    space = d.observation_space
    view = OptionExecution(d)
    assert d.observation_space is space
    assert view.observation_space["observation"] is space


def test_dqn_with_her_trains_a_few_hundred_steps(env: gym.Env) -> None:
    # a smoke test: 400 steps cannot learn FourRooms, so it checks that HER training runs
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=100,
        train_freq=4,
        batch_size=32,
        policy_kwargs={"net_arch": [32]},
        seed=0,
    )
    model.learn(400)
    assert model.num_timesteps >= 400
    assert model.replay_buffer.size() > 0
    obs, _ = env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))


def test_bad_input(env: gym.Env) -> None:
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Unknown option 'top_lft'; options are ['top_left', 'top_right', 'bottom_left', 'bottom_right']. Did you mean 'top_left'"
        ),
    ):
        env.reset(options={"option": "top_lft", "start_state": 0})
    with pytest.raises(
        ValueError, match=re.escape("option index 4 is out of range: this env has 4 options (0..3)")
    ):
        env.reset(options={"option": 4, "start_state": 0})
    with pytest.raises(ValueError, match=re.escape("start_state index 260 is outside S0 (0..259)")):
        env.reset(options={"option": 0, "start_state": 260})
    with pytest.raises(
        TypeError, match=re.escape("start_state must be an index into S0 or a Snapshot, got 'a'")
    ):
        env.reset(options={"option": 0, "start_state": "a"})
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Unknown reset option 'start'; OptionExecution accepts ['option', 'start_state', 'goal']. Did you mean 'start_state'?"
        ),
    ):
        env.reset(options={"start": 0})
    with pytest.raises(ValueError, match=re.escape("goal has shape (3,), expected (2,)")):
        env.reset(options={"option": 0, "start_state": 0, "goal": [0, 0, 0]})
    with pytest.raises(
        ValueError,
        match=re.escape(
            "Unknown sampler 'round-robin'; choose from ['fixed', 'round_robin', 'uniform']. Did you mean 'round_robin'?"
        ),
    ):
        OptionExecution(FourRoomsEnv(obs_type="symbolic"), sampler="round-robin")
    with pytest.raises(
        TypeError,
        match=re.escape(
            "<TimeLimit<OrderEnforcing<PassiveEnvChecker<CartPoleEnv<CartPole-v1>>>>> is not an options env"
        ),
    ):
        OptionExecution(gym.make("CartPole-v1"))
