"""IVF losses against hand-computed ones: importance weights reach the gradient, twin-critic targets.

Each test fixes a batch, computes the TD(0) loss by hand on copies of the networks, and compares
its gradient with the parameter change of one ``IVF.update`` under plain SGD (lr = 1, so the
change is minus the gradient the IVF back-propagated).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from gymnasium import spaces

from sb3_initsets.learners.ivf import IVF

B, N = 8, 16  # batch, replay size


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _data(seed: int, *, continuous: bool = False):
    rng = np.random.default_rng(seed)
    obs = rng.random((N, 3), dtype=np.float32)
    nxt = rng.random((N, 3), dtype=np.float32)
    goal = rng.random((N, 2), dtype=np.float32)
    act = rng.uniform(-1, 1, (N, 2)).astype(np.float32) if continuous else rng.integers(0, 3, N)
    cum = (rng.random(N) < 0.3).astype(np.float32)
    done = (rng.random(N) < 0.3).astype(np.float32)
    return obs, goal, act, nxt, cum, done


def _sgd(ivf: IVF) -> None:
    ivf.optimizer = torch.optim.SGD(ivf._online_params, lr=1.0)


def _discrete_ivf(**kw) -> IVF:
    """A small discrete-action IVF over the fixed batch's spaces (3-d states, 2-d goals)."""
    return IVF(
        spaces.Box(0, 1, (3,)),
        spaces.Box(0, 1, (2,)),
        spaces.Discrete(3),
        batch_size=B,
        buffer_size=N,
        net_arch=(8,),
        **kw,
    )


def _applied_gradient(ivf: IVF, before: list[torch.Tensor]) -> list[torch.Tensor]:
    return [b - p.detach() for b, p in zip(before, ivf._online_params)]


def _hand_grads(online: torch.nn.ModuleList, loss: torch.Tensor) -> list[torch.Tensor]:
    return list(torch.autograd.grad(loss, list(online.parameters())))


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x))


def _discrete_loss(online, target, batch, idx, weights, gamma, loss_kind):
    obs, goal, act, nxt, cum, done = (_t(x[idx]) for x in batch)
    with torch.no_grad():
        v_next = torch.sigmoid(target[0]({"_": nxt}, goal)).amax(1)  # max_a, no option policy
        y = cum + gamma * (1 - done) * v_next
    logit = online[0]({"_": obs}, goal)[torch.arange(len(idx)), act.long()]
    if loss_kind == "mse":
        per = (torch.sigmoid(logit) - y) ** 2
    else:  # cross-entropy with soft label y; a label must lie in [0, 1] (c = 1 with done = 0
        # gives y > 1), so it is clipped
        p, y = torch.sigmoid(logit), y.clamp(0, 1)
        per = -(y * torch.log(p) + (1 - y) * torch.log(1 - p))
    return (per * _t(weights)).mean()


def _close(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.allclose(x, y, rtol=1e-4, atol=1e-7) for x, y in zip(a, b))


@pytest.mark.parametrize("loss_kind", ["mse", "bce"])
def test_prioritized_ivf_gradient_is_the_importance_weighted_td_loss(loss_kind):
    ivf = _discrete_ivf(gamma=0.9, prioritized=True, beta=0.7, loss=loss_kind, seed=0)
    batch = _data(1)
    ivf.add(*batch)
    priorities = np.linspace(0.05, 2.0, N)  # far from uniform, so the weights matter
    ivf.tree.update(np.arange(N), priorities)
    online, target = copy.deepcopy(ivf.online), copy.deepcopy(ivf.target)
    idx = ivf.tree.sample(B, copy.deepcopy(ivf.rng))  # the draw update() is about to make
    # Schaul et al. (2016) Sec. 3.4: w_i = (N P(i))^-beta, normalised by the batch's largest
    w = (N * priorities[idx] / priorities.sum()) ** -0.7
    w = (w / w.max()).astype(np.float32)
    assert w.min() < 0.5  # the weighted and unweighted losses differ
    weighted = _discrete_loss(online, target, batch, idx, w, 0.9, loss_kind)
    unweighted = _discrete_loss(online, target, batch, idx, np.ones(B, np.float32), 0.9, loss_kind)
    g_w, g_u = _hand_grads(online, weighted), _hand_grads(online, unweighted)
    assert not _close(g_w, g_u)

    _sgd(ivf)
    before = [p.detach().clone() for p in ivf._online_params]
    stats = ivf.update(1)
    assert stats["loss"] == pytest.approx(weighted.item(), rel=1e-5)
    assert _close(_applied_gradient(ivf, before), g_w)


def test_uniform_ivf_gradient_is_the_unweighted_td_loss():
    ivf = _discrete_ivf(gamma=0.8, seed=3)
    batch = _data(2)
    ivf.add(*batch)
    online, target = copy.deepcopy(ivf.online), copy.deepcopy(ivf.target)
    idx = copy.deepcopy(ivf.rng).integers(0, N, B)
    loss = _discrete_loss(online, target, batch, idx, np.ones(B, np.float32), 0.8, "mse")
    _sgd(ivf)
    before = [p.detach().clone() for p in ivf._online_params]
    stats = ivf.update(1)
    assert stats["loss"] == pytest.approx(loss.item(), rel=1e-5)
    assert _close(_applied_gradient(ivf, before), _hand_grads(online, loss))


