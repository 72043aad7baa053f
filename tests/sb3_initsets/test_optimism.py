"""Optimism: exact count bonuses, Table 2 scales, competence progress."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from gymnasium import spaces

from sb3_initsets.learners.ivf import IVF
from sb3_initsets.learners.optimism import OPTIMISM_SCALES, CountBonus, Optimism, default_key


def test_count_bonus_is_exact():
    cb = CountBonus(n_options=2, scale=0.5)
    keys = [(1, 2), (1, 2), (1, 2), (3, 4)]
    cb.count(keys, [0, 0, 0, 1])
    b = cb.bonus([(1, 2), (1, 2), (3, 4), (3, 4), (9, 9)], [0, 1, 1, 0, 0])
    np.testing.assert_allclose(b, [0.5 / 2.0, 0.5, 0.5 / np.sqrt(2), 0.5, 0.5])
    assert cb.n([(1, 2)], 0).tolist() == [3]
    with pytest.raises(ValueError, match=re.escape("option 2 is out of range 0..1")):
        cb.bonus([(1, 2)], [2])


def test_table2_scales_are_one_mechanism():
    assert OPTIMISM_SCALES == {"binary": 0.1, "gvf": 0.5, "weighted": 0.5}
    for method, c in OPTIMISM_SCALES.items():
        opt = Optimism(3, method=method)
        assert type(opt.counts) is CountBonus and opt.scale == c
        assert opt.bonus(["s"], [1]).tolist() == [c]
    assert Optimism(3, scale=0.25, method="binary").scale == 0.25
    with pytest.raises(
        ValueError,
        match=re.escape("method must be one of ['binary', 'gvf', 'weighted'], got 'bin'"),
    ):
        Optimism(3, method="bin")


def test_competence_progress_is_online_minus_target():
    torch.set_num_threads(1)
    ivf = IVF(
        spaces.Box(0, 1, (2,)),
        spaces.Box(0, 1, (1,)),
        spaces.Discrete(2),
        batch_size=8,
        learning_rate=1e-2,
        seed=0,
    )
    x = np.random.default_rng(0).random((16, 2), dtype=np.float32)
    ivf.add(x, np.zeros((16, 1)), np.zeros(16, int), x, np.ones(16), np.ones(16))
    ivf.update(20)
    cp = ivf.competence_progress(x, np.zeros(1))
    np.testing.assert_allclose(
        cp, np.abs(ivf.value(x, np.zeros(1)) - ivf.value(x, np.zeros(1), target=True))
    )
    assert cp.max() > 0
    opt = Optimism(2, scale=0.5, competence_scale=2.0)
    keys = opt.keys_of(x, None)
    b = opt.bonus(keys, np.zeros(16, int), obs=x, goals=np.zeros((16, 1)), ivf=ivf)
    np.testing.assert_allclose(b, 0.5 + 2.0 * cp, rtol=1e-6)
    with pytest.raises(
        ValueError, match=re.escape("competence progress needs obs=, goals= and ivf=")
    ):
        opt.bonus(keys, np.zeros(16, int))


def test_default_key():
    assert default_key(np.array([0.12345, 1.0])) == (0.123, 1.0)
    img = np.zeros((2, 2), np.uint8)
    assert default_key(img) == default_key(img.copy()) != default_key(img + 1)
    assert default_key({"b": np.array([1.0]), "a": np.array([2.0])}) == (
        ("a", (2.0,)),
        ("b", (1.0,)),
    )


def test_options_added_at_run_time_start_uncounted():
    opt = Optimism(1, scale=0.5)
    opt.count([(0,)], [0])
    assert opt.add_option() == 1 and opt.n_options == 2
    np.testing.assert_allclose(opt.bonus([(0,), (0,)], [0, 1]), [0.5 / np.sqrt(2), 0.5])
    with pytest.raises(ValueError, match=re.escape("option 2 is out of range 0..1")):
        opt.bonus([(0,)], [2])
