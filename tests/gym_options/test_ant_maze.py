"""InitSet-AntMediumMaze: frame, start states, reward, snapshots, options, HER training."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium_robotics.envs.maze import maps
from stable_baselines3 import TD3, HerReplayBuffer
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gym_options  # noqa: F401  (registers the ids)
from gym_options import FixedSampler, Option, OptionExecution
from gym_options.domains.ant_maze import (
    GOAL_REGION,
    GOAL_TOLERANCE,
    MEDIUM_MAZE,
    OPEN_CELLS,
    START_REGION,
    AntMediumMazeEnv,
    cell_centre,
    from_paper_frame,
    to_paper_frame,
    wall_overlap,
)
from gym_options.domains.four_rooms import FourRoomsEnv
from tests.conftest import strict_check_env

IDS = ["InitSet-AntMediumMaze-v0", "InitSet-AntMediumMaze-Eval-v0"]


@pytest.fixture(scope="module")
def dom() -> AntMediumMazeEnv:
    return AntMediumMazeEnv()


def _rollout(d: AntMediumMazeEnv, actions: np.ndarray) -> np.ndarray:
    out = []
    for a in actions:
        d.step(a)
        out.append(np.concatenate([d.ant.data.qpos, d.ant.data.qvel]))
    return np.array(out)


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id: str) -> None:
    strict_check_env(gym.make(env_id))
    sb3_check_env(gym.make(env_id))


def test_paper_frame_against_the_maze_map(dom: AntMediumMazeEnv) -> None:
    assert [list(r) for r in MEDIUM_MAZE] == maps.MEDIUM_MAZE
    maze = dom.maze_env.maze  # gymnasium-robotics' own maze object
    assert maze.maze_map == maps.MEDIUM_MAZE and maze.maze_size_scaling == 4
    assert len(OPEN_CELLS) == 26 == len(maze.unique_reset_locations)
    mj = np.array([maze.cell_rowcol_to_xy(np.array(c)) for c in OPEN_CELLS])
    paper = to_paper_frame(mj)  # vectorised over points
    np.testing.assert_array_equal(paper, [cell_centre(c) for c in OPEN_CELLS])
    np.testing.assert_array_equal(from_paper_frame(paper), mj)
    # the paper's task: start cell (1, 1) at (0, 0) bottom left, goal cell (6, 6) at (20, 20) top right
    np.testing.assert_array_equal(to_paper_frame(maze.cell_rowcol_to_xy(np.array([1, 1]))), [0, 0])
    np.testing.assert_array_equal(
        to_paper_frame(maze.cell_rowcol_to_xy(np.array([6, 6]))), [20, 20]
    )
    assert paper.min() == 0 and paper.max() == 20
    assert to_paper_frame(np.zeros((3, 4, 2))).shape == (3, 4, 2)
    # walls: the paper-frame cell lookup agrees with the map
    assert not wall_overlap(paper).any() and not wall_overlap(paper, 0.0).any()
    assert wall_overlap(np.array([[8.0, 0.0], [-4.0, 0.0], [0.0, 1.8], [1.8, 0.0]])).tolist() == [
        True,  # cell (1, 3)
        True,  # cell (1, 0), the outer wall
        False,  # cell (2, 1) is open
        False,  # cell (1, 2) is open
    ]


def test_observation_is_the_state_in_the_paper_frame(dom: AntMediumMazeEnv) -> None:
    snap = dom.snapshot_at((4.0, 8.0))
    qvel = np.zeros(14)
    qvel[:2] = (1.5, 2.0)
    moving = snap.state.replace(qvel=qvel)
    dom.set_state(type(snap)(dom.snapshot_domain, moving))
    obs = dom._observe()
    q = dom.ant.data.qpos
    np.testing.assert_array_equal(q[:2], from_paper_frame([4.0, 8.0]))
    np.testing.assert_array_equal(obs[:2], [4.0, 8.0])
    np.testing.assert_array_equal(obs[2:15], q[2:].astype(np.float32))
    np.testing.assert_array_equal(obs[15:17], [1.5, -2.0])  # MuJoCo's y axis is flipped
    np.testing.assert_array_equal(obs[:2], dom.achieved_goal())
    assert AntMediumMazeEnv(include_cfrc_ext_in_observation=True).observation_space.shape == (107,)


def test_start_states_are_the_open_cell_centres(dom: AntMediumMazeEnv) -> None:
    assert len(dom.start_states) == 26
    for i, c in enumerate(OPEN_CELLS):
        obs, info = dom.reset(options={"start_state": i})
        assert info["start_state"] == i
        np.testing.assert_array_equal(dom.xy, cell_centre(c))
        assert dom.ant.data.qpos[2] == 0.75 and not dom.ant.data.qvel.any()
    assert len(AntMediumMazeEnv(eval_mode=True).start_states) == 0


def test_training_starts_cover_every_open_cell() -> None:
    d = AntMediumMazeEnv()
    d.reset(seed=0)
    xy = np.array([d.reset()[0][:2] for _ in range(2600)], dtype=np.float64)
    cells = np.floor((xy + 6) / 4).astype(int)[:, ::-1]  # (row, column)
    counts = {c: 0 for c in OPEN_CELLS}
    for c in map(tuple, cells):
        counts[c] += 1  # KeyError if a start fell in a wall cell
    assert min(counts.values()) > 60 and max(counts.values()) < 140  # ~100 each
    off = xy - np.array([cell_centre(tuple(c)) for c in cells])
    assert np.abs(off).max() <= 1.0 and np.abs(off).max() > 0.95
    assert not wall_overlap(xy).any()


@pytest.mark.parametrize("how", ["domain", "view"])
def test_eval_starts_in_the_start_region(how: str) -> None:
    if how == "domain":
        env = AntMediumMazeEnv(eval_mode=True)
        env.reset(seed=1)
        outs = [env.reset() for _ in range(200)]
        starts = [o[:2] for o, _ in outs]
        goals = [info["task_goal"] for _, info in outs]
    else:
        env = gym.make("InitSet-AntMediumMaze-Eval-v0")
        env.reset(seed=1)
        outs = [env.reset() for _ in range(200)]
        starts = [o["achieved_goal"] for o, _ in outs]
        goals = [o["desired_goal"] for o, _ in outs]
        assert all(info["start_state"] == -1 for _, info in outs)
    starts = np.array(starts)
    assert START_REGION.contains(starts).all() and np.ptp(starts, axis=0).min() > 0.4
    assert GOAL_REGION.contains(np.array(goals)).all()


def test_reward_and_success_on_hand_placed_states(dom: AntMediumMazeEnv) -> None:
    zero = np.zeros(8, dtype=np.float32)
    place = (19.0, 20.0)
    dom.reset(options={"xy": place})
    dom.step(zero)
    after = dom.xy.copy()  # where one still step from `place` ends (the ant settles a little)
    for dx, reached in [(0.49, True), (-0.49, True), (0.51, False), (0.0, True)]:
        dom.reset_to_xy(place)
        dom.task_goal = (after + (dx, 0.0)).astype(np.float32)
        obs, r, term, trunc, info = dom.step(zero)
        np.testing.assert_array_equal(dom.xy, after)  # the same replay every time
        assert (r, term, trunc, info["task_success"]) == (
            (0.0, True, False, True) if reached else (-1.0, False, False, False)
        ), dx
    ag = np.array([[20.0, 20.0], [20.0, 20.49], [20.0, 20.5], [20.3, 20.4]], np.float32)
    np.testing.assert_array_equal(dom.goal_reached(ag, np.array([20.0, 20.0])), [1, 1, 0, 1])
    assert GOAL_TOLERANCE == 0.5


def test_truncation_after_max_episode_steps() -> None:
    d = AntMediumMazeEnv(max_episode_steps=3)
    d.reset(seed=0)
    outs = [d.step(d.action_space.sample()) for _ in range(3)]
    assert [o[1] for o in outs] == [-1.0] * 3 and [o[3] for o in outs] == [False, False, True]


def test_view_rewards_follow_the_task(dom: AntMediumMazeEnv) -> None:
    zero = np.zeros(8, dtype=np.float32)
    for reward_type, (hit, miss) in [("sparse", (1.0, 0.0)), ("negative", (0.0, -1.0))]:
        view = OptionExecution(AntMediumMazeEnv(horizon=2), reward_type=reward_type)
        d = view.unwrapped
        obs, info = view.reset(seed=0, options={"option": "reach_goal", "start_state": 25})
        # reach_goal pursues the task goal drawn by this reset, inside the goal region
        np.testing.assert_array_equal(obs["desired_goal"], info["task_goal"])
        assert GOAL_REGION.contains(obs["desired_goal"])
        near_goal = d.snapshot_at(d.task_goal + np.float32(0.1))
        obs, info = view.reset(options={"option": 0, "start_state": near_goal})
        obs, r, term, trunc, info = view.step(zero)
        assert (r, term, info["is_success"], info["task_reward"]) == (hit, True, True, 0.0)
        view.reset(options={"option": 0, "start_state": 0})  # (0, 0): far from the goal
        outs = [view.step(zero) for _ in range(2)]
        assert [o[1] for o in outs] == [miss, miss] and [o[3] for o in outs] == [False, True]
        assert [o[4]["task_reward"] for o in outs] == [-1.0, -1.0]
        ag = np.array([[20.0, 20.0], [0.0, 0.0]], np.float32)
        dg = np.array([[20.2, 20.0], [20.0, 20.0]], np.float32)
        np.testing.assert_array_equal(view.compute_reward(ag, dg, [{}] * 2), [hit, miss])


def test_snapshot_restore_replays_bit_exactly(dom: AntMediumMazeEnv) -> None:
    rng = np.random.default_rng(0)
    dom.reset(seed=3)
    _rollout(dom, rng.uniform(-1, 1, (30, 8)))
    snap = dom.get_state()
    acts = rng.uniform(-1, 1, (80, 8))
    ref = _rollout(dom, acts)
    _rollout(dom, rng.uniform(-1, 1, (20, 8)))
    obs, info = dom.reset(options={"start_state": snap})
    assert info["start_state"] == -1
    np.testing.assert_array_equal(_rollout(dom, acts), ref)
    # through the view, and from an xy reset
    view = OptionExecution(dom)
    view.reset(options={"option": 0, "start_state": snap})
    np.testing.assert_array_equal(_rollout(dom, acts), ref)
    dom.reset_to_xy((12.0, 4.5))
    a = _rollout(dom, acts)
    dom.reset(options={"xy": (12.0, 4.5)})
    np.testing.assert_array_equal(_rollout(dom, acts), a)


def test_runtime_option_with_custom_termination() -> None:
    env = gym.make("InitSet-AntMediumMaze-v0")
    d = env.unwrapped
    o = d.add_option(
        Option(
            "east_of_x3",
            goal=lambda rng: np.array([rng.uniform(3, 5), 0.0], np.float32),
            horizon=4,
            termination=lambda dom, goal: bool(dom.xy[0] > 3.0),
        )
    )
    assert o == 1 and d.option_names == ["reach_goal", "east_of_x3"]
    zero = np.zeros(8, dtype=np.float32)
    obs, info = env.reset(seed=0, options={"option": "east_of_x3", "start_state": 1})  # (4, 0)
    assert info["option"] == 1 and 3 <= obs["desired_goal"][0] <= 5
    obs, r, term, trunc, info = env.step(zero)
    assert (r, term, trunc, info["is_success"]) == (0.0, True, False, True)  # gym.make: -1 / 0
    env.reset(options={"option": 1, "start_state": 0})  # (0, 0): never east of x = 3 in 4 steps
    outs = [env.step(zero) for _ in range(4)]
    assert not any(o[4]["is_success"] for o in outs) and outs[-1][3]
    # the view's sampler now cycles over both options
    env.reset(seed=0)
    assert {env.reset()[1]["option"] for _ in range(4)} == {0, 1}


def test_td3_her_trains_on_the_view_with_relabelled_rewards() -> None:
    """The paper's protocol: random training starts, the -1/0 task reward, TD3 + HER. Too short
    to learn (300 steps): it checks that training runs and HER's rewards are right."""
    env = OptionExecution(
        gym.make("InitSet-AntMediumMaze-v0", horizon=20).unwrapped,
        sampler=FixedSampler(option=0, start_state=None),
        reward_type="negative",
    )
    model = TD3(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=50,  # past the end of the first (20-step) episode
        batch_size=32,
        policy_kwargs={"net_arch": [16, 16]},
        seed=0,
    )
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(300)
    assert model.num_timesteps == 300 and model.replay_buffer.size() == 300
    assert any(not th.equal(a, b) for a, b in zip(before, model.actor.parameters()))
    batch = model.replay_buffer.sample(256)
    rewards = batch.rewards.numpy().ravel()
    expect = env.compute_reward(
        batch.next_observations["achieved_goal"].numpy(),
        batch.observations["desired_goal"].numpy(),
        None,
    )
    np.testing.assert_array_equal(rewards, expect)
    assert set(np.unique(rewards)) <= {-1.0, 0.0} and (rewards == 0).any()  # HER relabels hits
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (8,)


