"""Initiation classifiers I_o(s; psi): binary and weighted (paper Sec. 3.2, Equation 1).

One classifier per option, trained on the states of executed rollouts: every state of a
successful rollout is a positive example, every state of a failed one a negative.

- **Binary**: plain cross-entropy (all example weights 1).
- **Weighted** (Equation 1): the cross-entropy term of example s is weighted by the IVF's
  opinion of its label, ``w(s) = clip(V(s, g), 0, 1)`` for a positive and ``1 - clip(V(s, g))``
  for a negative, so outcomes the IVF considers flukes count less. ``reweight="negatives"``
  (our default) re-weights negatives only and gives positives weight 1; ``"both"`` applies
  both weights, which is what the reference implementation
  (abagaria/affordances ``conv_binary_classifier.py``, ``determine_instance_weights``) does.
- In both cases the minority class is boosted by ``n_majority / n_minority`` (appendix B.3).

The classifier is refit, warm-started from its current weights (or from fresh ones with
``fit(from_scratch=True)``, as robust skill chaining does), on a bounded window of the most
recent examples: ``epochs`` passes (default 3) of minibatches of ``batch_size`` (default 128),
as in appendix B.3. ``positive_examples()``, ``positives_inside(threshold)`` and
``sample_positives(n, rng)`` expose the positives (skill chaining draws subgoals from those
inside the pessimistic region).

Functions:
    equation1_weights: the per-example weights of Equation 1.
    class_balance: the per-example minority-class boost.
    weighted_bce: ``mean(w * BCE(logit, label))``.

Classes:
    InitiationClassifier: one option's classifier with its example buffers.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces

from sb3_initsets.common.serialization import load, save
from sb3_initsets.learners.networks import SINGLE, GoalValueNet, as_obs_dict, obs_keys

__all__ = [
    "InitiationClassifier",
    "equation1_weights",
    "class_balance",
    "weighted_bce",
    "REWEIGHT",
]

#: "none": binary classifier; "negatives": Eq. 1 on negatives only; "both": Eq. 1 on both.
REWEIGHT = ("none", "negatives", "both")

#: ``(obs, goals) -> V(s, g)`` in [0, 1], shape ``[N]`` (e.g. ``IVF.value``).
ValueFn = Callable[[Any, np.ndarray], np.ndarray]


def equation1_weights(
    values: np.ndarray, labels: np.ndarray, reweight: str = "negatives"
) -> np.ndarray:
    """Equation 1 weights: positives ``clip(V, 0, 1)`` (only if ``reweight="both"``, else 1),
    negatives ``1 - clip(V, 0, 1)``; ``reweight="none"`` gives all ones.

    Examples:
        >>> equation1_weights(np.array([0.9, 0.2, 1.3]), np.array([1, 0, 0]), "both").round(2)
        array([0.9, 0.8, 0. ])
        >>> equation1_weights(np.array([0.9, 0.2]), np.array([1, 0])).round(2)
        array([1. , 0.8])
    """
    if reweight not in REWEIGHT:
        raise ValueError(f"reweight must be one of {list(REWEIGHT)}, got {reweight!r}")
    labels = np.asarray(labels).astype(bool)
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    w = np.ones_like(v)
    if reweight == "none":
        return w
    w[~labels] = 1.0 - v[~labels]
    if reweight == "both":
        w[labels] = v[labels]
    return w


def class_balance(labels: np.ndarray) -> np.ndarray:
    """Per-example factor: the minority class gets ``n_majority / n_minority``, the rest 1.

    Examples:
        >>> class_balance(np.array([1, 0, 0, 0])).tolist()
        [3.0, 1.0, 1.0, 1.0]
    """
    labels = np.asarray(labels).astype(bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    out = np.ones(labels.shape, dtype=np.float64)
    if n_pos and n_neg and n_pos != n_neg:
        if n_pos < n_neg:
            out[labels] = n_neg / n_pos
        else:
            out[~labels] = n_pos / n_neg
    return out


def weighted_bce(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``mean_i w_i * BCE(sigmoid(logit_i), label_i)`` (the weighted loss of Equation 1)."""
    per = F.binary_cross_entropy_with_logits(logits, labels.float(), reduction="none")
    return (weights * per).mean()


