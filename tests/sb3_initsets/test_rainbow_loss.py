"""RainbowDQN's loss against a hand-computed one, and ``gamma`` reaching the n-step buffer.

The loss tests record the batch ``train`` samples, recompute the loss by hand on copies of the
networks (importance-weighted or not), and compare its gradient with the parameter change of one
``train`` step under plain SGD: with ``max_grad_norm=None`` the change is ``-lr * gradient``.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import torch as th
from torch.nn import functional as F

from sb3_initsets import RainbowDQN
from sb3_initsets.common.prioritized_buffer import PrioritizedReplayBuffer

LR, BATCH = 0.5, 16


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(n)


class RecordingBuffer(PrioritizedReplayBuffer):
    """Keeps the last batch it sampled."""

    def sample(self, *args: Any, **kwargs: Any):  # type: ignore[override]
        self.last_batch = super().sample(*args, **kwargs)
        return self.last_batch


def _project(probs: th.Tensor, rewards, dones, discounts, support: th.Tensor) -> th.Tensor:
    """C51 projection written atom by atom (Bellemare et al. 2017, Algorithm 1)."""
    v_min, v_max, n = float(support[0]), float(support[-1]), len(support)
    dz = (v_max - v_min) / (n - 1)
    out = th.zeros_like(probs)
    for i in range(probs.shape[0]):
        for j in range(n):
            tz = float(rewards[i]) + (1 - float(dones[i])) * float(discounts[i]) * float(support[j])
            b = (min(max(tz, v_min), v_max) - v_min) / dz
            lo, hi = int(np.floor(b)), int(np.ceil(b))
            if lo == hi:
                out[i, lo] += probs[i, j]
            else:
                out[i, lo] += probs[i, j] * (hi - b)
                out[i, hi] += probs[i, j] * (b - lo)
    return out


def _hand_loss(online, target, batch, *, distributional: bool, weighted: bool) -> th.Tensor:
    rows = th.arange(BATCH)
    a = batch.actions.long().reshape(-1)
    r, d, disc = (x.reshape(-1) for x in (batch.rewards, batch.dones, batch.discounts))
    with th.no_grad():  # double Q: the online net picks a', the target net evaluates it
        a_next = online.q_values(batch.next_observations).argmax(1)
        t_out = target(batch.next_observations)[rows, a_next]
        if distributional:
            y = _project(F.softmax(t_out, -1), r, d, disc, target.support)
        else:
            y = r + (1 - d) * disc * t_out
    out = online(batch.observations)[rows, a]
    if distributional:  # KL(y || p): cross-entropy minus the (constant) entropy of y
        per = (th.special.xlogy(y, y) - y * F.log_softmax(out, -1)).sum(-1)
    else:  # Huber, delta = 1
        err = (out - y).abs()
        per = th.where(err < 1, 0.5 * err**2, err - 0.5)
    w = batch.weights if weighted else th.ones(BATCH)
    return (per * w).mean()


def _model(prioritized: bool, distributional: bool) -> RainbowDQN:
    model = RainbowDQN(
        "MlpPolicy",
        "CartPole-v1",
        learning_rate=LR,
        learning_starts=10_000,  # learn() below only fills the buffer
        buffer_size=1_000,
        n_steps=3,
        gamma=0.9,
        max_grad_norm=None,
        prioritized_replay=prioritized,
        distributional=distributional,
        n_atoms=11,
        v_min=0.0,
        v_max=5.0,
        noisy=False,
        replay_buffer_class=RecordingBuffer,
        policy_kwargs=dict(net_arch=[16]),
        seed=0,
    )
    model.learn(200)
    with th.no_grad():  # a target net different from the online one
        for p in model.q_net_target.parameters():
            p.add_(0.1 * th.randn_like(p))
    if prioritized:  # spread priorities over two orders of magnitude, so weights matter
        n = model.replay_buffer.pos
        model.replay_buffer.update_priorities(np.arange(n), np.geomspace(0.01, 1.0, n))
    model.policy.optimizer = th.optim.SGD(model.q_net.parameters(), lr=LR)
    return model


@pytest.mark.parametrize("distributional", [False, True])
@pytest.mark.parametrize("prioritized", [False, True])
def test_train_step_descends_the_hand_computed_loss(prioritized: bool, distributional: bool):
    model = _model(prioritized, distributional)
    online, target = copy.deepcopy(model.q_net), copy.deepcopy(model.q_net_target)
    before = [p.detach().clone() for p in model.q_net.parameters()]
    model.train(gradient_steps=1, batch_size=BATCH)
    batch = model.replay_buffer.last_batch
    applied = [(b - p.detach()) / LR for b, p in zip(before, model.q_net.parameters())]

    loss = _hand_loss(online, target, batch, distributional=distributional, weighted=True)
    grads = th.autograd.grad(loss, list(online.parameters()))
    for g, a in zip(grads, applied):
        th.testing.assert_close(a, g, rtol=1e-3, atol=1e-6)
    if prioritized:  # the weights are far from 1, and the unweighted gradient is another one
        assert batch.weights.min() < 0.5
        plain = _hand_loss(online, target, batch, distributional=distributional, weighted=False)
        plain_grads = th.autograd.grad(plain, list(online.parameters()))
        assert any(not th.allclose(a, g, rtol=1e-2) for g, a in zip(plain_grads, applied))
    else:
        assert th.all(batch.weights == 1)


@pytest.mark.parametrize("gamma", [0.5, 0.9])
def test_gamma_reaches_the_n_step_returns_and_discounts(gamma: float):
    model = RainbowDQN(
        "MlpPolicy",
        "CartPole-v1",
        gamma=gamma,
        n_steps=3,
        learning_starts=10_000,
        buffer_size=1_000,
        policy_kwargs=dict(net_arch=[8]),
        seed=1,
    )
    model.learn(300)
    batch = model.replay_buffer.sample(256, beta=0.4)
    # CartPole pays 1 per step: a k-step window returns sum_{i<k} gamma^i and bootstraps gamma^k
    k = np.rint(np.log(batch.discounts.numpy().ravel()) / np.log(gamma)).astype(int)
    assert set(k.tolist()) <= {1, 2, 3} and (k == 3).mean() > 0.5
    np.testing.assert_allclose(batch.discounts.numpy().ravel(), gamma**k, rtol=1e-6)
    np.testing.assert_allclose(
        batch.rewards.numpy().ravel(), (1 - gamma**k) / (1 - gamma), rtol=1e-6
    )
