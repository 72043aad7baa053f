"""Property-based tests (hypothesis): large input spaces, simple invariants, plain references.

Covers the sum tree (updates and prefix-sum search), n-step windows of the prioritized buffer
over random episode boundaries and wrap-around, Equation-1 weights, the domains' goal tests and
snapshot capture/restore replays.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from gym_options.domains.four_rooms import FourRoomsEnv
from sb3_initsets.common.prioritized_buffer import PrioritizedReplayBuffer
from sb3_initsets.common.sum_tree import SumTree
from sb3_initsets.learners.classifiers import equation1_weights
from sb3_initsets.learners.toy_envs import PointMassEnv, SlipperyChainEnv

FAST = settings(max_examples=40, deadline=None)
FEW = settings(max_examples=15, deadline=None)  # for tests that step a MiniGrid env
priority = st.floats(0.0, 100.0, allow_nan=False, allow_infinity=False)


# -- sum tree -------------------------------------------------------------------------------
@st.composite
def tree_updates(draw):
    capacity = draw(st.integers(1, 70))
    branching = draw(st.integers(2, 5))
    batches = draw(
        st.lists(
            st.lists(st.tuples(st.integers(0, capacity - 1), priority), min_size=1, max_size=8),
            min_size=1,
            max_size=6,
        )
    )
    return capacity, branching, batches


@FAST
@given(tree_updates())
def test_sum_tree_total_min_and_leaves_follow_a_plain_array(case):
    capacity, branching, batches = case
    tree, leaves, written = SumTree(capacity, branching), np.zeros(capacity), set()
    for batch in batches:
        idx = np.array([i for i, _ in batch])
        val = np.array([v for _, v in batch])
        tree.update(idx, val)
        for i, v in batch:  # the last write to a leaf wins
            leaves[i] = v
            written.add(i)
        np.testing.assert_allclose(tree.total, leaves.sum(), rtol=1e-9, atol=1e-9)
        assert tree.min == min(leaves[i] for i in written)
        np.testing.assert_array_equal(tree[np.arange(capacity)], leaves)


@FAST
@given(tree_updates(), st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=20))
def test_prefix_search_returns_the_leaf_whose_interval_holds_the_target(case, fractions):
    capacity, branching, batches = case
    tree, leaves = SumTree(capacity, branching), np.zeros(capacity)
    for batch in batches:
        tree.update(np.array([i for i, _ in batch]), np.array([v for _, v in batch]))
        for i, v in batch:
            leaves[i] = v
    if leaves.sum() == 0:
        with pytest.raises(ValueError, match="Cannot sample from a SumTree whose total is 0"):
            tree.find_prefix_sum(np.array([0.0]))
        return
    targets = np.array(fractions) * tree.total
    found = tree.find_prefix_sum(targets)
    cum = np.cumsum(leaves)
    for u, j in zip(targets, found):
        assert leaves[j] > 0
        lo, hi = cum[j] - leaves[j], cum[j]
        assert lo - 1e-9 * cum[-1] <= u < hi + 1e-9 * cum[-1]
    drawn = tree.sample(16, np.random.default_rng(0))
    assert np.all(leaves[drawn] > 0)


# -- n-step windows -------------------------------------------------------------------------
@st.composite
def episodes(draw):
    n_steps = draw(st.integers(1, 4))
    capacity = draw(st.integers(3, 12))
    length = draw(st.integers(1, 30))
    steps = draw(
        st.lists(
            st.tuples(
                st.floats(-2, 2, allow_nan=False), st.sampled_from(["", "", "", "done", "timeout"])
            ),
            min_size=length,
            max_size=length,
        )
    )
    gamma = draw(st.sampled_from([0.0, 0.5, 0.9, 1.0]))
    return n_steps, capacity, steps, gamma


@FAST
@given(episodes())
def test_n_step_windows_over_random_episode_ends_and_wrap_around(case):
    n_steps, capacity, steps, gamma = case
    buf = PrioritizedReplayBuffer(
        capacity, spaces.Box(-1e3, 1e3, (1,)), spaces.Discrete(2), device="cpu",
        n_steps=n_steps, gamma=gamma, prioritized=False,
    )  # fmt: skip
    for t, (r, end) in enumerate(steps):
        obs = np.array([[t]], np.float32)
        infos = [{"TimeLimit.truncated": end == "timeout"}]
        buf.add(obs, obs + 1, np.array([0]), np.array([r]), np.array([end != ""]), infos)
    kept = list(range(max(0, len(steps) - capacity), len(steps)))  # the newest `capacity`
    slots = np.array([t % capacity for t in kept])
    batch = buf._get_samples(slots, env_indices=np.zeros(len(slots), np.int64))
    for row, t in enumerate(kept):
        ret, k, done = 0.0, 0, 0.0
        for i in range(n_steps):  # the window: same episode, stored, at most n steps
            r, end = steps[t + i]
            ret += gamma**i * r
            k = i + 1
            if end or t + i == len(steps) - 1:
                done = float(end == "done")
                break
        assert batch.observations[row, 0] == t
        assert batch.next_observations[row, 0] == t + k  # bootstraps from the window's end
        np.testing.assert_allclose(batch.rewards[row, 0], ret, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(batch.discounts[row, 0], gamma**k, rtol=1e-6)
        assert batch.dones[row, 0] == done


# -- Equation 1 -----------------------------------------------------------------------------
@FAST
@given(
    st.lists(st.tuples(st.floats(-1, 2, allow_nan=False), st.booleans()), min_size=1, max_size=40),
    st.sampled_from(["none", "negatives", "both"]),
)
def test_equation1_weights_elementwise(rows, reweight):
    v = np.array([x for x, _ in rows])
    y = np.array([b for _, b in rows])
    w = equation1_weights(v, y, reweight)
    assert w.shape == v.shape and np.all((w >= 0) & (w <= 1))
    for vi, yi, wi in zip(v, y, w):
        p = min(max(vi, 0.0), 1.0)  # V is a probability: clipped to [0, 1]
        if reweight == "none":
            expected = 1.0
        elif yi:
            expected = p if reweight == "both" else 1.0
        else:  # a negative the IVF believes in (V near 1) counts little
            expected = 1.0 - p
        assert wi == pytest.approx(expected)


# -- goal tests -----------------------------------------------------------------------------
cells = st.tuples(st.integers(0, 18), st.integers(0, 18))


@FAST
@given(cells, cells, st.floats(-0.4, 0.4))
def test_four_rooms_goal_test_is_cell_equality(a, b, jitter):
    d = _four_rooms()
    ga = np.array(a, np.float32) / 18
    gb = (np.array(b, np.float32) + jitter) / 18  # within half a cell of b
    assert bool(d.goal_reached(ga, gb)) == (a == b)
    assert bool(d.goal_reached(gb, ga)) == (a == b)
    batch = d.goal_reached(np.stack([ga, ga, gb]), np.stack([gb, ga, gb]))
    assert batch.tolist() == [a == b, True, True]


@FAST
@given(st.integers(3, 12), st.data())
def test_chain_goal_test_is_cell_equality(n, data):
    d = SlipperyChainEnv(n_states=n)
    a, b = data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, n - 1))
    ga, gb = np.array([a / (n - 1)]), np.array([b / (n - 1)])
    assert bool(d.goal_reached(ga, gb)) == (a == b)


@FAST
@given(
    st.lists(st.floats(-1, 1), min_size=2, max_size=2),
    st.lists(st.floats(-1, 1), min_size=2, max_size=2),
)
def test_point_mass_goal_test_is_a_euclidean_ball(a, b):
    d = PointMassEnv()
    dist = float(np.linalg.norm(np.array(a, np.float32) - np.array(b, np.float32)))
    if abs(dist - d.goal_tolerance) > 1e-5:  # away from float ties on the boundary
        assert bool(d.goal_reached(np.array(a), np.array(b))) == (dist < d.goal_tolerance)


# -- snapshots ------------------------------------------------------------------------------
_DOMAINS: dict[str, FourRoomsEnv] = {}


def _four_rooms() -> FourRoomsEnv:
    if "fr" not in _DOMAINS:
        _DOMAINS["fr"] = FourRoomsEnv(obs_type="symbolic")
    return _DOMAINS["fr"]


actions = st.lists(st.integers(0, 2), min_size=0, max_size=12)


@FEW
@given(st.integers(0, 259), actions, actions)
def test_four_rooms_restore_replays_the_same_future(s0, prefix, suffix):
    d = _four_rooms()
    d.reset(options={"start_state": s0})
    for a in prefix:
        d.step(a)
    snap = d.get_state()
    first = [d.step(a)[0] for a in suffix]
    end = d.get_state()
    d.reset(options={"start_state": (s0 + 1) % 260})  # somewhere else entirely
    d.set_state(snap)
    assert d.get_state().state == snap.state  # Snapshots compare by identity, payloads by value
    again = [d.step(a)[0] for a in suffix]
    np.testing.assert_array_equal(np.array(first).reshape(-1), np.array(again).reshape(-1))
    assert d.get_state().state == end.state


@FAST
@given(
    st.integers(0, 24),
    st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2), max_size=15),
    st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2), min_size=1, max_size=15),
)
def test_point_mass_restore_replays_the_same_future(s0, prefix, suffix):
    d = PointMassEnv()
    d.reset(seed=0, options={"start_state": s0})
    for a in prefix:
        d.step(np.array(a, np.float32))
    snap = d.get_state()
    first = [d.step(np.array(a, np.float32))[0] for a in suffix]
    d.reset(options={"start_state": (s0 + 7) % 25})
    d.set_state(snap)
    again = [d.step(np.array(a, np.float32))[0] for a in suffix]
    np.testing.assert_array_equal(np.array(first), np.array(again))
