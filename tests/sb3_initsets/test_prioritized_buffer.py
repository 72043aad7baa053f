"""Tests for sb3_initsets.common.sum_tree and sb3_initsets.common.prioritized_buffer."""

from __future__ import annotations

import doctest
import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_initsets.common.prioritized_buffer
import sb3_initsets.common.sum_tree
from sb3_initsets.common.prioritized_buffer import (
    DictPrioritizedReplayBuffer,
    PrioritizedReplayBuffer,
)
from sb3_initsets.common.sum_tree import SumTree

# chi2.ppf(0.999, df): a correct sampler fails a test at this level with probability 1e-3
CHI2_999 = {18: 42.312, 19: 43.820}


def chi_square(counts: np.ndarray, probabilities: np.ndarray) -> float:
    expected = counts.sum() * probabilities
    return float(((counts - expected) ** 2 / expected).sum())


# -- SumTree ------------------------------------------------------------------------------------


@pytest.mark.parametrize("branching", [2, 4, 16])
def test_sum_tree_samples_in_proportion_to_priorities(branching: int) -> None:
    # 37 leaves (a partly filled last group, several levels); priorities 1..19 on even leaves,
    # zeros elsewhere: zero leaves must never come out, the rest in proportion (chi-square)
    capacity = 37
    values = np.zeros(capacity)
    values[0::2] = np.arange(1, 20)
    tree = SumTree(capacity, branching=branching)
    tree.update(np.arange(capacity), values)
    assert tree.total == pytest.approx(values.sum())
    rng = np.random.default_rng(0)
    nonzero = values > 0
    probabilities = values[nonzero] / values.sum()

    # plain proportional draws: chi-square with df = 19 - 1 at the 0.999 level
    drawn = tree.find_prefix_sum(rng.uniform(0.0, tree.total, size=50_000))
    counts = np.bincount(drawn, minlength=capacity)
    assert counts[~nonzero].sum() == 0
    assert chi_square(counts[nonzero], probabilities) < CHI2_999[18]

    # stratified batches (what the buffer uses): each draw is still marginally proportional;
    # stratification only lowers the variance, so the same bound holds
    drawn = np.concatenate([tree.sample(32, rng) for _ in range(1500)])
    counts = np.bincount(drawn, minlength=capacity)
    assert counts[~nonzero].sum() == 0
    assert chi_square(counts[nonzero], probabilities) < CHI2_999[18]


def test_sum_tree_update_total_min_and_duplicates() -> None:
    tree = SumTree(10, branching=2)
    assert tree.total == 0.0 and tree.min == np.inf
    tree.update(np.array([3, 3, 7]), np.array([5.0, 2.0, 4.0]))  # last write to leaf 3 wins
    assert tree[np.array([3, 7])].tolist() == [2.0, 4.0]
    assert tree.total == 6.0 and tree.min == 2.0
    tree.update(np.array([3]), 10.0)  # scalar path
    assert tree.total == 14.0 and tree.min == 4.0
    tree.clear()
    assert tree.total == 0.0 and tree.min == np.inf


def test_sum_tree_overshoot_lands_on_last_nonempty_leaf() -> None:
    tree = SumTree(20)
    tree.update(np.arange(5), np.ones(5))  # leaves 5..19 empty
    leaves = tree.find_prefix_sum(np.array([5.0, 5.0 + 1e-9, 100.0]))
    assert leaves.tolist() == [4, 4, 4]


def test_sum_tree_errors() -> None:
    with pytest.raises(
        ValueError, match=re.escape("SumTree capacity must be a positive integer, got 0")
    ):
        SumTree(0)
    with pytest.raises(
        ValueError, match=re.escape("SumTree branching must be an integer >= 2, got 1")
    ):
        SumTree(4, branching=1)
    tree = SumTree(4)
    with pytest.raises(ValueError, match=re.escape("SumTree index must be in [0, 4), got 4")):
        tree.update(np.array([0, 4]), np.array([1.0, 1.0]))
    with pytest.raises(
        ValueError, match=re.escape("SumTree values must be finite and >= 0, got -1.0")
    ):
        tree.update(np.array([1]), -1.0)
    with pytest.raises(
        ValueError, match=re.escape("SumTree values must be finite and >= 0, got nan")
    ):
        tree.update(np.array([0, 1]), np.array([1.0, np.nan]))
    with pytest.raises(
        ValueError, match=re.escape("Cannot sample from a SumTree whose total is 0.0")
    ):
        tree.sample(4)


# -- n-step returns -----------------------------------------------------------------------------

GAMMA = 0.5