def test_bad_inputs(dom: AntMediumMazeEnv) -> None:
    with pytest.raises(
        ValueError,
        match=re.escape(
            "xy=(8, 0) (paper frame) is inside a wall: the ant's torso (radius 0.25) overlaps "
            "wall cell (row 1, column 3) of the maze"
        ),
    ):
        dom.reset_to_xy((8.0, 0.0))
    with pytest.raises(ValueError, match=re.escape("xy=(5.9, 0) (paper frame) is inside a wall")):
        dom.snapshot_at((5.9, 0.0))  # the centre is open, the torso is not
    with pytest.raises(ValueError, match=re.escape("xy=(30, 0) (paper frame) is outside the maze")):
        dom.reset(options={"xy": (30, 0)})
    with pytest.raises(ValueError, match=re.escape("xy must be a finite (x, y) pair")):
        dom.reset_to_xy((np.nan, 1.0))
    with pytest.raises(ValueError, match=re.escape("Unknown reset option 'xyz'")):
        dom.reset(options={"xyz": (0, 0)})
    with pytest.raises(ValueError, match=re.escape("'xy' and 'start_state' are exclusive")):
        dom.reset(options={"xy": (0, 0), "start_state": 0})
    with pytest.raises(ValueError, match=re.escape("start_state index 26 is outside S0 (0..25)")):
        dom.reset(options={"start_state": 26})
    with pytest.raises(ValueError, match=re.escape("This env has no start states S0")):
        AntMediumMazeEnv(eval_mode=True).reset(options={"start_state": 0})
    with pytest.raises(ValueError, match=re.escape("Snapshot from another env")):
        dom.reset(options={"start_state": FourRoomsEnv(obs_type="symbolic").start_states[0]})
    wall = dom.start_states[0].state.replace(
        qpos=np.r_[from_paper_frame([8.0, 0.0]), 0.75, 1, [0] * 11]
    )
    with pytest.raises(ValueError, match=re.escape("xy=(8, 0) (paper frame) is inside a wall")):
        dom.set_state(type(dom.start_states[0])(dom.snapshot_domain, wall))
    dom.reset(options={"start_state": 0})
    with pytest.raises(ValueError, match=re.escape("action must have shape (8,), got (3,)")):
        dom.step(np.zeros(3))
    with pytest.raises(TypeError, match=re.escape("eval_mode must be a bool, got 'yes'")):
        AntMediumMazeEnv(eval_mode="yes")
    with pytest.raises(ValueError, match=re.escape("horizon must be a positive int, got 0")):
        AntMediumMazeEnv(horizon=0)
    with pytest.raises(ValueError, match=re.escape("Unknown reward_type 'negativ'")):
        OptionExecution(dom, reward_type="negativ")
    with pytest.raises(ValueError, match=re.escape("to_paper_frame expects points with a last")):
        to_paper_frame([1.0, 2.0, 3.0])
