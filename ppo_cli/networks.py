"""Actor (MLP body, an optional recurrent layer, action head) and critic (the same on the
local observation or the global state)."""

from __future__ import annotations

import functools
import logging
import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Distribution, Independent, Normal

from ppo_cli.config import ModelConfig
from ppo_cli.errors import ConfigError

log = logging.getLogger(__name__)

# multiply-adds of the Nature CNN's convolutions on one 84x84 frame of 4 channels (Atari's)
ATARI_FRAME_MACS = 7_737_344

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def layer_init(layer: nn.Linear, gain: float = float(np.sqrt(2)), bias: float = 0.0) -> nn.Linear:
    """Orthogonal weights, constant bias (the PPO implementation detail)."""
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.constant_(layer.bias, bias)
    return layer


def default_init(module: nn.Module) -> None:
    """PyTorch's own initialisation for every layer of ``module`` (model.ortho_init=false),
    in place of the orthogonal one; a Gaussian's log-std stays at model.log_std_init."""
    for layer in module.modules():
        if isinstance(layer, (nn.Linear, nn.Conv2d, nn.GRU, nn.LSTM)):
            layer.reset_parameters()


def mlp(in_dim: int, hidden: list[int], activation: str) -> nn.Sequential:
    layers: list[nn.Module] = []
    for size in hidden:
        layers += [layer_init(nn.Linear(in_dim, size)), ACTIVATIONS[activation]()]
        in_dim = size
    return nn.Sequential(*layers)


def image_layout(space: gym.Space[Any] | None
                 ) -> tuple[tuple[int, int, int], bool, float] | None:
    """``((C, H, W), channels_last, scale)`` of an image observation (a 3-D Box; uint8
    pixels: channels first where the first axis is the smallest and below the last, as
    Stable-Baselines3 tells them apart, ``(8, 84, 84)`` of 8 stacked frames too; other boxes
    (a game's board planes, go's ``(N, N, 17)``): channels first where the first axis is at
    most 4, the last is not, and the first is below the second (a square board's two sides
    come first: go's ``(3, 3, 17)`` too); else channels last; uint8 pixels scaled by 1/255);
    None for any other space."""
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 3:
        return None
    a, b, c = (int(x) for x in space.shape)
    pixels = space.dtype == np.uint8
    last = not (a < c and a <= b) if pixels else not (a <= 4 < c and a < b)
    shape = (c, a, b) if last else (a, b, c)
    return shape, last, (1.0 / 255.0 if pixels else 1.0)