def _episode_table() -> tuple[
    list[tuple[float, bool, bool]], dict[int, tuple[float, float, float, int]]
]:
    """Transitions t = 0..8 as (reward, done, timeout) and the hand-computed 3-step targets.

    Episode A: t = 0..4, rewards 1..5, terminates at t = 4.
    Episode B: t = 5..7, rewards 10, 20, 30, cut by a time limit at t = 7.
    Episode C: t = 8, reward 7, still running (t = 8 is the newest write).
    Targets map t -> (n-step return, bootstrap discount, done, t of the next observation).
    """
    transitions = [
        (1.0, False, False),
        (2.0, False, False),
        (3.0, False, False),
        (4.0, False, False),
    ]
    transitions += [
        (5.0, True, False),
        (10.0, False, False),
        (20.0, False, False),
        (30.0, True, True),
    ]
    transitions += [(7.0, False, False)]
    expected = {
        0: (1 + 0.5 * 2 + 0.25 * 3, 0.125, 0.0, 2),
        1: (2 + 0.5 * 3 + 0.25 * 4, 0.125, 0.0, 3),
        2: (3 + 0.5 * 4 + 0.25 * 5, 0.125, 1.0, 4),  # the window ends on the termination
        3: (4 + 0.5 * 5, 0.25, 1.0, 4),  # cut at the termination: 2 rewards
        4: (5.0, 0.5, 1.0, 4),
        5: (10 + 0.5 * 20 + 0.25 * 30, 0.125, 0.0, 7),  # timeout: bootstrap (done = 0)
        6: (20 + 0.5 * 30, 0.25, 0.0, 7),
        7: (30.0, 0.5, 0.0, 7),
        8: (7.0, 0.5, 0.0, 8),  # newest write: its successor is not stored yet
    }
    return transitions, expected


def _fill(buffer: PrioritizedReplayBuffer | DictPrioritizedReplayBuffer, as_dict: bool) -> None:
    transitions, _ = _episode_table()
    for t, (reward, done, timeout) in enumerate(transitions):
        obs = np.array([[t, 0.0]], dtype=np.float32)
        next_obs = obs + np.array([[100.0, 0.0]], dtype=np.float32)
        if as_dict:
            goal = np.array([[t % 3]], dtype=np.float32)
            buffer.add(  # type: ignore[call-arg]
                {"observation": obs, "desired_goal": goal},
                {"observation": next_obs, "desired_goal": goal},
                np.array([1]),
                np.array([reward]),
                np.array([done]),
                [{"TimeLimit.truncated": timeout}],
            )
        else:
            buffer.add(
                obs,
                next_obs,
                np.array([1]),
                np.array([reward]),
                np.array([done]),
                [{"TimeLimit.truncated": timeout}],
            )


@pytest.mark.parametrize("prioritized", [False, True])
@pytest.mark.parametrize("as_dict", [False, True])
def test_n_step_returns_match_hand_computed_values(as_dict: bool, prioritized: bool) -> None:
    box = spaces.Box(-1000, 1000, (2,), np.float32)
    if as_dict:
        obs_space = spaces.Dict(
            {"observation": box, "desired_goal": spaces.Box(0, 5, (1,), np.float32)}
        )
        buffer = DictPrioritizedReplayBuffer(
            16, obs_space, spaces.Discrete(2), n_steps=3, gamma=GAMMA, prioritized=prioritized
        )
    else:
        buffer = PrioritizedReplayBuffer(
            16, box, spaces.Discrete(2), n_steps=3, gamma=GAMMA, prioritized=prioritized
        )
    _fill(buffer, as_dict)
    _, expected = _episode_table()

    np.random.seed(0)  # noqa: NPY002  (the buffers draw from SB3's global RNG)
    batch = buffer.sample(512, beta=0.4)
    obs = batch.observations["observation"] if as_dict else batch.observations
    next_obs = batch.next_observations["observation"] if as_dict else batch.next_observations
    seen = set()
    for row in range(512):
        t = int(obs[row, 0])
        seen.add(t)
        ret, discount, done, next_t = expected[t]
        assert batch.rewards[row, 0].item() == pytest.approx(ret), t
        assert batch.discounts[row, 0].item() == pytest.approx(discount), t
        assert batch.dones[row, 0].item() == done, t
        assert next_obs[row, 0].item() == next_t + 100, t
        if as_dict:  # the goal is read from the start slot, the next goal from the last slot
            assert batch.observations["desired_goal"][row, 0].item() == t % 3
            assert batch.next_observations["desired_goal"][row, 0].item() == next_t % 3
    assert seen == set(expected)


