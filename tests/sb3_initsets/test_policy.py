"""The accuracy experiment's option policy: batched acting and trajectory insertion with HER."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sb3_initsets.experiments.policy import GoalPolicy
from sb3_initsets.experiments.rollouts import Trajectory

ENV = "InitSet-FourRooms-Symbolic-v0"


def make_traj(
    cells: list[tuple[int, int]], goal: tuple[int, int], *, terminated: bool
) -> Trajectory:
    pos = np.array(cells, np.float32) / 18
    T = len(cells) - 1
    obs = np.concatenate([pos, np.zeros((T + 1, 1), np.float32)], axis=1)
    return Trajectory(
        start_state=0,
        option=0,
        observations={
            "observation": obs,
            "achieved_goal": pos,
            "desired_goal": np.repeat(np.array([goal], np.float32) / 18, T + 1, axis=0),
        },
        actions=np.full(T, 2),
        rewards=np.array([0.0] * (T - 1) + [float(terminated)], np.float32),
        success=terminated,
        keys=[None] * (T + 1),
        terminated=terminated,
    )


@pytest.fixture(scope="module")
def view() -> gym.Env:
    return gym.make(ENV)


def policy(view: gym.Env, agent: str, her_k: int) -> GoalPolicy:
    d = view.unwrapped
    return GoalPolicy(
        view.observation_space,
        view.action_space,
        d.goal_reached,
        agent=agent,
        her_k=her_k,
        buffer_size=1000,
        learning_starts=2,
        net_arch=[8],
        seed=0,
    )


def test_dqn_buffer_gets_trajectory_and_her_relabels(view) -> None:
    p = policy(view, "dqn", her_k=2)
    tr = make_traj([(1, 1), (2, 1), (3, 1), (4, 1)], goal=(5, 5), terminated=False)
    assert p.add([tr]) == 3 * (1 + 2)
    buf = p.model.replay_buffer
    assert buf.size() == 9
    np.testing.assert_array_equal(buf.rewards[:3, 0], [0, 0, 0])  # the real goal is never reached
    np.testing.assert_array_equal(buf.dones[:3, 0], [0, 0, 0])  # truncated: bootstrap
    # relabelled goals are achieved later in the same rollout; reward 1 exactly where reached
    goals = buf.observations["desired_goal"][3:9, 0]
    reached = np.all(np.isclose(buf.next_observations["observation"][3:9, 0, :2], goals), axis=1)
    np.testing.assert_array_equal(buf.rewards[3:9, 0], reached.astype(np.float32))
    np.testing.assert_array_equal(buf.dones[3:9, 0], reached.astype(np.float32))
    assert reached.any()
    assert "achieved_goal" not in buf.observations  # pi(s, g) sees the state and the goal only
    assert p.update(5) is not None


def test_rainbow_buffer_marks_every_rollout_end(view) -> None:
    p = policy(view, "rainbow", her_k=0)
    a = make_traj([(1, 1), (2, 1), (3, 1)], goal=(5, 5), terminated=False)
    b = make_traj([(4, 5), (5, 5)], goal=(5, 5), terminated=True)
    p.add([a, b])
    buf = p.model.replay_buffer
    # rollout ends are episode ends for the n-step buffer; the horizon cut is a timeout
    np.testing.assert_array_equal(buf.dones[:3, 0], [0, 1, 1])
    np.testing.assert_array_equal(buf.timeouts[:3, 0], [0, 1, 0])
    p.update(3, progress_remaining=0.0)
    assert p.model._current_progress_remaining == 0.0


def test_act_is_one_batched_epsilon_greedy_call(view) -> None:
    p = policy(view, "dqn", her_k=0)
    obs = {
        k: np.stack([view.observation_space[k].sample() for _ in range(64)])
        for k in view.observation_space.spaces
    }
    greedy = p.greedy(obs)
    assert greedy.shape == (64,)
    np.testing.assert_array_equal(p.act(obs, 0.0), greedy)
    assert (p.act(obs, 1.0) != greedy).any()
