"""InitSet-PointMediumMaze: the Ant maze's frame and task on gymnasium-robotics' point mass."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium_robotics.envs.maze import maps
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gym_options  # noqa: F401  (registers the ids)
from gym_options.domains.ant_maze import (
    GOAL_REGION,
    OPEN_CELLS,
    START_REGION,
    cell_centre,
    wall_overlap,
)
from gym_options.domains.point_maze import (
    BALL_RADIUS,
    PointMediumMazeEnv,
    point_from_paper_frame,
    point_to_paper_frame,
)
from tests.conftest import strict_check_env

IDS = ["InitSet-PointMediumMaze-v0", "InitSet-PointMediumMaze-Eval-v0"]


@pytest.fixture(scope="module")
def dom() -> PointMediumMazeEnv:
    return PointMediumMazeEnv()


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id: str) -> None:
    strict_check_env(gym.make(env_id))
    sb3_check_env(gym.make(env_id))


def test_same_maze_and_paper_frame_as_the_ant(dom: PointMediumMazeEnv) -> None:
    maze = dom.maze_env.maze  # gymnasium-robotics' own maze object, 1 m cells
    assert maze.maze_map == maps.MEDIUM_MAZE and maze.maze_size_scaling == 1
    mj = np.array([maze.cell_rowcol_to_xy(np.array(c)) for c in OPEN_CELLS])
    paper = point_to_paper_frame(mj)
    np.testing.assert_array_equal(paper, [cell_centre(c) for c in OPEN_CELLS])  # Ant's centres
    np.testing.assert_allclose(point_from_paper_frame(paper), mj)
    np.testing.assert_array_equal(point_to_paper_frame(maze.cell_rowcol_to_xy([1, 1])), [0, 0])
    np.testing.assert_array_equal(point_to_paper_frame(maze.cell_rowcol_to_xy([6, 6])), [20, 20])


def test_observation_and_starts(dom: PointMediumMazeEnv) -> None:
    assert len(dom.start_states) == 26 and len(PointMediumMazeEnv(eval_mode=True).start_states) == 0
    for i in (0, 25):
        obs, info = dom.reset(options={"start_state": i})
        np.testing.assert_array_equal(obs[:2], cell_centre(OPEN_CELLS[i]))
        np.testing.assert_array_equal(obs, dom.observation())
    dom.reset(options={"xy": (4.0, 8.0)})
    obs, *_ = dom.step(np.array([1.0, 1.0], np.float32))  # +x, and MuJoCo's +y = paper's -y
    assert obs[2] > 0 and obs[3] < 0 and obs[0] > 4.0 and obs[1] < 8.0
    np.testing.assert_array_equal(obs[:2], dom.achieved_goal())
    np.testing.assert_array_equal(obs, dom.observation())
    d = PointMediumMazeEnv()
    d.reset(seed=0)
    xy = np.array([d.reset()[0][:2] for _ in range(500)], dtype=np.float64)
    assert not wall_overlap(xy, BALL_RADIUS).any()
    cells = {tuple(c) for c in np.floor((xy + 6) / 4).astype(int)[:, ::-1]}
    assert cells == set(OPEN_CELLS)  # every open cell, nothing else
    e = PointMediumMazeEnv(eval_mode=True)
    e.reset(seed=1)
    starts = np.array([e.reset()[0][:2] for _ in range(50)])
    assert START_REGION.contains(starts).all()


def test_walls_stop_the_ball(dom: PointMediumMazeEnv) -> None:
    dom.reset(options={"xy": (0.0, 0.0)})
    for _ in range(80):
        obs, *_ = dom.step(np.array([1.0, 0.0], np.float32))  # east, into wall cell (1, 3)
    assert 5.0 < obs[0] < 6.0 - BALL_RADIUS + 0.05  # the wall starts at x = 6


def test_task_reward_through_gym_make() -> None:
    env = gym.make("InitSet-PointMediumMaze-v0")
    d = env.unwrapped
    obs, info = env.reset(seed=0, options={"option": "reach_goal", "start_state": 25})
    assert GOAL_REGION.contains(obs["desired_goal"])
    near = d.snapshot_at(d.task_goal + np.float32(0.1))
    env.reset(options={"option": 0, "start_state": near})
    _, r, term, _, info = env.step(np.zeros(2, np.float32))
    assert (r, term, info["is_success"], info["task_reward"]) == (0.0, True, True, 0.0)
    env.reset(options={"option": 0, "start_state": 0})
    _, r, term, _, info = env.step(np.zeros(2, np.float32))
    assert (r, term, info["task_reward"]) == (-1.0, False, -1.0)
    d2 = PointMediumMazeEnv(max_episode_steps=2)
    d2.reset(seed=0)
    outs = [d2.step(np.zeros(2)) for _ in range(2)]
    assert [o[3] for o in outs] == [False, True]


def test_snapshot_restore_replays_bit_exactly(dom: PointMediumMazeEnv) -> None:
    rng = np.random.default_rng(0)
    dom.reset(seed=3)
    for a in rng.uniform(-1, 1, (20, 2)):
        dom.step(a)
    snap = dom.get_state()
    acts = rng.uniform(-1, 1, (50, 2))
    ref = np.array([dom.step(a)[0] for a in acts])
    dom.reset(options={"start_state": snap})
    np.testing.assert_array_equal(np.array([dom.step(a)[0] for a in acts]), ref)


def test_bad_inputs(dom: PointMediumMazeEnv) -> None:
    with pytest.raises(
        ValueError,
        match=re.escape(
            "xy=(8, 0) (paper frame) is inside a wall: the ball (radius 0.4) overlaps wall cell "
            "(row 1, column 3)"
        ),
    ):
        dom.reset(options={"xy": (8.0, 0.0)})
    with pytest.raises(ValueError, match=re.escape("xy=(30, 0) (paper frame) is outside the maze")):
        dom.snapshot_at((30.0, 0.0))
    with pytest.raises(ValueError, match=re.escape("Unknown reset option 'xyz'")):
        dom.reset(options={"xyz": (0, 0)})
    with pytest.raises(ValueError, match=re.escape("action must have shape (2,), got (3,)")):
        dom.step(np.zeros(3))
    with pytest.raises(TypeError, match=re.escape("eval_mode must be a bool, got 1")):
        PointMediumMazeEnv(eval_mode=1)