def test_one_step_targets_keep_sb3_semantics() -> None:
    box = spaces.Box(-1000, 1000, (2,), np.float32)
    buffer = PrioritizedReplayBuffer(
        16, box, spaces.Discrete(2), n_steps=1, gamma=GAMMA, prioritized=False
    )
    _fill(buffer, as_dict=False)
    transitions, _ = _episode_table()
    batch = buffer.sample(256)
    for row in range(256):
        t = int(batch.observations[row, 0])
        reward, done, timeout = transitions[t]
        assert batch.rewards[row, 0].item() == reward
        assert batch.discounts[row, 0].item() == GAMMA
        assert batch.dones[row, 0].item() == float(done and not timeout)
        assert batch.next_observations[row, 0].item() == t + 100


def test_n_step_window_stops_at_newest_write_after_wrap_around() -> None:
    # capacity 4, 6 writes: slots hold t = 4, 5, 2, 3 and t = 5 is the newest. Windows from
    # t = 4 and t = 5 would run into t = 2, 3 (older data) without the newest-write stop.
    box = spaces.Box(-1000, 1000, (1,), np.float32)
    buffer = PrioritizedReplayBuffer(
        4, box, spaces.Discrete(2), n_steps=3, gamma=GAMMA, prioritized=False
    )
    for t in range(6):
        obs = np.array([[t]], dtype=np.float32)
        buffer.add(obs, obs + 100, np.array([0]), np.array([t + 1.0]), np.array([False]), [{}])
    expected = {
        2: (3 + 0.5 * 4 + 0.25 * 5, 0.125, 104),
        3: (4 + 0.5 * 5 + 0.25 * 6, 0.125, 105),
        4: (5 + 0.5 * 6, 0.25, 105),
        5: (6.0, 0.5, 105),
    }
    batch = buffer.sample(256)
    seen = set()
    for row in range(256):
        t = int(batch.observations[row, 0])
        seen.add(t)
        ret, discount, next_t = expected[t]
        assert batch.rewards[row, 0].item() == pytest.approx(ret)
        assert batch.discounts[row, 0].item() == pytest.approx(discount)
        assert batch.next_observations[row, 0].item() == next_t
        assert batch.dones[row, 0].item() == 0.0
    assert seen == set(expected)


def test_n_step_windows_are_per_env() -> None:
    # env 0 terminates at t = 1, env 1 runs on: windows never mix the two columns
    box = spaces.Box(-1000, 1000, (2,), np.float32)
    buffer = PrioritizedReplayBuffer(8, box, spaces.Discrete(2), n_envs=2, n_steps=3, gamma=GAMMA)
    for t in range(4):
        obs = np.array([[t, 0], [t, 1]], dtype=np.float32)
        rewards = np.array([1.0, 10.0])
        dones = np.array([t == 1, False])
        buffer.add(obs, obs + [100, 0], np.array([0, 1]), rewards, dones, [{}, {}])
    batch = buffer.sample(256)
    for row in range(256):
        t, env = (int(v) for v in batch.observations[row])
        if env == 0 and t == 0:
            assert batch.rewards[row, 0].item() == pytest.approx(1 + 0.5)
            assert batch.dones[row, 0].item() == 1.0
        elif env == 1 and t == 0:
            assert batch.rewards[row, 0].item() == pytest.approx(10 + 5 + 2.5)
            assert batch.dones[row, 0].item() == 0.0
            assert batch.next_observations[row].tolist() == [102.0, 1.0]
        assert batch.actions[row, 0].item() == env


# -- priorities ---------------------------------------------------------------------------------


def _small_buffer(n: int = 4, **kwargs: object) -> PrioritizedReplayBuffer:
    buffer = PrioritizedReplayBuffer(
        8, spaces.Box(-10, 10, (1,), np.float32), spaces.Discrete(2), **kwargs
    )  # type: ignore[arg-type]
    for t in range(n):
        obs = np.array([[t]], dtype=np.float32)
        buffer.add(obs, obs, np.array([0]), np.array([0.0]), np.array([False]), [{}])
    return buffer


