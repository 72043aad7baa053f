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


# -- found by mutation testing (scripts/mutate.py option_execution) ----------------------------


def _start(d: FourRoomsEnv, cell: tuple[int, int]) -> int:
    return [k for k, s in enumerate(d.start_states) if s.state.agent_pos == cell][0]


@pytest.mark.parametrize("reward_type", ["sparse", "negative"])
def test_rewards_and_info_along_a_rollout(reward_type: str) -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionExecution(d, reward_type=reward_type)
    s = _start(d, (4, 5))  # facing east, one step west of top_left's goal (5, 5)
    env.reset(options={"option": "top_left", "start_state": s})
    low = -1.0 if reward_type == "negative" else 0.0
    for t, (a, success) in enumerate([(0, False), (1, False), (2, True)], start=1):
        obs, r, term, trunc, info = env.step(a)  # turn left, turn right, forward
        assert (r, term, trunc) == (low + success, success, False)
        assert info["is_success"] is success and info["task_reward"] == 0.0
        assert (info["horizon"], info["steps_left"]) == (50, 50 - t)
        assert (info["option"], info["start_state"]) == (0, s)
    view = env.compute_reward
    ag = np.array([[5, 5], [5, 6], [14, 14]], dtype=np.float32) / 18
    dg = np.array([[5, 5], [5, 5], [14, 14]], dtype=np.float32) / 18
    out = view(ag, dg, None)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, np.array([1.0, 0.0, 1.0]) + low)


def test_a_task_end_or_a_failure_terminates_without_success() -> None:
    d = FourRoomsEnv(obs_type="symbolic", task_cell=(5, 1))
    env = OptionExecution(d)
    env.reset(options={"option": "bottom_right", "start_state": _start(d, (4, 1))})
    _, r, term, trunc, info = env.step(2)  # into the task cell: the domain's episode ends
    assert (r, term, trunc, info["is_success"], info["task_reward"]) == (
        0.0,
        True,
        False,
        False,
        1.0,
    )

    class Pit(FourRoomsEnv):
        def failed(self) -> bool:
            return self.agent_cell == (2, 1)

    d = Pit(obs_type="symbolic")
    env = OptionExecution(d, reward_type="negative")
    env.reset(options={"option": "bottom_right", "start_state": _start(d, (1, 1))})
    _, r, term, trunc, info = env.step(2)  # into the pit
    assert (r, term, trunc, info["is_success"]) == (-1.0, True, False, False)


def test_a_partly_given_pair_takes_the_rest_from_the_sampler() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    env = OptionExecution(d, sampler=FixedSampler(option=2, start_state=7))
    _, info = env.reset(options={"option": 1})
    assert (info["option"], info["start_state"]) == (1, 7)
    _, info = env.reset(options={"start_state": 3})
    assert (info["option"], info["start_state"]) == (2, 3)
    env = OptionExecution(d)  # round robin: an explicit pair does not use up a turn
    _, info = env.reset(seed=0)
    assert (info["start_state"], info["option"]) == (0, 0)
    env.reset(options={"option": 3, "start_state": 9})
    _, info = env.reset()
    assert (info["start_state"], info["option"]) == (0, 1)


def test_a_seeded_reset_seeds_the_domain_generator() -> None:
    def pairs(seed: int) -> list[tuple[int, int]]:
        env = OptionExecution(FourRoomsEnv(obs_type="symbolic"), sampler=UniformSampler())
        first = env.reset(seed=seed)[1]
        rest = [env.reset()[1] for _ in range(4)]
        return [(i["option"], i["start_state"]) for i in [first, *rest]]

    assert pairs(5) == pairs(5)
    # and the seed is what the draws come from: the same draws by hand from a seeded generator
    rng = np.random.default_rng(5)
    rng.integers(260)  # the seeding reset of the domain draws a start state of its own
    expected = []
    for _ in range(5):
        o = int(rng.integers(4))
        expected.append((o, int(rng.integers(260))))
    assert pairs(5) == expected


def test_goals_are_drawn_from_the_domain_generator_and_the_start_state() -> None:
    import copy

    from gym_options.options import Option

    d = FourRoomsEnv(obs_type="symbolic")
    d.options[0] = Option("random", goal=lambda rng: rng.uniform(0, 1, 2))
    d.options[1] = Option(
        "ahead", goal=lambda rng, dom: dom.achieved_goal() + 1 / 18, goal_sees_state=True
    )
    env = OptionExecution(d)
    env.reset(seed=3, options={"option": 1, "start_state": 0})
    rng = copy.deepcopy(d.np_random)
    obs, _ = env.reset(options={"option": 0, "start_state": 0})
    goal = rng.uniform(0, 1, 2).astype(np.float32)
    np.testing.assert_array_equal(obs["desired_goal"], goal)
    np.testing.assert_array_equal(env.goal, goal)
    obs, _ = env.reset(options={"option": 1, "start_state": _start(d, (3, 4))})
    np.testing.assert_allclose(obs["desired_goal"], [4 / 18, 5 / 18])


