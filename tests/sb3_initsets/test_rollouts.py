"""BatchRollouts against a plain one-env-at-a-time loop written here.

The policy reads every part of the current observation (position, heading, achieved and desired
goal), so feeding it a stale observation, another rollout's row, or a wrongly aligned action
changes the trajectories.
"""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

from gym_options.domain import find_domain
from gym_options.wrappers import FixedSampler, OptionExecution
from sb3_initsets.experiments.rollouts import BatchRollouts

ENV = "InitSet-FourRooms-Symbolic-v0"
HEADINGS = {0: (1, 0), 1: (0, 1), 2: (-1, 0), 3: (0, -1)}  # MiniGrid agent_dir -> (dx, dy)


def make() -> gym.Env:
    return gym.make(ENV, horizon=25).unwrapped


def act_one(obs: dict[str, np.ndarray]) -> int:
    """Head for the goal, but turn right whenever a hash of the whole observation says so."""
    x, y, heading = np.rint(obs["observation"] * [18, 18, 3]).astype(int)
    gx, gy = np.rint(obs["desired_goal"] * 18).astype(int)
    ax, ay = np.rint(obs["achieved_goal"] * 18).astype(int)
    h = sum(np.concatenate([obs[k] for k in sorted(obs)]).tobytes()) + 7 * ax + 3 * ay
    if h % 5 == 0:
        return 1  # turn right
    dx, dy = HEADINGS[int(heading)]
    if abs(gx - x - dx) + abs(gy - y - dy) < abs(gx - x) + abs(gy - y):
        return 2  # forward
    return 0  # turn left


def act_batch(batch: dict[str, np.ndarray]) -> np.ndarray:
    n = len(batch["observation"])
    return np.array([act_one({k: v[i] for k, v in batch.items()}) for i in range(n)])


def loop_rollout(s0: int, option: int) -> dict:
    """One rollout on its own env, one step and one policy call at a time."""
    view = OptionExecution(make(), sampler=FixedSampler())
    domain = find_domain(view)
    obs, _ = view.reset(options={"option": option, "start_state": s0})
    out = {"obs": [obs], "actions": [], "rewards": [], "keys": [domain.state_key()]}
    while True:
        a = act_one(obs)
        obs, r, term, trunc, info = view.step(a)
        out["obs"].append(obs)
        out["actions"].append(a)
        out["rewards"].append(r)
        out["keys"].append(domain.state_key())
        if term or trunc:
            out.update(success=bool(info["is_success"]), terminated=bool(term))
            return out


PAIRS = [(s, o) for s in range(0, 260, 11) for o in range(4)]  # 96 pairs


@pytest.fixture(scope="module")
def expected() -> list[dict]:
    return [loop_rollout(s0, o) for s0, o in PAIRS]


# chunks with a short last one; a last chunk of one pair (96 = 5 * 19 + 1); one chunk; and
# n_envs = 1, the sequential baseline (one policy call per step per rollout)
@pytest.mark.parametrize("n_envs", [7, 19, 100, 1])
def test_batched_rollouts_equal_a_plain_loop(n_envs: int, expected: list[dict]) -> None:
    br = BatchRollouts(make, n_envs)
    trajs = br.run(PAIRS, act_batch)
    assert len(trajs) == len(PAIRS)
    spaces = br.observation_space.spaces
    for (s0, o), t, e in zip(PAIRS, trajs, expected):
        assert (t.start_state, t.option) == (s0, o)
        # the loop's own dtypes: the spaces', the action space's, float32 rewards
        assert {k: v.dtype for k, v in t.observations.items()} == {
            k: sp.dtype for k, sp in spaces.items()
        }
        assert t.actions.dtype == br.views[0].action_space.dtype == np.int64
        assert t.rewards.dtype == np.float32
        assert (t.success, t.terminated, len(t)) == (
            e["success"],
            e["terminated"],
            len(e["obs"]) - 1,
        )
        for k in t.observations:
            np.testing.assert_array_equal(t.observations[k], np.stack([x[k] for x in e["obs"]]))
        np.testing.assert_array_equal(t.actions, e["actions"])
        np.testing.assert_array_equal(t.rewards, np.asarray(e["rewards"], np.float32))
        assert t.keys == e["keys"]
        assert t.dones.tolist() == [False] * (len(t) - 1) + [e["terminated"]]
    # the comparison covers both outcomes and rollouts ending at different times
    assert 0 < sum(t.success for t in trajs) < len(trajs)
    assert len({len(t) for t in trajs}) > 5


@pytest.mark.parametrize("n_envs", [3, 1])
def test_start_observations_and_keys_match_the_loop(n_envs: int, expected: list[dict]) -> None:
    br = BatchRollouts(make, n_envs)
    obs = br.start_observations(PAIRS)
    for k in obs:
        np.testing.assert_array_equal(obs[k], np.stack([e["obs"][0][k] for e in expected]))
    assert br.start_keys(PAIRS) == [e["keys"][0] for e in expected]


def test_an_empty_pool_is_refused() -> None:
    with pytest.raises(ValueError, match=re.escape("n_envs must be >= 1, got 0")):
        BatchRollouts(make, 0)
