"""The learner's Adam (ppo_cli.optim): torch's Adam, without the torch._dynamo import."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from ppo_cli.optim import Adam


def _pair(seed: int) -> tuple[torch.nn.Module, torch.nn.Module]:
    torch.manual_seed(seed)
    a = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 3))
    b = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 3))
    b.load_state_dict(a.state_dict())
    return a, b


@pytest.mark.parametrize("fused", [True, False])
def test_adam_takes_torchs_steps_and_state_through_a_state_dict(fused: bool) -> None:
    ours_net, torch_net = _pair(0)
    kw = {"lr": 0.05, "eps": 1e-5, "fused": fused}

    def groups(net: torch.nn.Module) -> list[dict]:  # two groups, as with algo.critic_lr
        return [{"params": net[0].parameters()}, {"params": net[2].parameters(), "lr": 0.01}]

    ours, theirs = Adam(groups(ours_net), **kw), torch.optim.Adam(groups(torch_net), **kw)
    g = torch.Generator().manual_seed(1)
    for step in range(6):
        x = torch.randn(16, 4, generator=g)
        for net, opt in ((ours_net, ours), (torch_net, theirs)):
            opt.zero_grad()
            net(x).pow(2).mean().backward()
            opt.step()
        if step == 2:  # a resume: a fresh optimizer loads the state saved mid-way
            state = ours.state_dict()
            ours = Adam(groups(ours_net), **kw)
            ours.load_state_dict(state)
    for p, q in zip(ours_net.parameters(), torch_net.parameters(), strict=True):
        assert torch.equal(p, q)
    assert str(ours.state_dict()) == str(theirs.state_dict())
    ours.zero_grad()
    assert all(p.grad is None for p in ours_net.parameters())


def test_fused_steps_skip_torchs_python_and_take_its_steps(monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    from ppo_cli import optim

    calls = []
    step = optim._STEP
    monkeypatch.setattr(optim, "_STEP", lambda *a: calls.append(1) or step(*a))
    ours_net, torch_net = _pair(2)
    kw = {"lr": 0.05, "eps": 1e-5, "fused": True, "weight_decay": 0.01, "betas": (0.8, 0.99)}
    ours = Adam(ours_net.parameters(), **kw)
    theirs = torch.optim.Adam(torch_net.parameters(), **kw)
    g = torch.Generator().manual_seed(3)
    for i in range(8):
        x = torch.randn(16, 4, generator=g)
        for net, opt in ((ours_net, ours), (torch_net, theirs)):
            opt.param_groups[0]["lr"] = 0.05 * (1 - i / 8)  # an annealed rate
            opt.zero_grad()
            # step 5: the last layer's bias has no gradient (torch's step skips it)
            out = net[2](net[1](net[0](x))) if i != 5 else (net[1](net[0](x)) @ net[2].weight.T)
            out.pow(2).mean().backward()
            opt.step()
    assert calls == [1, 1], "torch's step: the first one, and the one with a gradient missing"
    for p, q in zip(ours_net.parameters(), torch_net.parameters(), strict=True):
        assert torch.equal(p, q)
    assert str(ours.state_dict()) == str(theirs.state_dict())
    # a cleared state starts again from torch's step, as torch's Adam does
    x = torch.randn(16, 4, generator=g)
    for net, opt in ((ours_net, ours), (torch_net, theirs)):
        opt.state.clear()
        opt.zero_grad()
        net(x).pow(2).mean().backward()
        opt.step()
    assert calls == [1, 1, 1]
    for p, q in zip(ours_net.parameters(), torch_net.parameters(), strict=True):
        assert torch.equal(p, q)


@pytest.mark.e2e
def test_a_run_imports_no_dynamo(tmp_path: Path) -> None:
    # a process of its own: this one imported torch._dynamo long ago (torch.compile tests)
    code = textwrap.dedent("""
        import sys
        import ppo_cli
        ppo_cli.run(["total_timesteps=256", "env.num_envs=2", "algo.num_steps=64",
                     "eval.episodes=1", "eval.final_episodes=1"], run_dir=sys.argv[1])
        assert "torch._dynamo" not in sys.modules, "torch._dynamo was imported"
    """)
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
