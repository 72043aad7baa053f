"""Policies for :class:`~sb3_initsets.rainbow.RainbowDQN`.

Classes:
    NoisyLinear: factorised-Gaussian noisy linear layer (Fortunato et al., 2018, Sec. 3).
    RainbowNetwork: features extractor + MLP head with optional dueling streams, C51 output and
        noisy layers; one instance is the online net, another the target net.
    RainbowPolicy (alias MlpPolicy), CnnPolicy, MultiInputPolicy: online + target networks and
        the optimizer, as in SB3's ``dqn/policies.py`` and sb3-contrib's ``qrdqn/policies.py``.
"""

from __future__ import annotations

import math
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn
from torch.nn import functional as F
from torch.nn.modules import module as _nn_module

__all__ = [
    "CnnPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "NoisyLinear",
    "RainbowNetwork",
    "RainbowPolicy",
]


def _scale_noise(x: th.Tensor) -> th.Tensor:
    """``f(x) = sign(x) sqrt(|x|)`` of factorised noise."""
    return x.sign() * x.abs().sqrt()


class NoisyLinear(nn.Module):
    """Linear layer ``y = (mu_w + sigma_w * eps_w) x + mu_b + sigma_b * eps_b`` with factorised noise.

    Factorised Gaussian noise (Fortunato et al., "Noisy Networks for Exploration", ICLR 2018,
    Sec. 3.2): ``eps_w = f(eps_out) f(eps_in)^T``, ``eps_b = f(eps_out)``, ``f(x) = sign(x) sqrt|x|``.
    Initialisation as in that section: ``mu ~ U[-1/sqrt(p), 1/sqrt(p)]`` and
    ``sigma = sigma_0 / sqrt(p)`` with ``p = in_features``.

    Noise changes only on :meth:`reset_noise`. The noise matrix ``eps_w`` is formed once per
    draw, and without autograd (acting, target evaluation) the noisy weights themselves are
    cached until the noise or the parameters change, so acting costs one plain ``F.linear``.

    :param in_features: input size.
    :param out_features: output size.
    :param sigma_0: initial noise scale ``sigma_0`` (0.5 in the paper).
    :raises ValueError: if ``sigma_0`` is negative.
    """

    def __init__(self, in_features: int, out_features: int, sigma_0: float = 0.5) -> None:
        super().__init__()
        if not sigma_0 >= 0.0:
            raise ValueError(f"NoisyLinear sigma_0 must be >= 0, got {sigma_0!r}")
        self.in_features = in_features
        self.out_features = out_features
        self.sigma_0 = sigma_0
        self.weight_mu = nn.Parameter(th.empty(out_features, in_features))
        self.weight_sigma = nn.Parameter(th.empty(out_features, in_features))
        self.bias_mu = nn.Parameter(th.empty(out_features))
        self.bias_sigma = nn.Parameter(th.empty(out_features))
        # Noise is state, not a parameter: kept out of state_dict so checkpoints hold only mu/sigma
        self.register_buffer("eps_in", th.zeros(in_features), persistent=False)
        self.register_buffer("eps_out", th.zeros(out_features), persistent=False)
        # Plain dict, mutated in place: avoids nn.Module.__setattr__ on the acting hot path
        self._cache: dict[str, Any] = {
            "noise_version": 0,
            "key": None,
            "weight": None,
            "bias": None,
            "weight_noise_version": -1,
            "weight_noise": None,
        }
        self.reset_parameters()
        self.reset_noise()

    def reset_parameters(self) -> None:
        bound = 1.0 / math.sqrt(self.in_features)
        nn.init.uniform_(self.weight_mu, -bound, bound)
        nn.init.uniform_(self.bias_mu, -bound, bound)
        nn.init.constant_(self.weight_sigma, self.sigma_0 * bound)
        nn.init.constant_(self.bias_sigma, self.sigma_0 * bound)

    @staticmethod
    def _scaled_noise(size: int, device: th.device) -> th.Tensor:
        return _scale_noise(th.randn(size, device=device))

    def reset_noise(self) -> None:
        """Draw fresh ``eps_in`` and ``eps_out``."""
        device = self.weight_mu.device
        self.set_noise(
            self._scaled_noise(self.in_features, device),
            self._scaled_noise(self.out_features, device),
        )

    def set_noise(self, eps_in: th.Tensor, eps_out: th.Tensor) -> None:
        """Use already-scaled noise ``f(eps_in)``, ``f(eps_out)``; the tensors are stored, not
        copied (a :class:`RainbowNetwork` passes views of one buffer it fills in one call).

        :raises ValueError: on a shape mismatch."""
        if eps_in.shape != (self.in_features,) or eps_out.shape != (self.out_features,):
            raise ValueError(
                f"NoisyLinear expects noise of shapes ({self.in_features},) and ({self.out_features},), "
                f"got {tuple(eps_in.shape)} and {tuple(eps_out.shape)}"
            )
        self._buffers["eps_in"] = eps_in
        self._buffers["eps_out"] = eps_out
        self._cache["noise_version"] += 1

    def forward(self, x: th.Tensor, use_noise: bool = True, per_sample: bool = False) -> th.Tensor:
        """:param use_noise: False evaluates the mean network (``mu`` only).
        :param per_sample: draw fresh, independent noise for every row of ``x`` (acting on a
            batch of rollouts as if each were stepped alone); the stored noise is untouched."""
        if not use_noise:
            return F.linear(x, self.weight_mu, self.bias_mu)
        if per_sample:
            return self._forward_per_sample(x)
        if not th.is_grad_enabled():
            return self._forward_cached(x)
        weight = th.addcmul(self.weight_mu, self.weight_sigma, self._weight_noise())
        return F.linear(x, weight, th.addcmul(self.bias_mu, self.bias_sigma, self.eps_out))

    def _forward_per_sample(self, x: th.Tensor) -> th.Tensor:
        # Factorised noise per row i: (sigma_w * outer(e_out_i, e_in_i)) x_i is
        # e_out_i * (sigma_w (e_in_i * x_i)), so B noise samples cost two matmuls, not B
        eps_in = _scale_noise(
            th.randn(x.shape[0], self.in_features, device=x.device, dtype=x.dtype)
        )
        eps_out = _scale_noise(
            th.randn(x.shape[0], self.out_features, device=x.device, dtype=x.dtype)
        )
        mean = F.linear(x, self.weight_mu, self.bias_mu)
        noise = eps_out * (F.linear(x * eps_in, self.weight_sigma) + self.bias_sigma)
        return mean + noise

    def _weight_noise(self) -> th.Tensor:
        """``eps_w = f(eps_out) f(eps_in)^T``, formed once per noise draw."""
        cache = self._cache
        if cache["weight_noise_version"] != cache["noise_version"] or cache["weight_noise"] is None:
            cache["weight_noise"] = th.outer(self._buffers["eps_out"], self._buffers["eps_in"])  # type: ignore[arg-type]
            cache["weight_noise_version"] = cache["noise_version"]
        return cache["weight_noise"]

    def _forward_cached(self, x: th.Tensor) -> th.Tensor:
        # Acting and target evaluation run without autograd: build the noisy weights once per
        # (noise, parameter) version and reuse them until either changes (optimizer steps,
        # polyak updates and load_state_dict all modify the parameters in place).
        params, cache = self._parameters, self._cache
        weight_mu, weight_sigma = params["weight_mu"], params["weight_sigma"]
        bias_mu, bias_sigma = params["bias_mu"], params["bias_sigma"]
        assert weight_mu is not None and weight_sigma is not None
        assert bias_mu is not None and bias_sigma is not None
        key = (
            cache["noise_version"],
            weight_mu._version,
            weight_sigma._version,
            bias_mu._version,
            bias_sigma._version,
        )
        if key != cache["key"]:
            eps_out = self._buffers["eps_out"]
            assert eps_out is not None
            cache["weight"] = th.addcmul(weight_mu, weight_sigma, self._weight_noise())
            cache["bias"] = th.addcmul(bias_mu, bias_sigma, eps_out)
            cache["key"] = key
        return F.linear(x, cache["weight"], cache["bias"])

    def _apply(self, fn: Any, recurse: bool = True) -> NoisyLinear:
        # .to(device) / .double() replace the tensors: drop everything derived from them
        self._cache.update(key=None, weight=None, bias=None, weight_noise=None)
        return super()._apply(fn, recurse)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, out_features={self.out_features}, sigma_0={self.sigma_0}"