def _continuous_ivf(**kw) -> IVF:
    box = spaces.Box(-1, 1, (2,), np.float32)
    return IVF(
        spaces.Box(0, 1, (3,)),
        spaces.Box(0, 1, (2,)),
        box,
        batch_size=B,
        buffer_size=N,
        net_arch=(8,),
        **kw,
    )


def _policy(obs, goal):
    return np.tanh(np.asarray(goal) - np.asarray(obs)[:, :2]).astype(np.float32)


@pytest.mark.parametrize("prioritized", [False, True])
def test_continuous_target_is_the_min_of_the_twin_target_critics(prioritized):
    ivf = _continuous_ivf(gamma=0.95, prioritized=prioritized, beta=1.0, seed=4)
    batch = _data(5, continuous=True)
    ivf.add(*batch)
    priorities = np.linspace(0.1, 1.5, N)
    if prioritized:
        ivf.tree.update(np.arange(N), priorities)
    online, target = copy.deepcopy(ivf.online), copy.deepcopy(ivf.target)
    rng = copy.deepcopy(ivf.rng)
    idx = ivf.tree.sample(B, rng) if prioritized else rng.integers(0, N, B)
    obs, goal, act, nxt, cum, done = (_t(x[idx]) for x in batch)
    next_act = _t(_policy(batch[3][idx], batch[1][idx]))
    with torch.no_grad():
        q1, q2 = (torch.sigmoid(net({"_": nxt}, goal, next_act)).squeeze(1) for net in target)
    # the two target critics disagree, so min, max and mean give different targets
    assert (q1 - q2).abs().min() > 1e-4
    y = cum + 0.95 * (1 - done) * torch.minimum(q1, q2)
    w = np.ones(B, np.float32)
    if prioritized:
        w = (N * priorities[idx] / priorities.sum()) ** -1.0
        w = (w / w.max()).astype(np.float32)
    # both online critics regress on the same target; their losses add
    per = [(torch.sigmoid(net({"_": obs}, goal, act)).squeeze(1) - y) ** 2 for net in online]
    loss = sum((p * _t(w)).mean() for p in per)

    _sgd(ivf)
    before = [p.detach().clone() for p in ivf._online_params]
    stats = ivf.update(1, policy=_policy)
    assert stats["target"] == pytest.approx(float(y.mean()), rel=1e-5)
    assert stats["loss"] == pytest.approx(loss.item(), rel=1e-5)
    assert _close(_applied_gradient(ivf, before), _hand_grads(online, loss))


def test_continuous_value_is_the_min_of_the_twin_critics_at_the_policy_action():
    ivf = _continuous_ivf(seed=6)
    obs, goal, *_ = _data(7, continuous=True)
    act = _t(_policy(obs, goal))
    q1, q2 = (
        torch.sigmoid(net({"_": _t(obs)}, _t(goal), act)).squeeze(1).detach() for net in ivf.online
    )
    assert (q1 - q2).abs().min() > 1e-4
    np.testing.assert_allclose(
        ivf.value(obs, goal, policy=_policy), torch.minimum(q1, q2).numpy(), rtol=1e-6
    )
    t1, t2 = (
        torch.sigmoid(net({"_": _t(obs)}, _t(goal), act)).squeeze(1).detach() for net in ivf.target
    )
    np.testing.assert_allclose(
        ivf.value(obs, goal, policy=_policy, target=True),
        torch.minimum(t1, t2).numpy(),
        rtol=1e-6,
    )


def test_several_updates_are_successive_adam_steps_with_a_soft_target():
    # update(3) against a hand loop over the same three minibatches: each step's gradient is
    # of its own minibatch alone (gradients cleared in between), Adam applies it, and the
    # target follows the online network by tau after every step
    tau, lr = 0.3, 1e-2
    ivf = _discrete_ivf(gamma=0.9, tau=tau, learning_rate=lr, loss="bce", seed=5)
    batch = _data(4)
    ivf.add(*batch)
    online, target = copy.deepcopy(ivf.online), copy.deepcopy(ivf.target)
    opt = torch.optim.Adam(online.parameters(), lr=lr)
    idx_all = copy.deepcopy(ivf.rng).integers(0, N, 3 * B)
    for u in range(3):
        loss = _discrete_loss(
            online, target, batch, idx_all[u * B : (u + 1) * B], np.ones(B, np.float32), 0.9, "bce"
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for pt, po in zip(target.parameters(), online.parameters()):
                pt.lerp_(po, tau)
    ivf.update(3)
    assert _close(list(ivf.online.parameters()), list(online.parameters()))
    assert _close(list(ivf.target.parameters()), list(target.parameters()))
    assert ivf.n_updates == 3
