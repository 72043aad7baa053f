"""Small torch networks shared by the initiation learners (plain torch, no SB3 needed).

Classes:
    ObsEncoder: encodes a Box (vector or image) or a Dict of Boxes into one feature vector;
        images go through a small CNN, vectors are flattened.
    GoalValueNet: ``(obs, goal[, action]) -> logits [B, n_out]``: the encoder, the goal (and the
        action, for continuous critics) concatenated, then an MLP.

Functions:
    is_image_space: SB3's rule (uint8 Box with 3 dims, 1/3/4 channels first or last).
    as_obs_dict: view an observation (array or dict) as ``{key: array}`` for the encoder.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

__all__ = ["ObsEncoder", "GoalValueNet", "is_image_space", "as_obs_dict", "obs_keys", "SINGLE"]

#: the key a plain (non-Dict) observation is stored under.
SINGLE = "_"


def is_image_space(space: spaces.Space) -> bool:
    """True for a uint8 Box with 3 dims and 1, 3 or 4 channels (first or last)."""
    if not isinstance(space, spaces.Box) or space.dtype != np.uint8 or len(space.shape) != 3:
        return False
    return space.shape[0] in (1, 3, 4) or space.shape[-1] in (1, 3, 4)


def _channels_first(space: spaces.Box) -> bool:
    return space.shape[0] in (1, 3, 4) and space.shape[-1] not in (1, 3, 4)


def obs_keys(observation_space: spaces.Space) -> dict[str, spaces.Box]:
    """``{key: Box}`` for a Box or a Dict of Boxes; raise TypeError for anything else."""
    if isinstance(observation_space, spaces.Box):
        return {SINGLE: observation_space}
    if isinstance(observation_space, spaces.Dict):
        out = {}
        for k, s in observation_space.spaces.items():
            if not isinstance(s, spaces.Box):
                raise TypeError(
                    f"observation_space[{k!r}] must be a Box, got {s}; "
                    "initiation learners take Box or Dict-of-Box observations"
                )
            out[k] = s
        return out
    raise TypeError(
        f"observation_space must be a gymnasium Box or Dict of Boxes, got {observation_space}"
    )


def as_obs_dict(obs: Any, keys: Sequence[str]) -> dict[str, np.ndarray]:
    """View ``obs`` (an array, or a mapping with at least ``keys``) as ``{key: array}``."""
    if isinstance(obs, Mapping):
        missing = [k for k in keys if k not in obs]
        if missing:
            raise KeyError(f"observation dict lacks key(s) {missing}; expected {list(keys)}")
        return {k: obs[k] for k in keys}
    if list(keys) != [SINGLE]:
        raise TypeError(f"expected a dict observation with keys {list(keys)}, got an array")
    return {SINGLE: obs}


class _Cnn(nn.Module):
    """Nature-DQN CNN for images of side >= 36, a two-layer 3x3 CNN for smaller ones."""

    def __init__(self, space: spaces.Box, features: int = 256) -> None:
        super().__init__()
        self.channels_first = _channels_first(space)
        c, h, w = space.shape if self.channels_first else (space.shape[2], *space.shape[:2])
        if min(h, w) >= 36:
            conv = [nn.Conv2d(c, 32, 8, 4), nn.ReLU(), nn.Conv2d(32, 64, 4, 2), nn.ReLU()]
            conv += [nn.Conv2d(64, 64, 3, 1), nn.ReLU(), nn.Flatten()]
        else:
            conv = [nn.Conv2d(c, 16, 3, 1, 1), nn.ReLU(), nn.Conv2d(16, 32, 3, 1, 1), nn.ReLU()]
            conv += [nn.Flatten()]
        self.conv = nn.Sequential(*conv)
        with torch.no_grad():
            n = self.conv(torch.zeros(1, c, h, w)).shape[1]
        self.head = nn.Sequential(nn.Linear(n, features), nn.ReLU())
        self.out_dim = features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.float() / 255.0
        if not self.channels_first:
            x = x.permute(0, 3, 1, 2)
        return self.head(self.conv(x))


class ObsEncoder(nn.Module):
    """Encode ``{key: tensor}`` observations: a CNN per image key, a flatten per vector key."""

    def __init__(self, observation_space: spaces.Space, *, cnn_features: int = 256) -> None:
        super().__init__()
        self.space_by_key = obs_keys(observation_space)
        self.keys = list(self.space_by_key)
        self.cnns = nn.ModuleDict()
        self.out_dim = 0
        for k, s in self.space_by_key.items():
            if is_image_space(s):
                self.cnns[k] = _Cnn(s, cnn_features)
                self.out_dim += self.cnns[k].out_dim
            else:
                self.out_dim += int(np.prod(s.shape))

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        parts = []
        for k in self.keys:
            x = obs[k]
            parts.append(self.cnns[k](x) if k in self.cnns else x.float().flatten(1))
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)


def mlp(in_dim: int, net_arch: Sequence[int], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in net_arch:
        layers += [nn.Linear(in_dim, h), nn.ReLU()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


def _run_mlp(seq: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``seq(x)`` for an :func:`mlp` stack: the same ops on the same parameters, without
    nn.Module's per-layer call machinery (hooks on the layers themselves are not run; hooks on
    the module that owns ``seq`` are)."""
    for m in seq:
        if type(m) is nn.Linear:
            x = F.linear(x, m.weight, m.bias)
        elif type(m) is nn.ReLU and not m.inplace:
            x = torch.relu(x)
        else:
            x = m(x)
    return x


class GoalValueNet(nn.Module):
    """``logits = MLP([encode(obs), goal, action])``, shape ``[B, n_out]``.

    Args:
        observation_space: Box (vector or image) or Dict of Boxes.
        goal_dim: length of the goal vector (0: no goal input, e.g. a per-option classifier).
        n_out: outputs (number of discrete actions for a Q head, 1 for a critic/classifier).
        action_dim: length of the action vector concatenated to the input (continuous critics).
        net_arch: hidden layer sizes of the MLP (``()``: linear, i.e. tabular on one-hot input).
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        *,
        goal_dim: int,
        n_out: int,
        action_dim: int = 0,
        net_arch: Sequence[int] = (256, 256),
    ) -> None:
        super().__init__()
        self.encoder = ObsEncoder(observation_space)
        self.goal_dim, self.action_dim = int(goal_dim), int(action_dim)
        self.mlp = mlp(self.encoder.out_dim + self.goal_dim + self.action_dim, net_arch, n_out)

    def forward(
        self,
        obs: Mapping[str, torch.Tensor],
        goal: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
    ) -> torch.Tensor:
        enc = self.encoder
        if enc.cnns:
            parts = [enc(obs)]
        else:  # the vectors ObsEncoder would concatenate, in one cat with the goal (same values)
            parts = [obs[k].float().flatten(1) for k in enc.keys]
        if self.goal_dim:
            parts.append(goal.float())
        if self.action_dim:
            parts.append(action.float())
        return _run_mlp(self.mlp, parts[0] if len(parts) == 1 else torch.cat(parts, dim=1))