class _MLP(nn.Module):
    """Stack of ``Linear`` (or ``NoisyLinear``) layers of the given output sizes, with an
    activation after every layer except, unless ``activate_last``, the last one."""

    def __init__(
        self,
        input_dim: int,
        layer_sizes: list[int],
        activation_fn: type[nn.Module],
        noisy: bool,
        sigma_0: float,
        activate_last: bool = False,
    ) -> None:
        super().__init__()
        self.noisy = noisy
        sizes = [input_dim, *layer_sizes]
        self.layers = nn.ModuleList(
            NoisyLinear(n_in, n_out, sigma_0) if noisy else nn.Linear(n_in, n_out)
            for n_in, n_out in zip(sizes[:-1], sizes[1:])
        )
        # One (stateless) activation module reused between layers keeps the module tree small:
        # SB3 flips train/eval mode twice per rollout, which walks every module.
        self.n_activations = len(layer_sizes) if activate_last else len(layer_sizes) - 1
        self.activation = activation_fn()

    def forward(self, x: th.Tensor, use_noise: bool = True, per_sample: bool = False) -> th.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x, use_noise, per_sample) if self.noisy else layer(x)
            if i < self.n_activations:
                x = self.activation(x)
        return x


def _flat_concat_keys(
    observation_space: spaces.Space, extractor: BaseFeaturesExtractor, normalize_images: bool
) -> list[str] | None:
    """The keys, in order, when ``extract_features`` is only "flatten every (non-image) Box
    entry as float and concatenate them" (SB3's ``CombinedExtractor`` over vectors); else None."""
    if type(extractor) is not CombinedExtractor or not isinstance(observation_space, spaces.Dict):
        return None
    keys = list(extractor.extractors.keys())
    for key in keys:
        sub, space = extractor.extractors[key], observation_space.spaces.get(key)
        if type(sub) is not nn.Flatten or (sub.start_dim, sub.end_dim) != (1, -1):
            return None
        if not isinstance(space, spaces.Box) or (normalize_images and is_image_space(space)):
            return None
    return keys


