"""The learner's optimizer: ``torch.optim.Adam``, called without its ``torch._dynamo`` import.

``torch.optim.Optimizer`` wraps ``step``, ``zero_grad``, ``add_param_group``, ``state_dict``
and ``load_state_dict`` in decorators that import ``torch._dynamo`` on their first call, so
that a ``torch.compile`` trace breaks around them. That import is about 1.6 s of every
process start (a third of a short CartPole run), and this trainer never traces an optimizer
call: ``algo.compile`` compiles the minibatch loss alone (:func:`ppo_cli.update.compiled_loss`).
:class:`Adam` calls the undecorated methods (``__wrapped__``), the step under ``no_grad`` as
the decorator does; where a torch release drops that attribute, it calls the decorated one.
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


class Adam(torch.optim.Adam):
    """``torch.optim.Adam`` with the same arguments, state and steps (see the module)."""

    @torch.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> Any:
        return _STEP(self, closure)

    def zero_grad(self, set_to_none: bool = True) -> None:
        _ZERO_GRAD(self, set_to_none)

    def add_param_group(self, param_group: dict[str, Any]) -> None:
        _ADD_PARAM_GROUP(self, param_group)

    def state_dict(self) -> dict[str, Any]:
        return _STATE_DICT(self)

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        _LOAD_STATE_DICT(self, state_dict)
