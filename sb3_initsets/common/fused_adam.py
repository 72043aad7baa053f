"""A faster ``step()`` for the plain fused Adam that the library's small networks train with."""

from __future__ import annotations

from typing import Any

import torch as th


class FusedAdamStep:
    """``optimizer.step()`` for a plain fused ``torch.optim.Adam``, minus the per-call overhead.

    ``Adam.step`` spends most of its time on a network this small in bookkeeping: hooks and
    profiler ranges, re-reading the state of every tensor, regrouping the tensors by device and
    dtype. This calls the kernel ``Adam.step`` ends in (``torch._fused_adam_`` after
    ``_foreach_add_`` on the step counts) with the same tensors and settings, so the update is
    identical; the per-tensor step counts (equal values) are made views of one tensor, counted
    up by one ``add_`` instead of one op per tensor. Used only for one parameter group with ``fused=True`` and none of AMSGrad,
    ``maximize``, ``capturable``, ``differentiable``, decoupled weight decay, tensor-valued
    ``lr``/betas, a grad scaler, step hooks or a patched ``step`` (an LR scheduler); any other
    optimizer, and any step where a tensor has no gradient or no state yet (the first one),
    goes through ``optimizer.step()``.
    """

    def __init__(self, optimizer: th.optim.Optimizer) -> None:
        self.optimizer = optimizer
        self.params: list[th.Tensor] | None = self._params_if_plain(optimizer)
        self.state: tuple[list[th.Tensor], list[th.Tensor], Any] | None = None
        self._state0: dict[str, Any] | None = None  # the first tensor's state when read

    @staticmethod
    def _params_if_plain(optimizer: th.optim.Optimizer) -> list[th.Tensor] | None:
        from torch.optim import optimizer as optim_module

        if (
            type(optimizer) is not th.optim.Adam
            or not hasattr(th, "_fused_adam_")
            or "step" in vars(optimizer)
            or len(optimizer.param_groups) != 1
            or optimizer._optimizer_step_pre_hooks
            or optimizer._optimizer_step_post_hooks
            or getattr(optim_module, "_global_optimizer_pre_hooks", True)
            or getattr(optim_module, "_global_optimizer_post_hooks", True)
            or getattr(optimizer, "grad_scale", None) is not None
            or getattr(optimizer, "found_inf", None) is not None
        ):
            return None
        group = optimizer.param_groups[0]
        flags = ("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay")
        if group.get("fused") is not True or any(group.get(k, False) for k in flags):
            return None
        if not all(isinstance(v, float) for v in (group["lr"], *group["betas"])):
            return None
        params = list(group["params"])
        if not params or any(
            p.device != params[0].device or p.dtype != params[0].dtype or p.is_complex()
            for p in params
        ):
            return None
        return params

    @staticmethod
    def _steps_as_views(states: list[dict[str, Any]]) -> tuple[th.Tensor, list[th.Tensor]]:
        """Make every ``state["step"]`` a view of one 1-D tensor (values kept), so that one
        ``add_`` counts the step for all tensors; return that tensor and the views."""
        steps = [s["step"] for s in states]
        flat = steps[0]._base
        if not (
            flat is not None
            and flat.dim() == 1
            and flat.shape[0] == len(steps)
            and all(
                st._base is flat
                and st.dim() == 0
                and st.storage_offset() == flat.storage_offset() + i * flat.stride(0)
                for i, st in enumerate(steps)
            )
        ):
            with th.no_grad():
                flat = th.stack([st.detach() for st in steps])
            for i, s in enumerate(states):
                s["step"] = flat[i]
        return flat, [s["step"] for s in states]

    def step(self) -> None:
        params = self.params
        if params is None:
            self.optimizer.step()
            return
        grads = [p.grad for p in params]
        if any(g is None for g in grads):
            self.optimizer.step()
            return
        if self.state is None or self.optimizer.state.get(params[0]) is not self._state0:
            states = [self.optimizer.state.get(p) for p in params]
            if not all(states):
                self.optimizer.step()  # creates the state
                return
            self.state = (
                [s["exp_avg"] for s in states],  # type: ignore[index]
                [s["exp_avg_sq"] for s in states],  # type: ignore[index]
                self._steps_as_views(states),  # type: ignore[arg-type]
            )
            self._state0 = states[0]
        exp_avgs, exp_avg_sqs, (all_steps, steps) = self.state
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        grad_enabled = th.is_grad_enabled()
        th._C._set_grad_enabled(False)  # th.no_grad() without the context-manager objects
        try:
            all_steps.add_(1)  # every tensor's step count, as _foreach_add_(steps, 1) would
            th._fused_adam_(
                params,
                grads,
                exp_avgs,
                exp_avg_sqs,
                [],
                steps,
                lr=group["lr"],
                beta1=beta1,
                beta2=beta2,
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                amsgrad=False,
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )
        finally:
            th._C._set_grad_enabled(grad_enabled)
