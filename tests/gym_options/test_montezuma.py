"""InitSet-MontezumaRevenge: env checks, start states, option demos, deaths, errors, replays."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gym_options
from gym_options.domains.montezuma import (
    FLOOR_Y,
    OPTION_TARGETS,
    RAM,
    SKULL_X_OFFSET,
    START_STATES_FILE,
    MontezumaRevengeEnv,
    load_option_demos,
)
from tests.conftest import strict_check_env

pytest.importorskip("ale_py")
ID = "InitSet-MontezumaRevenge-v0"


@pytest.fixture(scope="module")
def env() -> gym.Env:
    return gym.make(ID)


@pytest.fixture(scope="module")
def data() -> dict[str, np.ndarray]:
    from importlib import resources

    path = resources.files("gym_options.data").joinpath(START_STATES_FILE)
    with resources.as_file(path) as p, np.load(p) as z:
        return {k: z[k] for k in z.files}


def test_check_env() -> None:
    strict_check_env(gym.make(ID))
    sb3_check_env(gym.make(ID))


def test_spaces(env: gym.Env) -> None:
    d: MontezumaRevengeEnv = env.unwrapped
    assert d.action_space == gym.spaces.Discrete(18)
    assert d.observation_space == gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    assert env.observation_space["desired_goal"] == d.goal_space
    assert d.option_names == list(OPTION_TARGETS)
    # SB3 sees a channel-first image: CnnPolicy / MultiInputPolicy use it without a transpose
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first

    sub = env.observation_space["observation"]
    assert is_image_space(sub) and is_image_space_channels_first(sub)


def test_every_start_state_restores_exactly(env: gym.Env, data: dict) -> None:
    d: MontezumaRevengeEnv = env.unwrapped
    n = len(d.start_states)
    assert 40 <= n == len(data["ram"])
    positions = set()
    for i in range(n):
        obs, info = env.reset(options={"option": 0, "start_state": i})
        assert info["start_state"] == i
        ram = data["ram"][i]
        np.testing.assert_array_equal(d.ale.getRAM(), ram)
        x, y = d.player_xy
        assert (x, y) == (ram[RAM["x"]], ram[RAM["y"]]) and d.start_states[
            i
        ].label == f"x={x} y={y}"
        # the S0 filter: room 1, 5 lives, no key, on a floor, away from the skull
        assert ram[RAM["room"]] == 1 and d.lives == 5 and not d.has_key and y in FLOOR_Y
        assert ram[RAM["jump"]] == 255 and ram[RAM["fall"]] == 0
        if y == FLOOR_Y[0]:
            assert abs(x - (int(ram[RAM["skull_x"]]) + SKULL_X_OFFSET)) >= 24
        # a fresh stack of the restored frame
        for k in range(4):
            np.testing.assert_array_equal(obs["observation"][k], data["frames"][i])
        np.testing.assert_allclose(obs["achieved_goal"], [x / 255, y / 255, 0.0], atol=1e-7)
        positions.add((x, y))
    assert len(positions) == n
    # the floors and the ladder ends are covered
    ys = {y for _, y in positions}
    assert ys == set(FLOOR_Y)
    for ladder in [(21, 148), (21, 192), (133, 148), (133, 192), (77, 192), (77, 235)]:
        assert min(abs(x - ladder[0]) for x, y in positions if y == ladder[1]) <= 4, ladder


def test_start_states_replay_from_a_new_game(data: dict) -> None:
    """The generator's recorded play from a new game reaches each shipped state bit for bit."""
    d = MontezumaRevengeEnv(start_states=())
    lengths, actions = data["trajectory_lengths"], data["trajectories"]
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    for i in np.linspace(0, len(lengths) - 1, 6).astype(int):
        d.reset(seed=0)
        for a in actions[offsets[i] : offsets[i + 1]]:
            d.step(a)
        np.testing.assert_array_equal(d.ale.getRAM(), data["ram"][i])
        np.testing.assert_array_equal(d.frame_stack[-1], data["frames"][i])


@pytest.mark.parametrize("option", list(OPTION_TARGETS))
def test_option_demo_succeeds_on_its_last_step(env: gym.Env, option: str) -> None:
    demo = load_option_demos()[option]
    env.reset(options={"option": option, "start_state": demo["start_state"]})
    d: MontezumaRevengeEnv = env.unwrapped
    actions = demo["actions"]
    for t, a in enumerate(actions):
        _, reward, terminated, truncated, info = env.step(a)
        last = t == len(actions) - 1
        assert info["is_success"] is last and terminated is last and not truncated, (t, info)
        assert reward == (1.0 if last else 0.0)
    assert not d.failed() and d.lives == 5
    if option == "get_key":
        assert d.has_key
    else:
        tx, ty, _ = OPTION_TARGETS[option]
        x, y = d.player_xy
        assert abs(x - tx) <= 6.5 and abs(y - ty) <= 4.5
        # another option's region is not this one's success
        other = "left_door" if option != "left_door" else "right_door"
        assert not d.termination(d.option_index(other), d.options[d.option_index(other)].goal)


def _index_of(d: MontezumaRevengeEnv, x_range: range, y: int) -> int:
    for i, s in enumerate(d.start_states):  # labels are "x=.. y=.."
        sx, sy = (int(v.split("=")[1]) for v in s.label.split())
        if sx in x_range and sy == y:
            return i
    raise LookupError((x_range, y))


