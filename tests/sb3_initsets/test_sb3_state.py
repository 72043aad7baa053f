"""Pickle-free SB3 off-policy state: GoalPolicy (DQN, RainbowDQN with PER + n-step) resumes exactly."""

from __future__ import annotations

import random

import gymnasium as gym
import numpy as np
import pytest
import torch

from sb3_initsets.common import serialization as S
from sb3_initsets.experiments.policy import GoalPolicy
from tests.sb3_initsets.test_policy import ENV, make_traj


def _policy(view: gym.Env, agent: str, **kw) -> GoalPolicy:
    return GoalPolicy(
        view.observation_space,
        view.action_space,
        view.unwrapped.goal_reached,
        agent=agent,
        her_k=2,
        buffer_size=64,  # small: the ring wraps around within the test
        learning_starts=8,
        batch_size=8,
        net_arch=[8],
        seed=0,
        **kw,
    )


def _feed(p: GoalPolicy, k: int) -> list[float | None]:
    losses = []
    for i in range(k):
        cells = [(1 + (i + j) % 5, 1 + j % 3) for j in range(5)]
        p.add([make_traj(cells, goal=(5, 5), terminated=i % 2 == 0)])
        losses.append(p.update(3, 1.0 - i / 10))
        p.act(
            {
                "observation": np.zeros((4, 3), np.float32),
                "desired_goal": np.zeros((4, 2), np.float32),
            },
            0.5,
        )
    return losses


def _globals() -> tuple:
    return random.getstate(), np.random.get_state(), torch.get_rng_state()  # noqa: NPY002


def _set_globals(g: tuple) -> None:
    random.setstate(g[0])
    np.random.set_state(g[1])  # noqa: NPY002
    torch.set_rng_state(g[2])


@pytest.mark.parametrize(
    "agent, kw",
    [("dqn", {}), ("rainbow", {}), ("rainbow", {"n_steps": 3, "noisy": True})],
    ids=["dqn", "rainbow-per", "rainbow-nstep-noisy"],
)
def test_goal_policy_resumes_exactly_without_pickle(tmp_path, agent: str, kw: dict) -> None:
    view = gym.make(ENV)
    torch.manual_seed(0)
    a = _policy(view, agent, **kw)
    _feed(a, 6)  # 90 transitions into a 64-slot ring: full and wrapped
    a.save(str(tmp_path / "p"))
    g = _globals()
    expected = _feed(a, 4)
    b = _policy(view, agent, **kw)
    b.load_state(str(tmp_path / "p"))
    _set_globals(g)
    assert _feed(b, 4) == expected
    for x, y in zip(a.model.policy.state_dict().values(), b.model.policy.state_dict().values()):
        assert torch.equal(x, y)
    assert a.model._n_updates == b.model._n_updates and a.model.replay_buffer.pos == (
        b.model.replay_buffer.pos
    )
    assert S.read_header(tmp_path / "p")["kind"] == "sb3_initsets.GoalPolicy"


def test_partly_filled_replay_stores_only_its_rows(tmp_path) -> None:
    view = gym.make(ENV)
    small = _policy(view, "dqn")
    _feed(small, 1)
    small.save(str(tmp_path / "s"))
    b = _policy(view, "dqn")
    b.load_state(str(tmp_path / "s"))
    rb, rb2 = small.model.replay_buffer, b.model.replay_buffer
    assert rb2.pos == rb.pos and not rb2.full
    assert np.array_equal(rb2.observations["observation"], rb.observations["observation"])