class ImageEncoder(nn.Module):
    """Flattened image rows ``[..., H * W * C]`` -> features ``[..., F]``: the Nature CNN
    (Mnih et al. 2015: 8x8/4, 4x4/2, 3x3/1 convolutions, 32-64-64 channels) for frames of 36
    pixels a side or more, and for small grids (MiniGrid's 7x7, MinAtar's 10x10) two 3x3
    convolutions (16, 32 channels, padded) that keep every cell."""

    def __init__(self, shape: tuple[int, int, int], channels_last: bool, scale: float):
        super().__init__()
        C, H, W = shape
        self.shape, self.channels_last, self.scale = shape, channels_last, scale
        if min(H, W) >= 36:
            layers = [nn.Conv2d(C, 32, 8, 4), nn.ReLU(), nn.Conv2d(32, 64, 4, 2), nn.ReLU(),
                      nn.Conv2d(64, 64, 3, 1), nn.ReLU()]
        elif min(H, W) >= 3:
            layers = [nn.Conv2d(C, 16, 3, padding=1), nn.ReLU(),
                      nn.Conv2d(16, 32, 3, padding=1), nn.ReLU()]
        else:
            raise ConfigError(f"model.encoder=cnn: the image {H}x{W} (channels {C}) is too "
                              "small for a convolution (3 pixels a side at least); use "
                              "model.encoder=mlp")
        for layer in layers:
            if isinstance(layer, nn.Conv2d):
                nn.init.orthogonal_(layer.weight, float(np.sqrt(2)))
                assert layer.bias is not None
                nn.init.constant_(layer.bias, 0.0)
        self.convs = nn.Sequential(*layers, nn.Flatten())
        self.out_dim, macs = trace_convs(self.convs, (C, H, W))
        if macs > 4 * ATARI_FRAME_MACS:
            warn_large_image((C, H, W), macs / ATARI_FRAME_MACS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        C, H, W = self.shape
        lead = x.shape[:-1]
        img = x.reshape(-1, H, W, C).permute(0, 3, 1, 2) if self.channels_last else (
            x.reshape(-1, C, H, W))
        return self.convs(img * self.scale).reshape(*lead, self.out_dim)


def trace_convs(convs: nn.Sequential, shape: tuple[int, int, int]) -> tuple[int, int]:
    """One image of ``shape`` ``(C, H, W)`` through ``convs``: the features out, and the
    multiply-adds of its convolutions."""
    total, x = 0, torch.zeros(1, *shape)
    with torch.no_grad():
        for layer in convs:
            y = layer(x)
            if isinstance(layer, nn.Conv2d):
                kh, kw = layer.kernel_size
                total += y.numel() * layer.in_channels * kh * kw
            x = y
    return int(x.shape[1]), total


@functools.cache
def warn_large_image(shape: tuple[int, int, int], atari_frames: float) -> None:
    """Once per image shape: frames this large make every step slow (a Butterfly env's full
    screen, without the resize that configs/env/pistonball.yaml does)."""
    C, H, W = shape
    log.warning(f"the CNN on {H}x{W} images ({C} channels) costs {atari_frames:.0f} times an "
                "84x84 Atari frame per row, so its updates will be slow: shrink the observations "
                "with env.wrappers (SuperSuit's resize_v1), and where the image is env.state()'s "
                "screen, give the critic env.state=concat (both as configs/env/pistonball.yaml)")


# parts of a flattened observation, in flatten order: (size, image layout or None)
Segments = list[tuple[int, tuple[tuple[int, int, int], bool, float] | None]]


def obs_segments(space: gym.Space[Any]) -> Segments:
    """The parts of ``space``'s flattened observation (``gym.spaces.flatten``'s order): an
    image Box each on its own, the other parts merged where they are next to each other."""
    if isinstance(space, gym.spaces.Dict | gym.spaces.Tuple):
        subs = space.spaces.values() if isinstance(space, gym.spaces.Dict) else space.spaces
        out: Segments = []
        for sub in subs:
            for size, layout in obs_segments(sub):
                if layout is None and out and out[-1][1] is None:
                    out[-1] = (out[-1][0] + size, None)
                else:
                    out.append((size, layout))
        return out
    return [(int(gym.spaces.flatdim(space)), image_layout(space))]


class ObsEncoder(nn.Module):
    """A CNN on each image part of a flattened observation; the other parts (a Dict's vector
    entries) pass as they are; the features of all parts concatenated. With ``shared``, image
    parts of one layout share one CNN, run once on all of them (a centralised critic's state
    of every agent's image: the same encoder for each agent's view)."""

    def __init__(self, segments: Segments, shared: bool = False):
        super().__init__()
        self.sizes = [size for size, _ in segments]
        # for each segment: the index of its CNN in parts, or -1 (passed as it is)
        self.which: list[int] = []
        if shared:
            layouts = list(dict.fromkeys(lay for _, lay in segments if lay is not None))
            self.parts = nn.ModuleList([ImageEncoder(*layout) for layout in layouts])
            self.which = [-1 if lay is None else layouts.index(lay) for _, lay in segments]
        else:  # one module per segment (an Identity where it is not an image)
            self.parts = nn.ModuleList([nn.Identity() if lay is None else ImageEncoder(*lay)
                                        for _, lay in segments])
            self.which = [-1 if lay is None else i for i, (_, lay) in enumerate(segments)]
        self.out_dim = sum(size if w < 0 else self.parts[w].out_dim  # type: ignore[misc]
                           for size, w in zip(self.sizes, self.which, strict=True))
        # the segments each part encodes
        self.groups = [[i for i, w in enumerate(self.which) if w == k]
                       for k in range(len(self.parts))]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pieces = list(x.split(self.sizes, dim=-1))
        out: list[torch.Tensor] = list(pieces)
        for part, idx in zip(self.parts, self.groups, strict=True):
            if not idx:  # an Identity: its piece passes as it is
                continue
            if len(idx) == 1:
                out[idx[0]] = part(pieces[idx[0]])
            else:  # one CNN call on all the parts it encodes
                features = part(torch.stack([pieces[i] for i in idx], dim=-2))
                for j, i in enumerate(idx):
                    out[i] = features[..., j, :]
        return out[0] if len(out) == 1 else torch.cat(out, dim=-1)


class EncodedBody(nn.Module):
    """An observation encoder on the first ``obs_dim`` inputs, its features with the rest
    (agent ids) into the MLP."""

    def __init__(self, encoder: ObsEncoder, obs_dim: int, extra: int, hidden: list[int],
                 activation: str):
        super().__init__()
        self.encoder, self.obs_dim = encoder, obs_dim
        self.mlp = mlp(encoder.out_dim + extra, hidden, activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features = self.encoder(x[..., :self.obs_dim])
        if x.shape[-1] > self.obs_dim:
            features = torch.cat([features, x[..., self.obs_dim:]], dim=-1)
        return self.mlp(features)


def encoder_for(model: ModelConfig, obs_space: gym.Space[Any] | None, required: bool = True
                ) -> Segments | None:
    """The observation's parts when a CNN encodes some of them under ``model.encoder`` (None:
    the MLP alone; ``required``: a ConfigError where ``model.encoder=cnn`` finds no image). A
    PettingZoo ``{observation, action_mask}`` Dict is its observation."""
    if obs_space is None:
        return None
    from ppo_cli.envs.spaces import mask_spec

    segments = obs_segments(mask_spec(obs_space)[0])
    has_image = any(layout is not None for _, layout in segments)
    if model.encoder == "cnn" and not has_image and required:
        raise ConfigError(f"model.encoder=cnn: the observation {obs_space} has no image (a 3-D "
                          "Box)")
    return segments if has_image and model.encoder != "mlp" else None


class Memory(nn.Module):
    """A GRU or LSTM layer over per-row features whose state is reset where a row's episode
    starts.

    The state of ``N`` rows is one tensor ``[N, k, H]`` (``k`` = 1 for a GRU, 2 for an LSTM's
    hidden and cell states), so that rollouts store and checkpoints keep it like any other
    per-agent array. Weights are orthogonal with zero biases (CleanRL's ppo_atari_lstm and the
    official MAPPO code).
    """

    def __init__(self, kind: str, in_dim: int, hidden: int):
        super().__init__()
        if kind not in ("gru", "lstm"):
            raise ValueError(f"model.recurrent={kind!r}: must be gru or lstm")
        self.kind, self.hidden = kind, hidden
        self.parts = 2 if kind == "lstm" else 1
        self.rnn: nn.GRU | nn.LSTM = (nn.LSTM if kind == "lstm" else nn.GRU)(in_dim, hidden)
        for name, param in self.rnn.named_parameters():
            if "bias" in name:
                nn.init.constant_(param, 0.0)
            else:
                nn.init.orthogonal_(param, 1.0)

    def initial(self, *rows: int, device: torch.device | str | None = None) -> torch.Tensor:
        """The state of rows that have seen nothing: zeros ``[*rows, k, H]``."""
        return torch.zeros(*rows, self.parts, self.hidden, device=device)

    def _step(self, x: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step ``x [N, D]`` through the layer's cell (the layer's own weights), without
        the sequence layer's per-call overhead: what a rollout step runs."""
        rnn = self.rnn
        weights: tuple[torch.Tensor, ...] = (rnn.weight_ih_l0, rnn.weight_hh_l0,  # type: ignore
                                             rnn.bias_ih_l0, rnn.bias_hh_l0)
        if self.kind == "lstm":
            h, c = torch._VF.lstm_cell(x, (state[:, 0], state[:, 1]), *weights)
            return h, torch.stack([h, c], 1)
        h = torch._VF.gru_cell(x, state[:, 0], *weights)
        return h, h[:, None]

    def _run(self, x: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if x.shape[0] == 1:
            y, after = self._step(x[0], state)
            return y[None], after
        h = state.transpose(0, 1).contiguous()  # [k, N, H]: the layer's own layout
        if isinstance(self.rnn, nn.LSTM):
            y, (h1, c1) = self.rnn(x, (h[:1], h[1:]))
            return y, torch.cat([h1, c1]).transpose(0, 1)
        y, h1 = self.rnn(x, h)
        return y, h1.transpose(0, 1)

    def forward(self, x: torch.Tensor, state: torch.Tensor, starts: torch.Tensor | None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``x [L, N, D]`` from ``state [N, k, H]``; ``starts [L, N]`` (bool) resets a row's
        state to zeros before step ``l`` (None: no reset, the update's sequences). Returns the
        outputs ``[L, N, H]`` and the state after the last step.

        The layer runs over the spans between the steps where some row starts anew (one call
        when no episode starts inside the sequence), which gives what a step-by-step loop
        would.
        """
        if starts is None:
            return self._run(x, state)
        keep = (~starts).to(x.dtype)
        if x.shape[0] == 1:  # a rollout's or an evaluation's step
            return self._run(x, state * keep[0, :, None, None])
        cuts = [0, *(torch.nonzero(starts[1:].any(1)).flatten() + 1).tolist(), x.shape[0]]
        out = []
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            state = state * keep[lo, :, None, None]
            y, state = self._run(x[lo:hi], state)
            out.append(y)
        return (out[0] if len(out) == 1 else torch.cat(out)), state


class CategoricalHead(nn.Module):
    """Logits over a Discrete action space."""

    def __init__(self, in_dim: int, n: int):
        super().__init__()
        self.logits = layer_init(nn.Linear(in_dim, n), gain=0.01)

    def masked_logits(self, features: torch.Tensor, mask: torch.Tensor | None = None
                      ) -> torch.Tensor:
        """``mask`` (bool, legal actions): illegal actions' logits at the lowest float."""
        logits = self.logits(features)
        if mask is not None:
            logits = logits.masked_fill(~mask, torch.finfo(logits.dtype).min)
        return logits

    def forward(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> Distribution:
        """``mask`` (bool, legal actions): illegal actions get probability 0."""
        return Categorical(logits=self.masked_logits(features, mask), validate_args=False)

    def greedy(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """The most likely legal action, from the logits (no distribution built)."""
        return self.masked_logits(features, mask).argmax(-1)

    def sample(self, features: torch.Tensor, mask: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """A rollout step's sampled actions and their log-probabilities: the values, and the
        draws from torch's generator, of ``Categorical(logits).sample()`` and ``log_prob``,
        without building the distribution (its checks and lazy attributes cost as much as
        the step's network on small batches)."""
        logits = self.masked_logits(features, mask)
        logits = logits - logits.logsumexp(dim=-1, keepdim=True)  # as Categorical normalizes
        n = logits.shape[-1]
        probs = torch.softmax(logits, dim=-1)  # torch.distributions' logits_to_probs
        action = torch.multinomial(probs.reshape(-1, n), 1, True).T.reshape(logits.shape[:-1])
        return action, logits.gather(-1, action.unsqueeze(-1)).squeeze(-1)

    @staticmethod
    def mode(dist: Distribution) -> torch.Tensor:
        assert isinstance(dist, Categorical)
        return dist.probs.argmax(-1)


class BoxHead(nn.Module):
    """A Gaussian head's action bounds (``low``, ``high``: the Box's, infinite where it has
    none; not saved in checkpoints) and the squared distance of a mean beyond them."""

    low: torch.Tensor
    high: torch.Tensor

    def __init__(self, act_dim: int, low: Any = None, high: Any = None):
        super().__init__()
        for name, bound, sign in (("low", low, -1.0), ("high", high, 1.0)):
            value = (torch.full((act_dim,), sign * float("inf")) if bound is None
                     else torch.as_tensor(np.asarray(bound, dtype=np.float32)).reshape(act_dim))
            self.register_buffer(name, value, persistent=False)

    def bounds_excess(self, dist: Distribution) -> torch.Tensor:
        """Per row, the squared distance of the mean outside ``[low, high]``, summed over the
        action dimensions (0 inside them): rl_games' bounds loss, without its soft margin."""
        mean = dist.mean
        return (torch.relu(mean - self.high).square()
                + torch.relu(self.low - mean).square()).sum(-1)


class GaussianHead(BoxHead):
    """A diagonal Gaussian over a 1-D Box: state-dependent mean, state-independent log-std
    (``log_std_init`` at the start).

    Log-probabilities and entropies are summed over the action dimensions. The sample itself
    is what the log-probability refers to; the env adapters clip it to the bounds.
    """

    def __init__(self, in_dim: int, act_dim: int, log_std_init: float = 0.0,
                 low: Any = None, high: Any = None):
        super().__init__(act_dim, low, high)
        self.mean = layer_init(nn.Linear(in_dim, act_dim), gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))

    def forward(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> Distribution:
        mean = self.mean(features)
        std = self.log_std.expand_as(mean).exp()
        return Independent(Normal(mean, std, validate_args=False), 1, validate_args=False)

    def greedy(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """The mean action."""
        return self.mean(features)

    @staticmethod
    def mode(dist: Distribution) -> torch.Tensor:
        return dist.mean


class StateDependentNormal(Independent):
    """gSDE's action distribution: a diagonal Gaussian whose variance in dimension j is
    ``sum_i latent_i^2 sigma_ij^2``, the variance of ``latent @ noise`` for a noise matrix of
    independent ``N(0, sigma_ij^2)`` entries. :meth:`explore` is that sample for a given
    matrix; ``sample()`` draws fresh independent noise from the same Gaussian."""

    def __init__(self, mean: torch.Tensor, std: torch.Tensor, latent: torch.Tensor):
        super().__init__(Normal(mean, std, validate_args=False), 1, validate_args=False)
        self.latent = latent

    def explore(self, noise: torch.Tensor) -> torch.Tensor:
        """The mean plus ``latent @ noise`` (``noise [*rows, F, act]``, broadcast over any
        leading dims of the distribution's rows)."""
        return self.mean + (self.latent.unsqueeze(-2) @ noise).squeeze(-2)


class SDEHead(BoxHead):
    """Generalized state-dependent exploration (Raffin et al. 2022; Stable-Baselines3's
    ``use_sde`` with ``full_std``): the mean as in :class:`GaussianHead`; a log-std per
    (feature, action dimension), the std of the noise matrix's entries; the features that
    the noise multiplies are the actor's last hidden layer, detached, so that exploration
    does not train the body (SB3's ``learn_features=False``)."""

    def __init__(self, in_dim: int, act_dim: int, log_std_init: float = 0.0,
                 low: Any = None, high: Any = None):
        super().__init__(act_dim, low, high)
        self.mean = layer_init(nn.Linear(in_dim, act_dim), gain=0.01)
        self.log_std = nn.Parameter(torch.full((in_dim, act_dim), float(log_std_init)))

    def forward(self, features: torch.Tensor,
                mask: torch.Tensor | None = None) -> StateDependentNormal:
        latent = features.detach()
        variance = (latent * latent) @ self.log_std.exp().square()
        return StateDependentNormal(self.mean(features), (variance + 1e-6).sqrt(), latent)

    def noise(self, rows: tuple[int, ...]) -> torch.Tensor:
        """A fresh noise matrix per row: ``[*rows, F, act]`` of ``N(0, sigma^2)`` entries
        (torch's global generator, as the rollout's other samples)."""
        std = self.log_std.detach().exp()
        return torch.randn(*rows, *std.shape, device=std.device) * std

    def greedy(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """The mean action (no noise)."""
        return self.mean(features)

    @staticmethod
    def mode(dist: Distribution) -> torch.Tensor:
        return dist.mean


class MultiCategorical:
    """Independent categoricals, one per MultiDiscrete dimension; log-probs and entropies
    summed over the dimensions."""

    def __init__(self, logits: list[torch.Tensor]):
        self.dists = [Categorical(logits=x, validate_args=False) for x in logits]

    def sample(self) -> torch.Tensor:
        return torch.stack([d.sample() for d in self.dists], dim=-1)

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        return torch.stack([d.log_prob(actions[..., i]) for i, d in enumerate(self.dists)],
                           dim=-1).sum(-1)

    def entropy(self) -> torch.Tensor:
        return torch.stack([d.entropy() for d in self.dists], dim=-1).sum(-1)


class MultiCategoricalHead(nn.Module):
    """Logits for each dimension of a MultiDiscrete action space."""

    def __init__(self, in_dim: int, nvec: list[int]):
        super().__init__()
        self.nvec = nvec
        self.logits = layer_init(nn.Linear(in_dim, sum(nvec)), gain=0.01)

    def forward(self, features: torch.Tensor,
                mask: torch.Tensor | None = None) -> MultiCategorical:
        return MultiCategorical(list(self.logits(features).split(self.nvec, dim=-1)))

    def greedy(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Each dimension's most likely value, from the logits."""
        return torch.stack([x.argmax(-1) for x in self.logits(features).split(self.nvec, dim=-1)],
                           dim=-1)

    @staticmethod
    def mode(dist: MultiCategorical) -> torch.Tensor:
        return torch.stack([d.probs.argmax(-1) for d in dist.dists], dim=-1)


Head = CategoricalHead | GaussianHead | SDEHead | MultiCategoricalHead


def make_head(action_space: gym.Space[Any], in_dim: int,
              model: ModelConfig | None = None) -> Head:
    """The action head for a space (the env adapters reject spaces without one);
    ``model.sde`` and ``model.log_std_init`` choose and start a continuous one."""
    model = model or ModelConfig()
    if isinstance(action_space, gym.spaces.Box) and len(action_space.shape) == 1:
        head = SDEHead if model.sde else GaussianHead
        return head(in_dim, int(action_space.shape[0]), model.log_std_init,
                    action_space.low, action_space.high)
    if model.sde:
        raise ConfigError(f"model.sde=true: needs a continuous (1-D Box) action space, not "
                          f"{action_space}; set model.sde=false")
    if isinstance(action_space, gym.spaces.Discrete):
        return CategoricalHead(in_dim, int(action_space.n))
    if isinstance(action_space, gym.spaces.MultiDiscrete) and len(action_space.shape) == 1:
        return MultiCategoricalHead(in_dim, [int(n) for n in action_space.nvec])
    raise ValueError(f"no action head for {action_space}")


class ActorCritic(nn.Module):
    """A shared actor on each agent's observation and a critic on its observation or the state.

    Inputs are per-agent rows ``[..., A, D]``; with ``agent_id`` a one-hot agent index is
    appended to both networks' inputs.
    """

    def __init__(
        self,
        obs_dim: int,
        state_dim: int,
        num_agents: int,
        action_space: gym.Space[Any],
        model: ModelConfig,
        critic: str = "local",
        agent_id: bool = False,
        obs_space: gym.Space[Any] | None = None,
        state_space: gym.Space[Any] | None = None,
    ):
        super().__init__()
        if critic not in ("local", "global"):
            raise ValueError(f"critic={critic!r}: must be local or global")
        self.num_agents = num_agents
        self.global_critic = critic == "global"
        self.agent_id = agent_id
        extra = num_agents if agent_id else 0
        # a recurrent layer between each body and its output layer (model.recurrent)
        rnn = model.recurrent_hidden if model.recurrent is not None else None
        # a CNN on image observations (model.encoder), in front of each MLP; a global
        # critic's on the image parts of the state (state_space: every agent's observation,
        # concatenated, or the env's state()), one CNN per image layout
        self.image = encoder_for(model, obs_space)
        critic_image = self.image
        if self.global_critic:
            critic_image = encoder_for(model, state_space, required=False)
            if self.image is not None and state_space is None:
                raise ValueError("a global critic over image observations needs state_space")
        self.critic_image = critic_image
        critic_in = state_dim if self.global_critic else obs_dim
        # model.recurrent_first: the recurrent layer reads the input and each body its outputs
        # (Stable-Baselines3's RecurrentPPO layout); else each body reads the input and the
        # recurrent layer its features
        self.memory_first = rnn is not None and model.recurrent_first
        if self.memory_first and (self.image is not None or critic_image is not None):
            raise ConfigError("model.recurrent_first=true: not with a CNN encoder (the "
                              "recurrent layer would read raw pixels); set it false")
        # built in this order (actor body, head, critic body, value layer), so that a seed
        # gives the weights it gave before
        critic_body: nn.Module
        self.actor_body: nn.Module
        if rnn is not None and self.memory_first:
            self.actor_body = mlp(rnn, model.actor_hidden, model.activation)
            self.head = make_head(action_space, model.actor_hidden[-1], model)
            critic_body = mlp(rnn, model.critic_hidden, model.activation)
            critic_out = model.critic_hidden[-1]
        else:
            self.actor_body = self._body(obs_dim, extra, model.actor_hidden, model.activation,
                                         self.image)
            self.head = make_head(action_space, rnn or model.actor_hidden[-1], model)
            critic_body = self._body(critic_in, extra, model.critic_hidden, model.activation,
                                     critic_image, shared=self.global_critic)
            critic_out = rnn or model.critic_hidden[-1]
        # the critic: body, then its value layer (critic[0] and critic[1]; with a recurrent
        # layer, critic_memory runs between the two, or before both)
        self.critic = nn.Sequential(critic_body,
                                    layer_init(nn.Linear(critic_out, 1), gain=1.0))
        # built last, so that an MLP's initial weights from a seed stay what they were
        self.actor_memory = self.critic_memory = None
        if model.recurrent is not None:
            self.actor_memory = Memory(
                model.recurrent, obs_dim + extra if self.memory_first
                else model.actor_hidden[-1], model.recurrent_hidden)
            self.critic_memory = Memory(
                model.recurrent, critic_in + extra if self.memory_first
                else model.critic_hidden[-1], model.recurrent_hidden)
        self.register_buffer("eye", torch.eye(num_agents), persistent=False)
        if not model.ortho_init:
            default_init(self)

    @staticmethod
    def _body(obs_dim: int, extra: int, hidden: list[int], activation: str,
              image: Segments | None, shared: bool = False) -> nn.Module:
        if image is None:
            return mlp(obs_dim + extra, hidden, activation)
        return EncodedBody(ObsEncoder(image, shared), obs_dim, extra, hidden, activation)

    @property
    def recurrent(self) -> bool:
        return self.actor_memory is not None

    def actor_parameters(self) -> list[nn.Parameter]:
        """The actor's parameters (body, recurrent layer and head)."""
        memory = [] if self.actor_memory is None else list(self.actor_memory.parameters())
        return [*self.actor_body.parameters(), *memory, *self.head.parameters()]

    def critic_parameters(self) -> list[nn.Parameter]:
        """The critic's parameters (body, recurrent layer and value layer)."""
        memory = [] if self.critic_memory is None else list(self.critic_memory.parameters())
        return [*self.critic.parameters(), *memory]

    def _with_id(self, x: torch.Tensor) -> torch.Tensor:
        if not self.agent_id:
            return x
        eye: torch.Tensor = self.eye  # type: ignore[assignment]
        ids = eye.expand(*x.shape[:-2], self.num_agents, self.num_agents)
        return torch.cat([x, ids], dim=-1)

    def actor_input(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs [..., A, D]`` -> actor rows ``[..., A, D']``."""
        return self._with_id(obs)

    def critic_input(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """``obs [..., A, D]``, ``state [..., S]`` -> critic rows ``[..., A, C]``."""
        if self.global_critic:
            x = state.unsqueeze(-2).expand(*state.shape[:-1], self.num_agents, state.shape[-1])
        else:
            x = obs
        return self._with_id(x)

    def dist(self, actor_in: torch.Tensor, action_mask: torch.Tensor | None = None
             ) -> Distribution | MultiCategorical:
        return self.head(self.actor_body(actor_in), action_mask)

    def value(self, critic_in: torch.Tensor) -> torch.Tensor:
        return self.critic(critic_in).squeeze(-1)

    # -- recurrent: inputs [L, *rows, D], states [*rows, k, H], starts [L, *rows] -------------

    def _sequence(self, body: nn.Module, memory: Memory, x: torch.Tensor, state: torch.Tensor,
                  starts: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        rows = x.shape[1:-1]
        L, n = x.shape[0], math.prod(rows)
        x = x if self.memory_first else body(x)
        y, last = memory(x.reshape(L, n, -1), state.reshape(n, *state.shape[-2:]),
                         None if starts is None else starts.reshape(L, n))
        y = y.reshape(L, *rows, -1)
        return body(y) if self.memory_first else y, last.reshape(*rows, *last.shape[-2:])

    def dist_sequence(self, actor_in: torch.Tensor, state: torch.Tensor,
                      starts: torch.Tensor | None,
                      action_mask: torch.Tensor | None = None
                      ) -> tuple[Distribution | MultiCategorical, torch.Tensor]:
        """The action distributions of a sequence ``actor_in [L, *rows, D]`` from ``state``,
        reset where ``starts`` (None: nowhere); and the state after it."""
        assert self.actor_memory is not None
        y, last = self._sequence(self.actor_body, self.actor_memory, actor_in, state, starts)
        return self.head(y, action_mask), last

    def value_sequence(self, critic_in: torch.Tensor, state: torch.Tensor,
                       starts: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """The values ``[L, *rows]`` of a sequence ``critic_in [L, *rows, C]``, and the state
        after it."""
        assert self.critic_memory is not None
        y, last = self._sequence(self.critic[0], self.critic_memory, critic_in, state, starts)
        return self.critic[1](y).squeeze(-1), last

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False,
            action_mask: torch.Tensor | None = None) -> torch.Tensor:
        if deterministic:  # the head's greedy action, without building a distribution
            return self.head.greedy(self.actor_body(self.actor_input(obs)), action_mask)
        return self.dist(self.actor_input(obs), action_mask).sample()
