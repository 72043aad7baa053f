"""SumTree sampling details that proportionality tests cannot see (found by mutation testing)."""

from __future__ import annotations

import numpy as np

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
