"""FusedAdamStep: the same update as ``torch.optim.Adam.step``, and the fallbacks."""

from __future__ import annotations

import copy

import pytest
import torch

from sb3_initsets.common.fused_adam import FusedAdamStep


def _net(seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 3))


def _grads(net: torch.nn.Module, step: int) -> None:
    g = torch.Generator().manual_seed(100 + step)
    x = torch.randn(32, 5, generator=g)
    y = torch.randn(32, 3, generator=g)
    net.zero_grad(set_to_none=True)
    ((net(x) - y) ** 2).mean().backward()


def _train(net, opt, step_fn, steps: int) -> None:
    for t in range(steps):
        _grads(net, t)
        step_fn()


def _twins(lr: float = 3e-3, **kw):
    """Two equal networks, each with its own fused Adam: (ref, ref_opt, fast, fast_opt)."""
    ref, fast = _net(), _net()
    ref_opt = torch.optim.Adam(ref.parameters(), lr=lr, fused=True, **kw)
    fast_opt = torch.optim.Adam(fast.parameters(), lr=lr, fused=True, **kw)
    return ref, ref_opt, fast, fast_opt


def _same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))


@pytest.mark.parametrize("kw", [{}, {"weight_decay": 0.01, "betas": (0.8, 0.9), "eps": 1e-3}])
def test_same_parameters_and_state_as_adam_step(kw) -> None:
    ref, ref_opt, fast, fast_opt = _twins(**kw)
    fused = FusedAdamStep(fast_opt)
    assert fused.params is not None  # the fast path is taken, not the fallback
    _train(ref, ref_opt, ref_opt.step, 6)
    _train(fast, fast_opt, fused.step, 6)
    assert _same(ref, fast)
    for p, q in zip(ref.parameters(), fast.parameters()):
        sr, sf = ref_opt.state[p], fast_opt.state[q]
        assert float(sr["step"]) == float(sf["step"]) == 6.0  # step counts kept per tensor
        assert torch.equal(sr["exp_avg_sq"], sf["exp_avg_sq"])


def test_learning_rate_changes_reach_the_update() -> None:
    ref, ref_opt, fast, fast_opt = _twins(lr=1e-2)
    fused = FusedAdamStep(fast_opt)
    _train(ref, ref_opt, ref_opt.step, 3)
    _train(fast, fast_opt, fused.step, 3)
    for opt in (ref_opt, fast_opt):
        opt.param_groups[0]["lr"] = 1e-4
    _train(ref, ref_opt, ref_opt.step, 3)
    _train(fast, fast_opt, fused.step, 3)
    assert _same(ref, fast)


def test_a_loaded_optimizer_state_is_used_not_the_one_read_before() -> None:
    # a checkpoint restored into the optimizer replaces its state tensors; stepping the old
    # ones would leave the loaded moments unused and the update different from Adam's
    ref, ref_opt, fast, fast_opt = _twins()
    fused = FusedAdamStep(fast_opt)
    _train(fast, fast_opt, fused.step, 4)  # fused has read fast_opt's state tensors
    other = _net(1)
    other_opt = torch.optim.Adam(other.parameters(), lr=3e-3, fused=True)
    _train(other, other_opt, other_opt.step, 2)
    saved = copy.deepcopy(other_opt.state_dict())
    fast.load_state_dict(other.state_dict())
    ref.load_state_dict(other.state_dict())
    fast_opt.load_state_dict(saved)
    ref_opt.load_state_dict(copy.deepcopy(saved))
    _train(ref, ref_opt, ref_opt.step, 3)
    _train(fast, fast_opt, fused.step, 3)
    assert _same(ref, fast)
    assert float(fast_opt.state[next(fast.parameters())]["step"]) == 5.0


def test_other_optimizers_fall_back_to_their_own_step() -> None:
    net = _net()
    for opt in (
        torch.optim.SGD(net.parameters(), lr=0.1),
        torch.optim.Adam(net.parameters(), lr=1e-3),  # not fused
        torch.optim.Adam(net.parameters(), lr=1e-3, fused=True, amsgrad=True),
    ):
        assert FusedAdamStep(opt).params is None
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, fused=True)
    torch.optim.lr_scheduler.StepLR(opt, 1)  # patches opt.step: must go through it
    assert FusedAdamStep(opt).params is None


def test_a_tensor_without_gradient_goes_through_adam_step() -> None:
    ref, ref_opt, fast, fast_opt = _twins()
    fused = FusedAdamStep(fast_opt)
    _train(ref, ref_opt, ref_opt.step, 2)
    _train(fast, fast_opt, fused.step, 2)
    for net in (ref, fast):  # the last layer's bias gets no gradient this step
        _grads(net, 9)
        net[2].bias.grad = None
    ref_opt.step()
    fused.step()
    assert _same(ref, fast)