def test_importance_weights_and_sampling_follow_priorities() -> None:
    buffer = _small_buffer(alpha=0.5, eps=1e-12)
    buffer.update_priorities(np.arange(4), np.array([1.0, 4.0, 9.0, 16.0]))
    tree = buffer.tree
    assert tree is not None
    np.testing.assert_allclose(tree[np.arange(4)], [1.0, 2.0, 3.0, 4.0])  # p ** alpha

    np.random.seed(1)  # noqa: NPY002
    batch = buffer.sample(64, beta=1.0)
    slot = batch.observations[:, 0].numpy().astype(int)
    np.testing.assert_array_equal(batch.indices, slot)
    # w_i = (N P(i))^-beta / max_j w_j = (p_i / p_min)^-beta
    np.testing.assert_allclose(batch.weights.numpy(), (slot + 1.0) ** -1.0, rtol=1e-6)
    half = buffer.sample(64, beta=0.5)
    np.testing.assert_allclose(half.weights.numpy(), (half.indices + 1.0) ** -0.5, rtol=1e-6)

    counts = np.bincount(
        np.concatenate([buffer.sample(32).indices for _ in range(600)]), minlength=4
    )
    assert chi_square(counts, np.array([1, 2, 3, 4]) / 10) < 16.266  # chi2.ppf(0.999, 3)


def test_new_transitions_get_the_largest_priority_so_far() -> None:
    buffer = _small_buffer(n=2, alpha=0.5, eps=1e-6)
    buffer.update_priorities(np.array([0, 1]), np.array([-8.0, 0.5]))  # |TD error| is used
    assert buffer.max_priority == pytest.approx(8.0 + 1e-6)
    obs = np.array([[9.0]], dtype=np.float32)
    buffer.add(obs, obs, np.array([0]), np.array([0.0]), np.array([False]), [{}])
    tree = buffer.tree
    assert tree is not None
    assert tree[2] == pytest.approx((8.0 + 1e-6) ** 0.5)
    with pytest.raises(ValueError, match=re.escape("Priorities must be finite, got nan")):
        buffer.update_priorities(np.array([0]), np.array([np.nan]))


def test_new_priorities_are_batched_but_always_visible() -> None:
    # adds queue their max-priority writes; reading the tree flushes them, and the queue stays
    # bounded when nothing samples
    buffer = PrioritizedReplayBuffer(
        4096, spaces.Box(-1, 1, (1,), np.float32), spaces.Discrete(2), n_envs=2
    )
    obs = np.zeros((2, 1), dtype=np.float32)
    for _ in range(1500):
        buffer.add(obs, obs, np.array([0, 1]), np.zeros(2), np.zeros(2, dtype=bool), [{}, {}])
    assert len(buffer._pending_positions) < 1024
    tree = buffer.tree
    assert tree is not None and tree.total == pytest.approx(3000.0) and tree.min == 1.0
    assert buffer._pending_positions == []


def test_uniform_buffer_has_unit_weights_and_no_tree() -> None:
    buffer = _small_buffer(prioritized=False)
    assert buffer.tree is None
    batch = buffer.sample(16, beta=1.0)
    assert batch.weights.tolist() == [1.0] * 16
    buffer.update_priorities(batch.indices, np.ones(16))  # a no-op, not an error


def test_reset_and_pickle_round_trip() -> None:
    buffer = _small_buffer()
    buffer.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    clone = pickle.loads(pickle.dumps(buffer))
    np.random.seed(3)  # noqa: NPY002
    first = buffer.sample(16)
    np.random.seed(3)  # noqa: NPY002
    second = clone.sample(16)
    np.testing.assert_array_equal(first.indices, second.indices)
    buffer.reset()
    assert buffer.size() == 0 and buffer.tree is not None and buffer.tree.total == 0.0
    with pytest.raises(
        ValueError,
        match=re.escape("Cannot sample 4 transitions from an empty PrioritizedReplayBuffer"),
    ):
        buffer.sample(4)


def test_buffer_errors() -> None:
    box, action = spaces.Box(-1, 1, (2,)), spaces.Discrete(2)
    with pytest.raises(
        ValueError,
        match=re.escape("PrioritizedReplayBuffer n_steps must be an integer >= 1, got 0"),
    ):
        PrioritizedReplayBuffer(8, box, action, n_steps=0)
    with pytest.raises(
        ValueError, match=re.escape("PrioritizedReplayBuffer alpha must be >= 0, got -0.5")
    ):
        PrioritizedReplayBuffer(8, box, action, alpha=-0.5)
    with pytest.raises(
        NotImplementedError, match=re.escape("does not support optimize_memory_usage=True")
    ):
        PrioritizedReplayBuffer(8, box, action, optimize_memory_usage=True)
    dict_space = spaces.Dict({"observation": box})
    with pytest.raises(
        TypeError,
        match=re.escape(
            f"PrioritizedReplayBuffer does not take Dict observations, got {dict_space}; "
            "use DictPrioritizedReplayBuffer"
        ),
    ):
        PrioritizedReplayBuffer(8, dict_space, action)
    with pytest.raises(
        TypeError,
        match=re.escape("DictPrioritizedReplayBuffer requires a Dict observation space, got Box"),
    ):
        DictPrioritizedReplayBuffer(8, box, action)  # type: ignore[arg-type]
    buffer = _small_buffer()
    with pytest.raises(ValueError, match=re.escape("beta must be in [0, 1], got 1.5")):
        buffer.sample(4, beta=1.5)


