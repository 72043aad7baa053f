"""Task samplers: the order of the round robin, uniform draws, fixed pairs, names and values."""

from __future__ import annotations

import copy
import pickle
import re

import numpy as np
import pytest

from gym_options.wrappers.samplers import (
    FixedSampler,
    RoundRobinSampler,
    TaskSampler,
    UniformSampler,
    make_sampler,
)


def test_round_robin_order_wraps_and_restarts() -> None:
    s, rng = RoundRobinSampler(), np.random.default_rng(0)
    # start states outer, options inner (Algorithm 1), 3 options x 2 start states, then again
    expected = [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)] * 2
    assert [s.sample(rng, 3, 2) for _ in range(12)] == expected
    s.restart()
    assert [s.sample(rng, 3, 2) for _ in range(2)] == expected[:2]
    s = RoundRobinSampler()  # no S0: options only, the domain picks the start
    assert [s.sample(rng, 3, 0) for _ in range(5)] == [(0, None), (1, None), (2, None)] + [
        (0, None),
        (1, None),
    ]
    s = RoundRobinSampler()
    assert [s.sample(rng, 1, 1) for _ in range(3)] == [(0, 0)] * 3
    before = copy.deepcopy(rng)
    s.sample(rng, 3, 2)
    assert rng.random() == before.random()  # the round robin draws nothing


def test_uniform_draws_the_option_then_the_start_state_from_the_given_generator() -> None:
    s = UniformSampler()
    rng, by_hand = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(20):
        o = int(by_hand.integers(5))
        assert s.sample(rng, 5, 11) == (o, int(by_hand.integers(11)))
    for _ in range(5):  # without S0: one draw, the option
        assert s.sample(rng, 5, 0) == (int(by_hand.integers(5)), None)
    assert rng.random() == by_hand.random()
    out = s.sample(rng, 5, 11)
    assert all(type(v) is int for v in out)


def test_fixed_sampler_returns_what_is_set() -> None:
    s, rng = FixedSampler(), np.random.default_rng(0)
    assert s.sample(rng, 4, 10) == (0, None)
    s.option, s.start_state = 3, 8
    assert s.sample(rng, 4, 10) == (3, 8)
    assert FixedSampler(2, 5).sample(rng, 4, 10) == (2, 5)


def test_make_sampler_by_name_or_instance_and_its_errors() -> None:
    assert type(make_sampler("round_robin")) is RoundRobinSampler
    assert type(make_sampler("uniform")) is UniformSampler
    assert type(make_sampler("fixed")) is FixedSampler
    mine = FixedSampler(1, 2)
    assert make_sampler(mine) is mine
    msg = (
        "Unknown sampler 'unifrom'; choose from ['fixed', 'round_robin', 'uniform']. "
        "Did you mean 'uniform'?"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        make_sampler("unifrom")
    msg = "sampler must be a name or a TaskSampler, got 3"
    with pytest.raises(TypeError, match=f"^{re.escape(msg)}$"):
        make_sampler(3)


def test_value_semantics_repr_and_pickling() -> None:
    assert FixedSampler(1, 2) == FixedSampler(1, 2)
    assert FixedSampler(1, 2) != FixedSampler(1, 3)
    assert RoundRobinSampler() == RoundRobinSampler()
    assert UniformSampler() == UniformSampler()
    assert RoundRobinSampler() != UniformSampler()  # other type, even with no public state

    class Other(FixedSampler):
        pass

    assert Other(1, 2) != FixedSampler(1, 2)
    a, b = RoundRobinSampler(), RoundRobinSampler()
    a.sample(np.random.default_rng(0), 2, 2)
    assert a != b  # the position is part of the value
    assert hash(FixedSampler(1, 2)) == hash(FixedSampler(5, None))  # by type
    assert repr(FixedSampler(1, 2)) == "FixedSampler(option=1, start_state=2)"
    assert repr(RoundRobinSampler()) == "RoundRobinSampler()"  # private state hidden
    assert pickle.loads(pickle.dumps(FixedSampler(3, 4))) == FixedSampler(3, 4)
    assert TaskSampler.restart(FixedSampler()) is None  # the default restart does nothing
