"""SumTree sampling details that proportionality tests cannot see (found by mutation testing)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sb3_initsets.common.sum_tree import SumTree


def _uniform_tree(n: int) -> SumTree:
    tree = SumTree(n)
    tree.update(np.arange(n), np.ones(n))
    return tree


def test_sampling_uses_the_given_generator_and_leaves_the_global_one_alone():
    tree = _uniform_tree(1000)
    np.random.seed(0)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a = tree.sample(32, np.random.default_rng(5))
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    np.testing.assert_array_equal(a, tree.sample(32, np.random.default_rng(5)))
    assert not np.array_equal(a, tree.sample(32, np.random.default_rng(6)))


def test_each_stratum_gets_its_own_uniform_draw():
    # 10 strata of 100 equal leaves: a shared offset would put every draw at the same
    # position inside its stratum (systematic sampling), which is still proportional per draw
    tree = _uniform_tree(1000)
    for rng in (np.random.default_rng(1), None):
        idx = tree.sample(10, rng)
        np.testing.assert_array_equal(idx // 100, np.arange(10))  # one draw per stratum
        assert len(set((idx % 100).tolist())) > 5


def test_prefix_search_takes_integer_targets():
    tree = SumTree(4)
    tree.update(np.arange(4), np.array([1.0, 0.0, 3.0, 0.5]))
    assert tree.find_prefix_sum(np.array([0, 1, 3, 4])).tolist() == [0, 2, 2, 3]


def test_the_tree_has_the_fewest_levels_that_hold_its_capacity():
    # branching ** depth >= capacity with depth minimal; every level sized branching ** l
    for capacity, branching, depth in [
        (1, 16, 0),
        (16, 16, 1),
        (17, 16, 2),
        (256, 16, 2),
        (9, 2, 4),
    ]:
        tree = SumTree(capacity, branching)
        assert tree.depth == depth, (capacity, branching)
        for levels in (tree._sums, tree._mins):
            assert [level.size for level in levels] == [branching**k for k in range(depth + 1)]


def test_only_integer_sizes_are_accepted_and_the_bad_value_is_quoted():
    for bad in (True, 4.0, "4"):
        with pytest.raises(ValueError, match=re.escape(f"positive integer, got {bad!r}")):
            SumTree(bad)
    for bad in (True, 2.0):
        with pytest.raises(ValueError, match=re.escape(f"integer >= 2, got {bad!r}")):
            SumTree(8, branching=bad)
    assert SumTree(np.int64(8), branching=np.int32(4)).depth == 2


def test_targets_on_interval_boundaries_go_right_at_every_level():
    # leaf j holds [cumsum[j-1], cumsum[j]): with unit leaves the integer target u is leaf u,
    # across the root's children (256 = 16 x 16) and inside a deeper level (4096 leaves)
    for capacity in (256, 4096):
        tree = _uniform_tree(capacity)
        targets = np.array([0, 1, 15, 16, 17, 255, 256, capacity - 1], dtype=np.float64)
        targets = targets[targets < capacity]
        assert tree.find_prefix_sum(targets).tolist() == targets.astype(int).tolist()
        # a target at or past the total is the last leaf, not one in another subtree
        assert (
            tree.find_prefix_sum(np.array([capacity, capacity + 5.0])).tolist()
            == [capacity - 1] * 2
        )


def test_prefix_search_flattens_its_targets_and_serves_a_one_leaf_tree():
    tree = SumTree(4)
    tree.update(np.arange(4), np.array([1.0, 0.0, 3.0, 0.5]))
    assert tree.find_prefix_sum(np.array([[0.5], [3.9]])).tolist() == [0, 2]
    one = SumTree(1)
    one.update(np.array([0]), 2.0)
    found = one.find_prefix_sum(np.array([0.2, 1.7, 1.9]))
    assert found.tolist() == [0, 0, 0] and found.dtype == np.int64  # indices, on every path
    small = SumTree(4)  # a total below 1 is still a total
    small.update(np.arange(4), np.array([0.1, 0.0, 0.2, 0.0]))
    assert small.find_prefix_sum(np.array([0.05, 0.15])).tolist() == [0, 2]


def test_scalar_empty_and_one_leaf_updates():
    tree = SumTree(4)
    tree.update(3, 2.0)  # a scalar index and value
    tree.update(np.array([], dtype=np.int64), np.array([]))  # nothing to do
    assert tree[np.arange(4)].tolist() == [0.0, 0.0, 0.0, 2.0] and tree.total == 2.0
    one = SumTree(1)
    one.update(np.array([0, 0]), np.array([1.0, 2.5]))  # the batched path on a root-only tree
    assert one.total == 2.5 and one.min == 2.5


def test_bad_indices_and_values_are_refused_on_both_paths_and_quoted():
    tree = SumTree(4)  # 16 leaf slots: index 4 would fit the array but is past the capacity
    for idx, val in ((4, 1.0), (np.array([4]), 1.0)):
        with pytest.raises(ValueError, match=re.escape("SumTree index must be in [0, 4), got 4")):
            tree.update(idx, val)
    for values, bad in (([-1.0, 2.0], "-1.0"), ([1.0, np.inf], "inf"), ([0.0, 0.5, -2.0], "-2.0")):
        with pytest.raises(ValueError, match=re.escape(f"finite and >= 0, got {bad}")):
            tree.update(np.arange(len(values)), np.array(values))
    for value in (np.inf, -0.5):
        with pytest.raises(ValueError, match="finite and >= 0"):
            tree.update(np.array([1]), value)
    assert tree.total == 0.0 and tree.min == np.inf  # nothing was written