def _no_hooks(modules: list[nn.Module]) -> bool:
    """True when calling these modules directly skips nothing (as in ``Module._call_impl``)."""
    if (
        _nn_module._global_backward_pre_hooks
        or _nn_module._global_backward_hooks
        or _nn_module._global_forward_hooks
        or _nn_module._global_forward_pre_hooks
        or th._C._get_tracing_state()
    ):
        return False
    return not any(
        m._backward_hooks or m._backward_pre_hooks or m._forward_hooks or m._forward_pre_hooks
        for m in modules
    )


class RainbowNetwork(BasePolicy):
    """Q-network for Rainbow: features, hidden layers, then a Q head or dueling streams.

    With ``net_arch = [h1, ..., hk]`` the hidden layers features -> h1 -> ... -> hk are shared,
    then:

    * ``dueling=False``: a linear layer ``hk -> A * n_out``.
    * ``dueling=True``: a value stream ``hk -> n_out`` and an advantage stream
      ``hk -> A * n_out`` (computed as one fused layer), combined as ``V + A - mean_a A``
      (Wang et al., 2016, Eq. 9; per atom for C51 as in Rainbow, Eq. 4). Unlike Wang et al.'s
      convolutional network the streams have no private hidden layer: they split after ``hk``.

    ``n_out`` is ``n_atoms`` (C51 logits) when ``distributional`` else 1 (Q-values). With
    ``noisy`` every layer of the head (not the features extractor) is a :class:`NoisyLinear`.

    :param observation_space: observation space.
    :param action_space: Discrete action space.
    :param features_extractor: the features extractor (owned by this network).
    :param features_dim: output size of the features extractor.
    :param net_arch: hidden layer sizes of the head, ``[64, 64]`` by default.
    :param activation_fn: activation between hidden layers.
    :param normalize_images: divide image observations by 255.
    :param dueling: use value and advantage streams.
    :param distributional: output a categorical distribution over ``n_atoms`` atoms (C51).
    :param n_atoms: number of atoms of the support.
    :param v_min: smallest atom.
    :param v_max: largest atom.
    :param noisy: use factorised noisy linear layers in the head.
    :param noisy_std: ``sigma_0`` of the noisy layers.
    """

    action_space: spaces.Discrete
    support: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        dueling: bool = True,
        distributional: bool = True,
        n_atoms: int = 51,
        v_min: float = -10.0,
        v_max: float = 10.0,
        noisy: bool = True,
        noisy_std: float = 0.5,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [64, 64]
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.features_dim = features_dim
        self.dueling = dueling
        self.distributional = distributional
        self.n_atoms = n_atoms
        self.v_min = v_min
        self.v_max = v_max
        self.noisy = noisy
        self.noisy_std = noisy_std
        self.n_actions = int(action_space.n)
        self.n_out = n_atoms if distributional else 1
        self.register_buffer("support", th.linspace(v_min, v_max, n_atoms), persistent=False)

        # Dueling streams are the value row(s) and advantage rows of one output layer: a fused
        # Linear(hk, (1 + A) * n_out) is exactly two separate linear heads, in one matmul.
        n_heads = self.n_actions + 1 if dueling else self.n_actions
        self.head = _MLP(
            features_dim,
            [*net_arch, n_heads * self.n_out],
            activation_fn=activation_fn,
            noisy=noisy,
            sigma_0=noisy_std,
        )
        # Row a of this (A, A + 1) matrix maps [V, A_1..A_n] to V + A_a - mean_b A_b
        combination = th.cat(
            [th.ones(self.n_actions, 1), th.eye(self.n_actions) - 1.0 / self.n_actions], dim=1
        )
        self.register_buffer("dueling_combination", combination, persistent=False)
        # plain list (not a ModuleList): the layers are already registered above
        self._noisy_layers = [m for m in self.modules() if isinstance(m, NoisyLinear)]
        noise_size = sum(m.in_features + m.out_features for m in self._noisy_layers)
        self.register_buffer("noise", th.zeros(noise_size), persistent=False)
        # Vector Dict observations: features are the float entries flattened and concatenated,
        # done in one expression instead of preprocess_obs + CombinedExtractor + one Flatten
        # module per key (same ops, same order), unless a hook is registered on one of them
        self._flat_obs_keys = _flat_concat_keys(
            self.observation_space, self.features_extractor, self.normalize_images
        )
        self._extractor_modules = list(self.features_extractor.modules())
        self._noise_views: (
            tuple[th.Tensor, list[tuple[NoisyLinear, th.Tensor, th.Tensor]]] | None
        ) = None
        self.reset_noise()

    def forward(
        self, obs: PyTorchObs, use_noise: bool = True, per_sample_noise: bool = False
    ) -> th.Tensor:
        """Raw head output: C51 logits ``(batch, A, n_atoms)`` or Q-values ``(batch, A)``.

        :param obs: observation batch (already preprocessed by ``obs_to_tensor``).
        :param use_noise: False evaluates noisy layers at their mean weights.
        :param per_sample_noise: every row gets its own fresh noise draw (batched acting:
            rollouts stepped in lockstep explore independently, as if stepped one at a time);
            otherwise the whole batch uses the noise of the last :meth:`reset_noise`.
        """
        keys = self._flat_obs_keys
        if keys is not None and isinstance(obs, dict) and _no_hooks(self._extractor_modules):
            features = th.cat([obs[k].float().flatten(1) for k in keys], dim=1)
        else:
            features = self.extract_features(obs, self.features_extractor)
        out = self.head(features, use_noise, per_sample_noise)
        if self.dueling:
            # [V, A_1..A_n] -> V + A_a - mean(A) is linear: one batched matmul (see __init__);
            # bmm with the matrix expanded over the batch is what th.matmul runs for these
            # shapes, minus its reshapes (and their autograd nodes)
            streams = out.view(-1, self.n_actions + 1, self.n_out)
            combination = self.dueling_combination
            out = th.bmm(combination.expand(streams.shape[0], *combination.shape), streams)
        else:
            out = out.view(-1, self.n_actions, self.n_out)
        return out if self.distributional else out.squeeze(-1)

    def q_values(
        self, obs: PyTorchObs, use_noise: bool = True, per_sample_noise: bool = False
    ) -> th.Tensor:
        """Expected Q-values ``(batch, A)`` (the mean of the C51 distribution if distributional)."""
        return self.to_q_values(self(obs, use_noise, per_sample_noise))

    def to_q_values(self, out: th.Tensor) -> th.Tensor:
        """Expected Q-values from a :meth:`forward` output."""
        if not self.distributional:
            return out
        return F.softmax(out, dim=-1) @ self.support

    def reset_noise(self) -> None:
        """Resample the noise of every :class:`NoisyLinear` in the head (no-op if not noisy).

        One ``randn`` call draws the noise of all layers at once, scaled in place; the layers
        hold views of that buffer, so after the first call they are only told that it changed."""
        if not self._noisy_layers:
            return
        noise = self._buffers["noise"]
        assert noise is not None
        noise.normal_()
        sign = noise.sign()
        noise.abs_().sqrt_().mul_(sign)  # f(x) = sign(x) sqrt(|x|), as _scale_noise
        views = self._noise_views
        if views is not None and views[0] is noise:
            for layer, eps_in, eps_out in views[1]:
                buffers = layer._buffers
                if buffers["eps_in"] is not eps_in or buffers["eps_out"] is not eps_out:
                    break  # (a layer told twice that its noise changed is harmless)
                layer._cache["noise_version"] += 1
            else:
                return
        start, held = 0, []
        for layer in self._noisy_layers:
            mid, end = start + layer.in_features, start + layer.in_features + layer.out_features
            eps_in, eps_out = noise[start:mid], noise[mid:end]
            layer.set_noise(eps_in, eps_out)
            held.append((layer, eps_in, eps_out))
            start = end
        # (buffer, [(layer, its views)]): a .to(), a layer's own reset_noise or set_noise
        # replaces one of these tensors, and the views are then handed out again
        self._noise_views = (noise, held)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        # deterministic=True acts greedily w.r.t. the mean (noise-free) network
        return self.q_values(observation, use_noise=not deterministic).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                features_dim=self.features_dim,
                activation_fn=self.activation_fn,
                features_extractor=self.features_extractor,
                dueling=self.dueling,
                distributional=self.distributional,
                n_atoms=self.n_atoms,
                v_min=self.v_min,
                v_max=self.v_max,
                noisy=self.noisy,
                noisy_std=self.noisy_std,
            )
        )
        return data


