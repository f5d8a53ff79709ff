"""The learner's optimizer: ``torch.optim.Adam``, called without its ``torch._dynamo`` import.

``torch.optim.Optimizer`` wraps ``step``, ``zero_grad``, ``add_param_group``, ``state_dict``
and ``load_state_dict`` in decorators that import ``torch._dynamo`` on their first call, so
that a ``torch.compile`` trace breaks around them. That import is about 1.6 s of every
process start (a third of a short CartPole run), and this trainer never traces an optimizer
call: ``algo.compile`` compiles the minibatch loss alone (:func:`ppo_cli.update.compiled_loss`).
:class:`Adam` calls the undecorated methods (``__wrapped__``), the step under ``no_grad`` as
the decorator does; where a torch release drops that attribute, it calls the decorated one.

A fused step also skips torch's per-step Python: once torch's own step has made a group's
state, later steps hand the group's lists (kept from that step) to the same fused kernel that
torch's step ends in (``torch._fused_adam_``, after adding 1 to the step counts, which are
views of one tensor so that one add counts them all), the same values to the bit. On
CartPole's shapes that is about a tenth of a minibatch step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch


def _plain(method: Any) -> Any:
    """``method`` without the decorators that import ``torch._dynamo`` (itself where none)."""
    while hasattr(method, "__wrapped__"):
        method = method.__wrapped__
    return method


_STEP = _plain(torch.optim.Adam.step)
_ZERO_GRAD = _plain(torch.optim.Optimizer.zero_grad)
_ADD_PARAM_GROUP = _plain(torch.optim.Optimizer.add_param_group)
_STATE_DICT = _plain(torch.optim.Optimizer.state_dict)
_LOAD_STATE_DICT = _plain(torch.optim.Optimizer.load_state_dict)


# a group's tensors for the fused kernel: params, exp_avgs, exp_avg_sqs, step counts, and
# the one tensor that the step counts are views of
_Lists = tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor], list[torch.Tensor],
               torch.Tensor]


def _plain_fused(group: dict[str, Any]) -> bool:
    """A group whose torch step is the fused kernel alone: no amsgrad, no gradient scaling,
    a rate that is a float."""
    return (bool(group.get("fused")) and not group["amsgrad"] and not group["differentiable"]
            and not group["capturable"] and not group.get("decoupled_weight_decay", False)
            and isinstance(group["lr"], float))


class Adam(torch.optim.Adam):
    """``torch.optim.Adam`` with the same arguments, state and steps (see the module)."""

    # per group, its tensors for the fused kernel (None: torch's step; kept after it), and
    # the state they were taken from with its size (a state replaced or cleared: torch's step)
    _lists: list[_Lists | None] | None = None
    _kept_state: tuple[Any, int] | None = None

    @torch.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> Any:
        lists, kept = self._lists, self._kept_state
        if (closure is None and lists is not None and kept is not None
                and kept[0] is self.state and kept[1] == len(self.state)
                and getattr(self, "grad_scale", None) is None
                and getattr(self, "found_inf", None) is None and self._fused_step(lists)):
            return None
        loss = _STEP(self, closure)
        self._lists = [self._lists_of(group) for group in self.param_groups]
        self._kept_state = (self.state, len(self.state))
        return loss

    def _lists_of(self, group: dict[str, Any]) -> _Lists | None:
        """The group's tensors where the fused kernel may take them straight (one device and
        dtype, every state made), else None."""
        params = group["params"]
        if not _plain_fused(group) or not all(p in self.state for p in params) or len(
                {(p.device, p.dtype) for p in params}) != 1:
            return None
        states = [self.state[p] for p in params]
        # the step counts as views of one tensor, so that one add counts a step for all (a
        # foreach add of 0-dim tensors is a loop on the CPU: 12 of them took 19 us, one add 2)
        counts = torch.stack([s["step"] for s in states])
        for i, state in enumerate(states):
            state["step"] = counts[i]
        return (list(params), [s["exp_avg"] for s in states],
                [s["exp_avg_sq"] for s in states], [s["step"] for s in states], counts)

    def _fused_step(self, lists: list[_Lists | None]) -> bool:
        """torch's fused step of each group, from its kept lists; False (nothing done) where
        a group has none, a gradient is missing or sparse, or a setting changed."""
        work: list[tuple[dict[str, Any], _Lists, list[torch.Tensor]]] = []
        for group, kept in zip(self.param_groups, lists, strict=True):
            if kept is None or not _plain_fused(group):
                return False
            grads = [p.grad for p in kept[0] if p.grad is not None and not p.grad.is_sparse]
            if len(grads) < len(kept[0]):
                return False
            work.append((group, kept, grads))
        for group, (params, exp_avgs, exp_avg_sqs, steps, counts), grads in work:
            beta1, beta2 = group["betas"]
            counts.add_(1)  # torch's step: torch._foreach_add_(steps, 1)
            torch._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps, amsgrad=False,
                               lr=group["lr"], beta1=float(beta1), beta2=float(beta2),
                               weight_decay=group["weight_decay"], eps=group["eps"],
                               maximize=group["maximize"], grad_scale=None, found_inf=None)
        return True

    def zero_grad(self, set_to_none: bool = True) -> None:
        if not set_to_none:
            _ZERO_GRAD(self, set_to_none)
            return
        for group in self.param_groups:  # what torch's does, without its profiler record
            for p in group["params"]:
                p.grad = None

    def add_param_group(self, param_group: dict[str, Any]) -> None:
        _ADD_PARAM_GROUP(self, param_group)
        self._lists = None

    def state_dict(self) -> dict[str, Any]:
        return _STATE_DICT(self)

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        _LOAD_STATE_DICT(self, state_dict)
        self._lists = None  # new state tensors: torch's step next