def test_an_explicit_goal_inside_the_space_is_used_as_float32() -> None:
    env = OptionExecution(FourRoomsEnv(obs_type="symbolic"))
    obs, _ = env.reset(options={"option": 0, "start_state": 0, "goal": [0.5, 0.25]})
    assert obs["desired_goal"].dtype == np.float32 and env.goal.dtype == np.float32
    np.testing.assert_array_equal(obs["desired_goal"], [0.5, 0.25])
    msg = (
        "goal [1.5, 0.25] is outside the goal space Box(0.0, 1.0, (2,), float32) "
        "(low [0.0, 0.0], high [1.0, 1.0])"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        env.reset(options={"option": 0, "start_state": 0, "goal": [1.5, 0.25]})


def test_a_domain_that_does_not_report_its_start_state() -> None:
    class NoInfo(gym.Wrapper):
        def reset(self, **kwargs):
            obs, _ = self.env.reset(**kwargs)
            return obs, {}

    env = OptionExecution(NoInfo(FourRoomsEnv(obs_type="symbolic")))
    _, info = env.reset(options={"option": 0, "start_state": 4})
    assert env.start_state == -1
    assert env.step(0)[4]["start_state"] == -1


def test_actions_are_checked_against_the_action_space() -> None:
    env = OptionExecution(FourRoomsEnv(obs_type="symbolic"))
    env.reset(seed=0)
    msg = "action 3 is not in the action space Discrete(3): expected an int in 0..2"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        env.step(3)
    env.step(2)

    from gym_options import Option, OptionsEnv
    from gym_options.snapshots.base import SnapshotBackend

    class Pendulum(SnapshotBackend):
        def capture(self, env):
            return env.unwrapped.state.copy()

        def restore(self, env, s):
            env.unwrapped.state = s.copy()

        def observe(self, env):
            return env.unwrapped._get_obs()

    dom = OptionsEnv(
        gym.make("Pendulum-v1").unwrapped,
        [Option("up", goal=[0.0])],
        achieved_goal=lambda e: e.state[:1].astype(np.float32),
        goal_space=gym.spaces.Box(-np.pi, np.pi, (1,)),
        backend=Pendulum(),
    )
    env = OptionExecution(dom)
    env.reset(seed=0)
    msg = "action has shape (2,), expected (1,) (the action space Box(-2.0, 2.0, (1,), float32))"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        env.step(np.zeros(2, np.float32))
    env.step(np.zeros(1, np.float32))  # the right shape passes; out-of-bounds values too
    env.step(np.full(1, 5.0, np.float32))


def test_compute_reward_refuses_mismatched_shapes() -> None:
    env = OptionExecution(FourRoomsEnv(obs_type="symbolic"))
    msg = (
        "compute_reward: achieved_goal has shape (4, 2) and desired_goal (3, 2); they must have "
        "the same shape, ending in the goal dimension 2 (e.g. (2,) or (batch, 2))"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        env.compute_reward(np.zeros((4, 2)), np.zeros((3, 2)), None)
    with pytest.raises(ValueError, match=re.escape("has shape (4, 3) and desired_goal (4, 3)")):
        env.compute_reward(np.zeros((4, 3)), np.zeros((4, 3)), None)


def test_constructor_checks_and_their_messages() -> None:
    d = FourRoomsEnv(obs_type="symbolic")
    for bad in (0, 1.5):
        msg = f"horizon must be a positive int or None, got {bad!r}"
        with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
            OptionExecution(d, horizon=bad)
    env = OptionExecution(d, horizon=1)  # 1 is allowed: every episode is one step
    env.reset(options={"option": 3, "start_state": 0})
    assert env.step(0)[3]
    msg = "Unknown reward_type 'sparce'; choose from ['sparse', 'negative']. Did you mean 'sparse'?"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        OptionExecution(d, reward_type="sparce")
    d.options.clear()
    msg = "FourRoomsEnv has no options; add one with add_option()"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        OptionExecution(d)


def test_the_spec_records_the_sampler_and_the_reward_type() -> None:
    sampler = FixedSampler(option=1, start_state=4)
    view = OptionExecution(
        gym.make("InitSet-FourRooms-Symbolic-v0").unwrapped, sampler=sampler, reward_type="negative"
    )
    kwargs = view.spec.additional_wrappers[-1].kwargs
    assert kwargs == {"sampler": sampler, "horizon": None, "reward_type": "negative"}