class RainbowPolicy(BasePolicy):
    """Online and target :class:`RainbowNetwork` plus the optimizer.

    :param observation_space: observation space.
    :param action_space: Discrete action space.
    :param lr_schedule: learning-rate schedule (``lr_schedule(1)`` is the initial rate).
    :param net_arch: hidden layer sizes of the head (``[64, 64]``; ``[]`` with ``NatureCNN``).
    :param activation_fn: activation function.
    :param features_extractor_class: features extractor class.
    :param features_extractor_kwargs: keyword arguments for the features extractor.
    :param normalize_images: divide image observations by 255.
    :param optimizer_class: optimizer class (Adam).
    :param optimizer_kwargs: optimizer keyword arguments other than the learning rate.
    :param dueling: dueling value/advantage streams.
    :param distributional: C51 categorical output.
    :param n_atoms: number of atoms.
    :param v_min: smallest atom.
    :param v_max: largest atom.
    :param noisy: noisy linear layers in the head.
    :param noisy_std: ``sigma_0`` of the noisy layers.
    :raises ValueError: on ``n_atoms < 2`` or ``v_min >= v_max`` (when distributional), or a
        negative ``noisy_std``.
    """

    q_net: RainbowNetwork
    q_net_target: RainbowNetwork

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        dueling: bool = True,
        distributional: bool = True,
        n_atoms: int = 51,
        v_min: float = -10.0,
        v_max: float = 10.0,
        noisy: bool = True,
        noisy_std: float = 0.5,
    ) -> None:
        if distributional and (not isinstance(n_atoms, int) or n_atoms < 2):
            raise ValueError(f"n_atoms must be an integer >= 2, got {n_atoms!r}")
        if distributional and not v_min < v_max:
            raise ValueError(f"v_min must be < v_max, got v_min={v_min!r}, v_max={v_max!r}")
        if not noisy_std >= 0.0:
            raise ValueError(f"noisy_std must be >= 0, got {noisy_std!r}")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [] if features_extractor_class == NatureCNN else [64, 64]
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.net_args = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "net_arch": self.net_arch,
            "activation_fn": self.activation_fn,
            "normalize_images": normalize_images,
            "dueling": dueling,
            "distributional": distributional,
            "n_atoms": n_atoms,
            "v_min": float(v_min),
            "v_max": float(v_max),
            "noisy": noisy,
            "noisy_std": float(noisy_std),
        }
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.q_net = self.make_q_net()
        self.q_net_target = self.make_q_net()
        self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.q_net_target.set_training_mode(False)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.q_net.parameters(),
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    def make_q_net(self) -> RainbowNetwork:
        # A separate features extractor for each network
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return RainbowNetwork(**net_args).to(self.device)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.q_net._predict(obs, deterministic=deterministic)

    def reset_noise(self) -> None:
        """Resample the noise of the online and the target network."""
        self.q_net.reset_noise()
        self.q_net_target.reset_noise()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_args["net_arch"],
                activation_fn=self.net_args["activation_fn"],
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                dueling=self.net_args["dueling"],
                distributional=self.net_args["distributional"],
                n_atoms=self.net_args["n_atoms"],
                v_min=self.net_args["v_min"],
                v_max=self.net_args["v_max"],
                noisy=self.net_args["noisy"],
                noisy_std=self.net_args["noisy_std"],
            )
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        """Training/eval mode (batch norm, dropout). Noise is independent of the mode:
        acting with ``deterministic=False`` is noisy, ``deterministic=True`` uses mean weights."""
        self.q_net.set_training_mode(mode)
        self.training = mode


MlpPolicy = RainbowPolicy


class CnnPolicy(RainbowPolicy):
    """:class:`RainbowPolicy` with a ``NatureCNN`` features extractor (image observations)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        **rainbow_kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            **rainbow_kwargs,
        )


class MultiInputPolicy(RainbowPolicy):
    """:class:`RainbowPolicy` with a ``CombinedExtractor`` (Dict observations, e.g. image + goal,
    for a goal-conditioned option policy pi(s, g))."""

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        **rainbow_kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            **rainbow_kwargs,
        )