@pytest.mark.parametrize(
    "module", [sb3_initsets.common.sum_tree, sb3_initsets.common.prioritized_buffer]
)
def test_docstring_examples_run(module) -> None:
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


# -- found by mutation testing (python scripts/mutate.py per) ------------------------------------


@pytest.mark.parametrize("prioritized", [False, True])
@pytest.mark.parametrize("n_steps", [1, 3])
def test_batch_fields_are_float32_columns_for_every_window_length(
    n_steps: int, prioritized: bool
) -> None:
    # RainbowDQN builds its target from rewards + discounts * (1 - dones) * q in float32 and
    # weights each row's loss: one column per row and float32 throughout, on both paths
    box = spaces.Box(-1000, 1000, (2,), np.float32)
    buffer = PrioritizedReplayBuffer(
        16, box, spaces.Discrete(2), n_steps=n_steps, gamma=GAMMA, prioritized=prioritized
    )
    _fill(buffer, as_dict=False)
    batch = buffer.sample(32, beta=0.4)
    for field in (batch.rewards, batch.discounts, batch.dones):
        assert field.dtype == th.float32 and tuple(field.shape) == (32, 1)
    assert batch.weights.dtype == th.float32 and tuple(batch.weights.shape) == (32,)


class _Box2Env(gym.Env):
    """Only spaces: VecNormalize needs an env to wrap; the buffer test never steps it."""

    observation_space = spaces.Box(-1000, 1000, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {}


@pytest.mark.parametrize("prioritized", [False, True])
@pytest.mark.parametrize("n_steps", [1, 3])
def test_vecnormalize_statistics_reach_rewards_and_observations(
    n_steps: int, prioritized: bool
) -> None:
    # reward scale 1 / sqrt(4) = 1/2: every n-step return (a sum of scaled rewards) halves;
    # observations become (x - mean) / std with mean (1, 0) and std (2, 1)
    venv = VecNormalize(
        DummyVecEnv([_Box2Env]), training=False, clip_obs=1e6, clip_reward=1e6, epsilon=0.0
    )
    venv.obs_rms.mean = np.array([1.0, 0.0])
    venv.obs_rms.var = np.array([4.0, 1.0])
    venv.ret_rms.var = np.array(4.0)
    box = spaces.Box(-1000, 1000, (2,), np.float32)
    buffer = PrioritizedReplayBuffer(
        16, box, spaces.Discrete(2), n_steps=n_steps, gamma=GAMMA, prioritized=prioritized
    )
    _fill(buffer, as_dict=False)
    transitions, three_step = _episode_table()
    np.random.seed(0)  # noqa: NPY002
    batch = buffer.sample(256, env=venv, beta=0.4)
    seen = set()
    for row in range(256):
        x = batch.observations[row].tolist()
        t = round(2 * x[0] + 1)  # undo the normalisation of the stored obs (t, 0)
        seen.add(t)
        assert x == pytest.approx([(t - 1) / 2, 0.0])
        raw, next_t = (transitions[t][0], t) if n_steps == 1 else three_step[t][::3]
        assert batch.rewards[row, 0].item() == pytest.approx(raw / 2), t
        assert batch.next_observations[row, 0].item() == pytest.approx((next_t + 100 - 1) / 2)
    assert seen == set(range(9))


def test_uniform_sampling_reaches_every_env_of_every_step() -> None:
    # capacity 24 = 8 steps x 3 envs; 4 steps x 3 envs = 12 stored slots, each drawn with probability 1/12; the observation of
    # a row is that of its own slot (step, env)
    buffer = PrioritizedReplayBuffer(
        24, spaces.Box(-10, 10, (2,), np.float32), spaces.Discrete(3), n_envs=3, prioritized=False
    )
    for t in range(4):
        obs = np.array([[t, e] for e in range(3)], dtype=np.float32)
        buffer.add(obs, obs, np.arange(3), np.zeros(3), np.zeros(3, dtype=bool), [{}] * 3)
    np.random.seed(2)  # noqa: NPY002
    batch = buffer.sample(1200)
    step, env = np.divmod(batch.indices, 3)
    np.testing.assert_array_equal(batch.observations.numpy(), np.stack([step, env], 1))
    np.testing.assert_array_equal(batch.actions[:, 0].numpy(), env)
    counts = np.bincount(batch.indices, minlength=12)
    assert len(counts) == 12
    assert chi_square(counts, np.full(12, 1 / 12)) < 31.264  # chi2.ppf(0.999, 11)


def test_prioritized_rows_are_read_from_the_slot_their_index_names() -> None:
    # n_envs = 3: the observation, action and n-step return of each row belong to the (step, env)
    # slot that ``indices`` hands back to update_priorities, not to a random env of that step
    buffer = PrioritizedReplayBuffer(
        24, spaces.Box(-10, 10, (2,), np.float32), spaces.Discrete(3), n_envs=3, n_steps=2,
        gamma=GAMMA,
    )  # fmt: skip
    for t in range(4):
        obs = np.array([[t, e] for e in range(3)], dtype=np.float32)
        rewards = np.array([1.0, 10.0, 100.0])
        buffer.add(obs, obs, np.arange(3), rewards, np.zeros(3, dtype=bool), [{}] * 3)
    buffer.update_priorities(np.arange(12), np.arange(1.0, 13.0))
    np.random.seed(4)  # noqa: NPY002
    batch = buffer.sample(256, beta=0.5)
    step, env = np.divmod(batch.indices, 3)
    np.testing.assert_array_equal(batch.observations.numpy(), np.stack([step, env], 1))
    np.testing.assert_array_equal(batch.actions[:, 0].numpy(), env)
    # two rewards of env e (1.5 r_e) except from the newest step 3, whose window is one reward
    expected = np.array([1.0, 10.0, 100.0])[env] * np.where(step == 3, 1.0, 1.0 + GAMMA)
    np.testing.assert_allclose(batch.rewards[:, 0].numpy(), expected, rtol=1e-6)


def test_importance_weights_are_relative_to_the_smallest_priority() -> None:
    # priorities 4, 9, 16, 25 (alpha = 1, eps ~ 0), P(i) = p_i / 54, N = 4:
    # w_i = (N P(i))^-beta / max_j (N P(j))^-beta, computed here without the p_min shortcut
    buffer = _small_buffer(alpha=1.0, eps=1e-12)
    p = np.array([4.0, 9.0, 16.0, 25.0])
    buffer.update_priorities(np.arange(4), p)
    raw = (4 * p / p.sum()) ** -0.6
    np.random.seed(5)  # noqa: NPY002
    batch = buffer.sample(64, beta=0.6)
    np.testing.assert_allclose(batch.weights.numpy(), (raw / raw.max())[batch.indices], rtol=1e-6)
    assert set(batch.indices.tolist()) == {0, 1, 2, 3}


def test_beta_zero_is_accepted_and_gives_unit_weights() -> None:
    buffer = _small_buffer()
    buffer.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    assert buffer.sample(16, beta=0.0).weights.tolist() == [1.0] * 16
    with pytest.raises(ValueError, match=re.escape("beta must be in [0, 1], got -0.1")):
        buffer.sample(4, beta=-0.1)


def test_an_infinite_priority_is_refused_and_leaves_the_buffer_unchanged() -> None:
    buffer = _small_buffer(alpha=0.5, eps=1e-6)
    buffer.update_priorities(np.array([0]), np.array([3.0]))
    with pytest.raises(ValueError, match=re.escape("Priorities must be finite, got inf")):
        buffer.update_priorities(np.array([1, 2]), np.array([1.0, np.inf]))
    assert buffer.max_priority == pytest.approx(3.0 + 1e-6)


def test_priorities_given_as_a_column_are_written_per_row() -> None:
    # a per-row loss of shape (B, 1) sets one leaf per row
    buffer = _small_buffer(alpha=0.5, eps=1e-12)
    buffer.update_priorities(np.array([3, 1, 0, 2]), np.array([[16.0], [4.0], [1.0], [9.0]]))
    tree = buffer.tree
    assert tree is not None
    np.testing.assert_allclose(tree[np.arange(4)], [1.0, 2.0, 3.0, 4.0])
    assert buffer.max_priority == pytest.approx(16.0)


# -- found by mutation testing of the whole module (make mutate MUTANTS=prioritized_buffer) -------
BOX2 = spaces.Box(-1000, 1000, (2,), np.float32)
DICT2 = spaces.Dict({"observation": BOX2, "desired_goal": spaces.Box(-9, 9, (1,), np.float32)})
CLASSES = {"box": (PrioritizedReplayBuffer, BOX2), "dict": (DictPrioritizedReplayBuffer, DICT2)}


def _obs(kind: str, rows: np.ndarray) -> np.ndarray | dict[str, np.ndarray]:
    """Observations whose first coordinate is ``rows`` (one per env)."""
    x = np.stack([rows, np.zeros_like(rows)], axis=-1).astype(np.float32)
    if kind == "box":
        return x
    return {"observation": x, "desired_goal": (rows[:, None] % 3).astype(np.float32)}


@pytest.mark.parametrize("kind", list(CLASSES))
def test_settings_are_checked_with_the_class_name_and_their_ends_accepted(kind) -> None:
    cls, space = CLASSES[kind]
    name, a = cls.__name__, spaces.Discrete(2)
    bad = {
        "gamma": (1.5, f"{name} gamma must be in [0, 1], got 1.5"),
        "alpha": (-0.5, f"{name} alpha must be >= 0, got -0.5"),
        "beta": (1.5, f"{name} beta must be in [0, 1], got 1.5"),
        "eps": (0.0, f"{name} eps must be > 0, got 0.0"),
        "n_steps": (2.0, f"{name} n_steps must be an integer >= 1, got 2.0"),
    }
    for key, (value, message) in bad.items():
        with pytest.raises(ValueError, match=re.escape(message)):
            cls(8, space, a, **{key: value})
    with pytest.raises(
        ValueError, match=re.escape(f"{name} n_steps must be an integer >= 1, got True")
    ):
        cls(8, space, a, n_steps=True)
    with pytest.raises(
        NotImplementedError,
        match=re.escape(
            f"{name} does not support optimize_memory_usage=True: n-step windows read "
            "next_observations of later slots, which the memory-optimised layout overwrites"
        ),
    ):
        cls(8, space, a, optimize_memory_usage=True)
    for ends in (dict(gamma=0.0, alpha=0.0, beta=0.0), dict(gamma=1.0, beta=1.0, eps=1e-12)):
        buffer = cls(8, space, a, **ends)
        assert all(getattr(buffer, k) == v for k, v in ends.items())


@pytest.mark.parametrize("kind", list(CLASSES))
def test_defaults_and_sb3_arguments_reach_the_buffer(kind) -> None:
    cls, space = CLASSES[kind]
    buffer = cls(8, space, spaces.Discrete(2))
    assert (buffer.n_steps, buffer.gamma, buffer.alpha, buffer.beta, buffer.eps) == (
        1, 0.99, 0.5, 0.4, 1e-6,
    )  # fmt: skip
    assert buffer.tree is not None and buffer.handle_timeout_termination
    other = cls(9, space, spaces.Discrete(2), n_envs=3, handle_timeout_termination=False)
    assert other.n_envs == 3 and not other.handle_timeout_termination
    assert other.rewards.shape == (3, 3)  # SB3 splits the capacity between the envs


@pytest.mark.parametrize("kind", list(CLASSES))
def test_a_timeout_ends_an_episode_when_timeouts_are_not_handled(kind) -> None:
    # handle_timeout_termination=False: SB3 stores a cut-off as a termination (done = 1)
    cls, space = CLASSES[kind]
    for handled, done in ((True, 0.0), (False, 1.0)):
        buffer = cls(8, space, spaces.Discrete(2), handle_timeout_termination=handled)
        o = _obs(kind, np.array([0.0]))
        buffer.add(
            o, o, np.array([1]), np.array([1.0]), np.array([True]), [{"TimeLimit.truncated": True}]
        )
        assert buffer.sample(4, beta=0.4).dones.flatten().tolist() == [done] * 4


@pytest.mark.parametrize("kind", list(CLASSES))
def test_a_batch_holds_each_slots_own_action_and_its_weight_and_index(kind) -> None:
    cls, space = CLASSES[kind]
    buffer = cls(16, space, spaces.Discrete(5), n_envs=2, alpha=1.0, eps=1e-12)
    for t in range(6):  # slot (t, e) stores observation 10 t + e and action (t + e) % 5
        rows = np.array([10.0 * t, 10.0 * t + 1])
        actions = np.array([t % 5, (t + 1) % 5])
        buffer.add(
            _obs(kind, rows), _obs(kind, rows + 1000), actions, np.zeros(2), np.zeros(2), [{}, {}]
        )
    buffer.update_priorities(np.arange(12), np.arange(1.0, 13.0))
    np.random.seed(0)  # noqa: NPY002
    batch = buffer.sample(64, beta=1.0)
    x = (batch.observations["observation"] if kind == "dict" else batch.observations)[:, 0]
    t, e = (x.numpy() // 10).astype(int), (x.numpy() % 10).astype(int)
    np.testing.assert_array_equal(batch.indices, 2 * t + e)  # flat index = step * n_envs + env
    np.testing.assert_array_equal(batch.actions.flatten().numpy(), (t + e) % 5)
    p = (batch.indices + 1.0) / np.arange(1.0, 13.0).sum()  # priority proportional to index + 1
    w = (12 * p) ** -1.0
    np.testing.assert_allclose(batch.weights.numpy(), w / (12 * (1 / 78)) ** -1.0, rtol=1e-5)


@pytest.mark.parametrize("kind", list(CLASSES))
def test_a_direct_get_samples_call_fills_env_weights_and_indices(kind) -> None:
    # SB3's own uniform path calls _get_samples(batch_inds, env) without the rest
    cls, space = CLASSES[kind]
    buffer = cls(16, space, spaces.Discrete(2), n_envs=3)
    for t in range(5):
        rows = 10.0 * t + np.arange(3)
        buffer.add(
            _obs(kind, rows), _obs(kind, rows), np.zeros(3), np.zeros(3), np.zeros(3), [{}] * 3
        )
    np.random.seed(1)  # noqa: NPY002
    steps = np.array([0, 1, 2, 3, 4, 4, 3, 2])
    batch = buffer._get_samples(steps)
    x = (batch.observations["observation"] if kind == "dict" else batch.observations)[:, 0].numpy()
    envs = (x % 10).astype(int)
    np.testing.assert_array_equal(x // 10, steps)
    assert set(envs.tolist()) > {0} and set(envs.tolist()) <= {0, 1, 2}  # random envs, in range
    np.testing.assert_array_equal(batch.indices, 3 * steps + envs)
    assert batch.weights.dtype == th.float32 and batch.weights.shape == (8,)
    np.testing.assert_array_equal(batch.weights.numpy(), np.ones(8, np.float32))


def test_dict_batches_are_normalized_by_vecnormalize() -> None:
    class DictEnv(gym.Env):
        observation_space, action_space = DICT2, spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return {k: np.zeros(s.shape, np.float32) for k, s in DICT2.items()}, {}

        def step(self, action):
            return self.reset()[0], 0.0, False, False, {}

    venv = VecNormalize(
        DummyVecEnv([DictEnv]), training=False, clip_obs=1e6, clip_reward=1e6, epsilon=0.0,
        norm_obs_keys=["observation"],
    )  # fmt: skip
    venv.obs_rms["observation"].mean = np.array([1.0, 0.0])
    venv.obs_rms["observation"].var = np.array([4.0, 1.0])
    venv.ret_rms.var = np.array(4.0)
    buffer = DictPrioritizedReplayBuffer(16, DICT2, spaces.Discrete(2), n_steps=3, gamma=GAMMA)
    _fill(buffer, as_dict=True)
    transitions, three_step = _episode_table()
    np.random.seed(0)  # noqa: NPY002
    batch = buffer.sample(128, env=venv, beta=0.4)
    for row in range(128):
        x = batch.observations["observation"][row].tolist()
        t = round(2 * x[0] + 1)
        assert x == pytest.approx([(t - 1) / 2, 0.0])
        ret, _, _, next_t = three_step[t]
        assert batch.rewards[row, 0].item() == pytest.approx(ret / 2), t
        assert batch.next_observations["observation"][row, 0].item() == pytest.approx(
            (next_t + 100 - 1) / 2
        )
        assert batch.observations["desired_goal"][row, 0].item() == t % 3  # not normalized


def test_reset_forgets_the_largest_priority() -> None:
    buffer = _small_buffer(alpha=1.0)
    buffer.update_priorities(np.arange(4), np.array([5.0, 6.0, 7.0, 8.0]))
    assert buffer.max_priority == pytest.approx(8.0)
    buffer.reset()
    assert buffer.max_priority == 1.0
    obs = np.zeros((1, 1), np.float32)
    buffer.add(obs, obs, np.array([0]), np.array([0.0]), np.array([False]), [{}])
    buffer.sample(1, beta=0.4)  # new priorities are written when a batch is drawn
    assert buffer.tree[np.array([0])][0] == pytest.approx(1.0)


def test_tensors_of_a_batch_share_the_arrays_memory() -> None:
    buffer = _small_buffer()
    a = np.arange(4, dtype=np.float32)
    t = buffer._as_tensor(a)
    a[0] = 7.0
    assert t.tolist() == [7.0, 1.0, 2.0, 3.0] and t.dtype == th.float32