def test_death_ends_the_rollout_as_a_failure(env: gym.Env) -> None:
    d: MontezumaRevengeEnv = env.unwrapped
    i = _index_of(d, range(77, 90), 235)  # the middle platform: walking right falls to death
    env.reset(options={"option": "bottom_right", "start_state": i})
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(3)  # RIGHT
        if terminated or truncated:
            break
    assert terminated and not truncated and not info["is_success"] and reward == 0.0
    assert d.failed() and d.lives == 4
    # a dead player reaches nothing, even a goal equal to where it lies
    goal = d.achieved_goal()
    assert d.goal_reached(goal, goal) and not d.termination(0, goal)


def test_goal_reached_regions_and_key_flag(env: gym.Env) -> None:
    d: MontezumaRevengeEnv = env.unwrapped
    g = np.array([100 / 255, 192 / 255, 0.0], np.float32)
    achieved = np.array(
        [
            [106 / 255, 192 / 255, 0.0],  # 6 px off in x: inside
            [107 / 255, 192 / 255, 0.0],  # 7 px: outside
            [100 / 255, 196 / 255, 1.0],  # 4 px in y, holding the key: inside
            [100 / 255, 197 / 255, 0.0],  # 5 px in y: outside
        ],
        np.float32,
    )
    np.testing.assert_array_equal(d.goal_reached(achieved, g), [True, False, True, False])
    key_goal = d.options[d.option_index("get_key")].goal
    np.testing.assert_array_equal(d.goal_reached(achieved, key_goal), [False, False, True, False])
    np.testing.assert_array_equal(
        env.unwrapped.goal_reached(achieved, np.stack([g, key_goal, key_goal, g])),
        [True, False, True, False],
    )


def test_bad_indices_raise_clear_errors(env: gym.Env) -> None:
    n = len(env.unwrapped.start_states)
    with pytest.raises(
        ValueError, match=re.escape("option index 5 is out of range: this env has 5 options (0..4)")
    ):
        env.reset(options={"option": 5, "start_state": 0})
    with pytest.raises(ValueError, match=re.escape("Unknown option 'get_keys'")):
        env.reset(options={"option": "get_keys", "start_state": 0})
    for bad in (n, -1):
        with pytest.raises(
            ValueError, match=re.escape(f"start_state index {bad} is outside S0 (0..{n - 1})")
        ):
            env.reset(options={"option": 0, "start_state": bad})
    env.reset(options={"option": 0, "start_state": 0})
    msg = "action 18 is not in the action space Discrete(18): expected an int in 0..17"
    with pytest.raises(ValueError, match=re.escape(msg)):
        env.step(18)  # the view checks actions first
    with pytest.raises(ValueError, match=re.escape("action 18 is outside Discrete(18)")):
        env.unwrapped.step(18)  # the domain too, for direct users
    with pytest.raises(
        ValueError, match=re.escape("repeat_action_probability must be in [0, 1], got 1.5")
    ):
        MontezumaRevengeEnv(repeat_action_probability=1.5, start_states=())
    with pytest.raises(ValueError, match=re.escape("Snapshot from another env")):
        env.unwrapped.set_state(gym_options.Snapshot("InitSet-FourRooms(layout_seed=0)", None))


def _rollout(env: gym.Env, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = env.unwrapped
    frames, rams = [], []
    for a in actions:
        obs = env.step(int(a))[0]
        frames.append(obs["observation"] if isinstance(obs, dict) else obs)
        rams.append(d.ale.getRAM())
    return np.array(frames), np.array(rams)


def test_replay_after_restore_is_exact(env: gym.Env) -> None:
    d: MontezumaRevengeEnv = env.unwrapped
    actions = np.random.default_rng(0).integers(0, 18, 60)
    env.reset(options={"option": 0, "start_state": 3})
    a = _rollout(env, actions)
    env.reset(options={"option": 0, "start_state": 3})
    b = _rollout(env, actions)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert len({r.tobytes() for r in a[1]}) > 5  # the player actually moved
    # mid-episode snapshots restore the whole stack: set_state then the same actions
    snap = d.get_state()
    c = _rollout(d, actions)
    d.set_state(snap)
    e = _rollout(d, actions)
    np.testing.assert_array_equal(c[0], e[0])
    np.testing.assert_array_equal(c[1], e[1])


def test_sticky_actions_replay_with_the_rng_in_the_snapshot() -> None:
    d = MontezumaRevengeEnv(repeat_action_probability=0.25)
    d.reset(seed=1, options={"start_state": 5})
    assert d.backend.include_rng
    actions = np.random.default_rng(1).integers(0, 18, 60)
    _rollout(d, actions[:10])
    snap = d.get_state()
    a = _rollout(d, actions)
    d.set_state(snap)
    b = _rollout(d, actions)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[0], b[0])


def test_seeded_reset_samples_the_same_start_state(env: gym.Env) -> None:
    picks = []
    for _ in range(2):
        env.reset(seed=7)
        picks.append([env.reset()[1]["start_state"] for _ in range(5)])
    assert picks[0] == picks[1] and len(set(picks[0])) > 1


def test_render_shows_the_restored_screen() -> None:
    d = MontezumaRevengeEnv(render_mode="rgb_array")
    d.reset(options={"start_state": 0})
    a = d.render()
    assert a.shape == (210, 160, 3)
    d.reset(options={"start_state": len(d.start_states) - 1})
    b = d.render()
    assert not np.array_equal(a, b)
    d.reset(options={"start_state": 0})
    np.testing.assert_array_equal(d.render(), a)