class _Examples:
    """A ring buffer of (state, goal) examples of one class."""

    def __init__(self, space_by_key: dict[str, spaces.Box], goal_dim: int, capacity: int) -> None:
        self.obs = {k: np.zeros((capacity, *s.shape), s.dtype) for k, s in space_by_key.items()}
        self.goal = np.zeros((capacity, goal_dim), np.float32)
        self.capacity, self.pos, self.size = capacity, 0, 0

    def add(self, obs: dict[str, np.ndarray], goal: np.ndarray) -> None:
        n = goal.shape[0]
        if n > self.capacity:
            obs, goal, n = (
                {k: v[-self.capacity :] for k, v in obs.items()},
                goal[-self.capacity :],
                self.capacity,
            )
        idx = (self.pos + np.arange(n)) % self.capacity
        for k, v in obs.items():
            self.obs[k][idx] = v
        self.goal[idx] = goal
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def get(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        n = self.size
        return {k: v[:n] for k, v in self.obs.items()}, self.goal[:n]

    def state(self) -> dict[str, Any]:
        obs, goal = self.get()
        return {"obs": {k: v.copy() for k, v in obs.items()}, "goal": goal.copy(), "pos": self.pos}

    def load(self, st: dict[str, Any]) -> None:
        n = len(st["goal"])
        for k, v in st["obs"].items():
            self.obs[k][:n] = v
        self.goal[:n] = st["goal"]
        self.size, self.pos = n, int(st["pos"])


class InitiationClassifier:
    """One option's initiation classifier, with bounded positive/negative example buffers.

    Args:
        observation_space: the state space (Box, image Box or Dict of Boxes).
        goal_space: the 1-D Box of goals stored with each example (for Eq. 1's V(s, g)); the
            classifier itself sees the state only.
        reweight: ``"none"`` (binary), ``"negatives"`` (default weighted variant) or ``"both"``.
        balance: boost the minority class by ``n_majority / n_minority``.
        epochs, batch_size: per refit (appendix B.3: 3 and 128).
        max_examples: capacity of each class's buffer (the most recent examples are kept).
        learning_rate: Adam step size (the reference code uses 1e-3).
        net_arch: hidden sizes after the encoder.
        device, seed: torch device and the seed of initialisation and minibatch order.

    Examples:
        >>> import numpy as np
        >>> from gymnasium import spaces
        >>> clf = InitiationClassifier(spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), seed=0)
        >>> x = np.linspace(-1, 1, 200, dtype=np.float32)[:, None]
        >>> clf.add(x, np.zeros((200, 1)), x[:, 0] > 0)
        >>> for _ in range(20): _ = clf.fit()
        >>> clf.predict(np.array([[-0.8], [0.8]], np.float32)).tolist()
        [False, True]
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        goal_space: spaces.Box,
        *,
        reweight: str = "none",
        balance: bool = True,
        epochs: int = 3,
        batch_size: int = 128,
        max_examples: int = 10_000,
        learning_rate: float = 1e-3,
        net_arch: Sequence[int] = (128,),
        device: str | torch.device = "cpu",
        seed: int | None = None,
    ) -> None:
        if reweight not in REWEIGHT:
            raise ValueError(f"reweight must be one of {list(REWEIGHT)}, got {reweight!r}")
        if not isinstance(goal_space, spaces.Box) or len(goal_space.shape) != 1:
            raise TypeError(
                f"InitiationClassifier goal_space must be a 1-D gymnasium Box, got {goal_space}"
            )
        for name, v in (
            ("epochs", epochs),
            ("batch_size", batch_size),
            ("max_examples", max_examples),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        self._kwargs = dict(
            reweight=reweight,
            balance=balance,
            epochs=int(epochs),
            batch_size=int(batch_size),
            max_examples=int(max_examples),
            learning_rate=learning_rate,
            net_arch=tuple(net_arch),
            seed=seed,
        )
        self.observation_space, self.goal_space = observation_space, goal_space
        self.space_by_key = obs_keys(observation_space)
        self.keys = list(self.space_by_key)
        self.goal_dim = int(goal_space.shape[0])
        self.reweight, self.balance = reweight, bool(balance)
        self.epochs, self.batch_size = int(epochs), int(batch_size)
        self.device = torch.device(device)
        self.rng = np.random.default_rng(seed)
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
            self.net = GoalValueNet(observation_space, goal_dim=0, n_out=1, net_arch=net_arch)
        self.net.to(self.device)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=learning_rate)
        self.positives = _Examples(self.space_by_key, self.goal_dim, int(max_examples))
        self.negatives = _Examples(self.space_by_key, self.goal_dim, int(max_examples))
        self.trained = False
        self.n_fits = 0

    @property
    def n_positive(self) -> int:
        return self.positives.size

    @property
    def n_negative(self) -> int:
        return self.negatives.size

    # -- examples ------------------------------------------------------------------------
    def _obs(self, obs: Any, n: int | None = None) -> dict[str, np.ndarray]:
        d = as_obs_dict(obs, self.keys)
        out = {}
        for k in self.keys:
            a = np.asarray(d[k])
            shape = self.space_by_key[k].shape
            if a.shape[1:] != shape or (n is not None and a.shape[0] != n):
                label = "obs" if k == SINGLE else f"obs[{k!r}]"
                raise ValueError(
                    f"{label} has shape {a.shape}, expected (N, {', '.join(map(str, shape))})"
                )
            out[k] = a
            n = a.shape[0]
        return out

    def add(self, obs: Any, goals: np.ndarray, labels: np.ndarray | bool) -> None:
        """Add examples: states ``[N, ...]``, their goals ``[N, G]`` (or one ``[G]``), labels."""
        o = self._obs(obs)
        n = next(iter(o.values())).shape[0]
        g = np.asarray(goals, np.float32)
        if g.shape == (self.goal_dim,):
            g = np.broadcast_to(g, (n, self.goal_dim))
        if g.shape != (n, self.goal_dim):
            raise ValueError(
                f"goals has shape {g.shape}, expected ({n}, {self.goal_dim}) or ({self.goal_dim},)"
            )
        y = np.broadcast_to(np.asarray(labels, dtype=bool), (n,))
        if y.any():
            self.positives.add({k: v[y] for k, v in o.items()}, g[y])
        if (~y).any():
            self.negatives.add({k: v[~y] for k, v in o.items()}, g[~y])

    def add_rollout(self, observations: Any, goal: np.ndarray, success: bool) -> None:
        """Label every state of one rollout with its outcome (Algorithm 2, lines 7-11)."""
        o = self._obs(observations)
        n = next(iter(o.values())).shape[0]
        self.add(o, np.asarray(goal, np.float32), np.full(n, bool(success)))

    def positive_examples(self) -> tuple[Any, np.ndarray]:
        """The stored positives ``(states, goals)`` (copies; states as an array, or a dict)."""
        obs, goals = self.positives.get()
        obs = {k: v.copy() for k, v in obs.items()}
        return (obs[SINGLE] if self.keys == [SINGLE] else obs), goals.copy()

    def negative_examples(self) -> tuple[Any, np.ndarray]:
        """The stored negatives ``(states, goals)`` (copies)."""
        obs, goals = self.negatives.get()
        obs = {k: v.copy() for k, v in obs.items()}
        return (obs[SINGLE] if self.keys == [SINGLE] else obs), goals.copy()

    def positives_inside(self, threshold: float = 0.75) -> tuple[Any, np.ndarray]:
        """The positives the classifier itself places inside ``P(s in I_o) > threshold`` (the
        pessimistic region by default: skill chaining draws its subgoals from them)."""
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {threshold}")
        obs, goals = self.positives.get()
        if len(goals) == 0:
            return self.positive_examples()
        arg = obs[SINGLE] if self.keys == [SINGLE] else obs
        keep = self.predict_proba(arg) > threshold
        kept = {k: v[keep].copy() for k, v in obs.items()}
        return (kept[SINGLE] if self.keys == [SINGLE] else kept), goals[keep].copy()

    def sample_positives(
        self, n: int, rng: np.random.Generator, *, threshold: float = 0.75
    ) -> tuple[Any, np.ndarray]:
        """``n`` positives drawn uniformly (with replacement) from :meth:`positives_inside`.

        Raises:
            ValueError: no positive example lies inside the region.
        """
        obs, goals = self.positives_inside(threshold)
        if len(goals) == 0:
            raise ValueError(
                f"no positive example has P(s in I_o) > {threshold}: record successful "
                "rollouts (and fit) before sampling"
            )
        idx = rng.integers(len(goals), size=int(n))
        if isinstance(obs, dict):
            return {k: v[idx] for k, v in obs.items()}, goals[idx]
        return obs[idx], goals[idx]

    def reset_parameters(self) -> None:
        """Forget the fit: fresh network weights and optimizer (drawn from this classifier's
        RNG, so a seeded classifier refits reproducibly); the examples are kept."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.rng.integers(2**31 - 1)))
            self.net = GoalValueNet(
                self.observation_space, goal_dim=0, n_out=1, net_arch=self._kwargs["net_arch"]
            )
        self.net.to(self.device)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self._kwargs["learning_rate"])
        self.trained = False

    # -- training ------------------------------------------------------------------------
    def can_fit(self) -> bool:
        """Both classes have examples (the reference implementation's condition)."""
        return self.n_positive > 0 and self.n_negative > 0

    def example_weights(self, value_fn: ValueFn | None) -> tuple[dict, np.ndarray, np.ndarray]:
        """All stored examples ``(obs, labels, weights)``, weights = Eq. 1 x class balance."""
        po, pg = self.positives.get()
        no, ng = self.negatives.get()
        obs = {k: np.concatenate([po[k], no[k]]) for k in self.keys}
        goals = np.concatenate([pg, ng])
        labels = np.concatenate([np.ones(len(pg), bool), np.zeros(len(ng), bool)])
        if self.reweight != "none":
            if value_fn is None:
                raise ValueError(
                    f"a weighted classifier (reweight={self.reweight!r}) needs value_fn, e.g. "
                    "fit(value_fn=ivf.value) (paper Eq. 1 weights examples by V(s, g))"
                )
            arg = obs[SINGLE] if self.keys == [SINGLE] else obs
            w = equation1_weights(np.asarray(value_fn(arg, goals)), labels, self.reweight)
        else:
            w = np.ones(len(labels))
        if self.balance:
            w = w * class_balance(labels)
        return obs, labels, w.astype(np.float32)

    def fit(
        self, value_fn: ValueFn | None = None, *, from_scratch: bool = False
    ) -> dict[str, float]:
        """Refit on the stored examples (``epochs`` passes of ``batch_size`` minibatches).

        ``from_scratch=True`` first resets the network (:meth:`reset_parameters`), as robust
        skill chaining does after every episode; by default the fit warm-starts.

        Returns ``{}`` until both classes have examples, else ``loss`` (mean over minibatches),
        ``accuracy`` (on the training examples, after fitting), ``n_positive``, ``n_negative``.
        """
        if not self.can_fit():
            return {}
        obs, labels, w = self.example_weights(value_fn)
        if from_scratch:
            self.reset_parameters()
        n = len(labels)
        obs_t = {k: torch.as_tensor(v, device=self.device) for k, v in obs.items()}
        y_t = torch.as_tensor(labels, device=self.device, dtype=torch.float32)
        w_t = torch.as_tensor(w, device=self.device)
        losses = []
        for _ in range(self.epochs):
            perm = torch.as_tensor(self.rng.permutation(n), device=self.device)
            for s in range(0, n, self.batch_size):
                b = perm[s : s + self.batch_size]
                logits = self.net({k: v[b] for k, v in obs_t.items()}).squeeze(1)
                loss = weighted_bce(logits, y_t[b], w_t[b])
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                losses.append(loss.item())
        self.trained = True
        self.n_fits += 1
        with torch.no_grad():
            acc = ((self.net(obs_t).squeeze(1) > 0) == y_t.bool()).float().mean().item()
        return {
            "loss": float(np.mean(losses)),
            "accuracy": acc,
            "n_positive": float(self.n_positive),
            "n_negative": float(self.n_negative),
        }

    # -- prediction ----------------------------------------------------------------------
    @torch.no_grad()
    def predict_proba(self, obs: Any) -> np.ndarray:
        """P(s in I_o), shape ``[N]``. Before the first fit: the fraction of positive examples
        seen so far (1.0 with no examples), so a one-class history predicts that class."""
        o = self._obs(obs)
        n = next(iter(o.values())).shape[0]
        if not self.trained:
            total = self.n_positive + self.n_negative
            return np.full(n, 1.0 if total == 0 else self.n_positive / total, np.float32)
        t = {k: torch.as_tensor(v, device=self.device) for k, v in o.items()}
        return torch.sigmoid(self.net(t).squeeze(1)).cpu().numpy()

    def predict(self, obs: Any, threshold: float = 0.5) -> np.ndarray:
        """``predict_proba(obs) > threshold`` (bool ``[N]``)."""
        return self.predict_proba(obs) > threshold

    # -- persistence ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "format": "sb3_initsets.InitiationClassifier/1",
            "spaces": (self.observation_space, self.goal_space),
            "kwargs": self._kwargs,
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "trained": self.trained,
            "n_fits": self.n_fits,
            "rng": self.rng.bit_generator.state,
            "positives": self.positives.state(),
            "negatives": self.negatives.state(),
        }

    @classmethod
    def from_state_dict(
        cls, state: dict[str, Any], *, device: str | torch.device = "cpu"
    ) -> InitiationClassifier:
        if (
            not isinstance(state, dict)
            or state.get("format") != "sb3_initsets.InitiationClassifier/1"
        ):
            raise ValueError("not an InitiationClassifier state")
        clf = cls(*state["spaces"], **state["kwargs"], device=device)
        clf.net.load_state_dict(state["net"])
        clf.optimizer.load_state_dict(state["optimizer"])
        clf.trained, clf.n_fits = bool(state["trained"]), int(state["n_fits"])
        clf.rng.bit_generator.state = state["rng"]
        clf.positives.load(state["positives"])
        clf.negatives.load(state["negatives"])
        return clf

    def save(self, path: str | os.PathLike) -> None:
        """Save the classifier and its example buffers to ``path`` (an initsets file: no pickle)."""
        save(path, self.state_dict(), kind="sb3_initsets.InitiationClassifier")

    @classmethod
    def load(
        cls, path: str | os.PathLike, *, device: str | torch.device = "cpu"
    ) -> InitiationClassifier:
        """Rebuild a classifier saved with :meth:`save` (never unpickles)."""
        return cls.from_state_dict(
            load(path, kind="sb3_initsets.InitiationClassifier"), device=device
        )
