"""The accuracy and size experiment of the paper (Appendix B.1, Algorithm 1).

Every episode, every option is executed from every start state in S0. The outcome Y (did the
option's goal-conditioned policy reach beta_o?) is the ground truth; the learner's decision X =
I_o(s0) is recorded before the rollout; accuracy is the agreement 1(X = Y) and the true
initiation-set size is the fraction of S0 from which Y = 1. Only rollouts with X = 1 train the
policy, the IVF and the option's classifier, as in Algorithm 1.

All |S0| x |O| rollouts of an episode run in lockstep (:class:`BatchRollouts`), one policy
forward per step for all of them.
"""

from __future__ import annotations

import csv
import json
import os
import pickle
import random
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch as th

import gym_options  # noqa: F401  (registers the envs)
from gym_options.domain import find_domain
from gym_options.errors import suggest
from sb3_initsets.experiments.policy import GoalPolicy
from sb3_initsets.experiments.rollouts import BatchRollouts, Trajectory
from sb3_initsets.experiments.tblog import decision_scalars, open_tensorboard

__all__ = [
    "AccuracyConfig",
    "AccuracyResult",
    "InitiationLearnerLike",
    "RandomGuess",
    "run_accuracy",
    "METHODS",
]

METHODS = (
    "binary",
    "weighted",
    "gvf",
    "optimistic-binary",
    "optimistic-weighted",
    "optimistic-gvf",
    "random",
    "always",
)


@dataclass
class AccuracyConfig:
    """Settings of one accuracy run (saved as ``config.json`` beside the results)."""

    env_id: str = "InitSet-FourRooms-Symbolic-v0"
    """Any registered options env with start states."""
    method: str = "weighted"
    """One of METHODS: binary, weighted, gvf, their ``optimistic-`` variants, ``random`` (a coin
    flip) or ``always`` (every option everywhere: no initiation learning)."""
    episodes: int = 30
    """Algorithm 1's n_episodes (each runs |S0| x |O| rollouts)."""
    seed: int = 0
    agent: str = "dqn"
    """The goal-conditioned option policy: SB3 ``dqn`` or ``rainbow`` (RainbowDQN)."""
    n_envs: int = 256
    """Rollouts stepped in lockstep (pairs beyond it run in successive chunks); 0 = all at once."""
    torch_threads: int = 1
    """torch intra-op threads; 1 is fastest for these small nets on a shared 2-core machine."""
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay_episodes: int = 10
    """Linear epsilon-greedy schedule of the option policy over episodes."""
    policy_updates: int = 1000
    """Policy minibatch updates after each episode (Algorithm 1's Rainbow update)."""
    ivf_updates: int = 400
    """IVF TD(0) minibatch updates after each episode (Algorithm 1's IVF update)."""
    her_k: int = 4
    """HER 'future' relabels per transition added to the policy's replay."""
    policy_kwargs: dict[str, Any] = field(
        default_factory=lambda: {
            "learning_rate": 5e-4,
            "batch_size": 128,
            "tau": 0.01,
            "target_update_interval": 1,
        }
    )
    """Keyword arguments for :class:`GoalPolicy`. Table 3's lr 1e-4 assumes an update per env
    step; with ``policy_updates`` per sweep, 5e-4, batch 128 and a soft target (tau 0.01) learn
    faster and steadier on FourRooms (measured, see docs/results.md)."""
    gestation: int | None = None
    """Rollouts of an option before its learned initiation set is used (None: learner default)."""
    checkpoint_every: int = 1
    """Write a resumable checkpoint every this many episodes (0: never). Checkpoints hold the
    replays, which are large for image observations."""
    learner_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for the initiation learner."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for ``gym.make``."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(
                f"Unknown method {self.method!r}; choose from {list(METHODS)}.{suggest(self.method, METHODS)}"
            )
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.env_id not in gym.registry:
            raise ValueError(
                f"Unknown env id {self.env_id!r}.{suggest(self.env_id, list(gym.registry))}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AccuracyConfig:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


class InitiationLearnerLike(Protocol):
    """What the experiment needs from an initiation learner (sb3_initsets.learners provides it)."""

    def decide(
        self, obs: np.ndarray, goals: np.ndarray, options: np.ndarray, keys: list | None = None
    ) -> np.ndarray: ...

    def record_rollout(
        self,
        option: int,
        observations: np.ndarray,
        goal: np.ndarray,
        actions: np.ndarray,
        success: bool,
        keys: list | None = None,
        *,
        terminated: bool | None = None,
    ) -> None: ...

    def update(
        self, policy: Callable | None = None, *, n_updates: int | None = None
    ) -> dict[str, float]: ...


class RandomGuess:
    """The random-guess baseline: X ~ Bernoulli(0.5), learns nothing."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def decide(self, obs, goals, options, keys=None) -> np.ndarray:
        return self.rng.random(len(options)) < 0.5

    def record_rollout(
        self, option, observations, goal, actions, success, keys=None, *, terminated=None
    ) -> None:
        return None

    def update(self, policy=None, *, n_updates=None) -> dict[str, float]:
        return {}


class AlwaysInitiate(RandomGuess):
    """Every option is available everywhere (no initiation learning): all rollouts train the policy."""

    def decide(self, obs, goals, options, keys=None) -> np.ndarray:
        return np.ones(len(options), dtype=bool)


def make_learner(cfg: AccuracyConfig, view: gym.Env) -> InitiationLearnerLike:
    """Build the initiation learner named by ``cfg.method``."""
    if cfg.method == "random":
        return RandomGuess(cfg.seed)
    if cfg.method == "always":
        return AlwaysInitiate(cfg.seed)
    from sb3_initsets.learners import InitiationLearner

    domain = find_domain(view)
    base = cfg.method.removeprefix("optimistic-")
    kwargs = dict(cfg.learner_kwargs)
    if cfg.gestation is not None:
        kwargs["gestation"] = cfg.gestation
    return InitiationLearner(
        base,
        optimistic=cfg.method.startswith("optimistic-"),
        n_options=len(domain.options),
        observation_space=view.observation_space["observation"],
        goal_space=domain.goal_space,
        action_space=view.action_space,
        seed=cfg.seed,
        **kwargs,
    )


@dataclass
class AccuracyResult:
    """Per-episode decisions X and outcomes Y, both ``[episode, s0, option]`` bool arrays."""

    config: AccuracyConfig
    option_names: list[str]
    X: np.ndarray
    Y: np.ndarray
    out_dir: Path | None = None

    @property
    def accuracy(self) -> np.ndarray:
        """``[episode, option]`` agreement of X and Y over S0."""
        return (self.X == self.Y).mean(axis=1)

    @property
    def true_size(self) -> np.ndarray:
        """``[episode, option]`` fraction of S0 from which the option succeeded."""
        return self.Y.mean(axis=1)

    @property
    def predicted_size(self) -> np.ndarray:
        return self.X.mean(axis=1)

    def rows(self) -> list[dict[str, Any]]:
        rows = []
        for ep in range(len(self.X)):
            for o, name in enumerate([*self.option_names, "all"]):
                sl = slice(None) if name == "all" else o
                X, Y = self.X[ep][:, sl], self.Y[ep][:, sl]
                rows.append(
                    {
                        "episode": ep,
                        "option": name,
                        "accuracy": float((X == Y).mean()),
                        "true_size": float(Y.mean()),
                        "predicted_size": float(X.mean()),
                    }
                )
        return rows

    def table(self) -> str:
        """The last episode's accuracy and true size per option."""
        last = [r for r in self.rows() if r["episode"] == len(self.X) - 1]
        lines = [f"{'option':14s} {'accuracy':>9s} {'true size':>10s} {'predicted':>10s}"]
        lines += [
            f"{r['option']:14s} {r['accuracy']:9.3f} {r['true_size']:10.3f} {r['predicted_size']:10.3f}"
            for r in last
        ]
        return "\n".join(lines)


def _pairs(n0: int, n_opt: int) -> list[tuple[int, int]]:
    return [(s0, o) for s0 in range(n0) for o in range(n_opt)]


def _epsilon(cfg: AccuracyConfig, ep: int) -> float:
    if cfg.epsilon_decay_episodes <= 0:
        return cfg.epsilon_end
    frac = min(1.0, ep / cfg.epsilon_decay_episodes)
    return cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002  (SB3's replay sampling draws from the global RNG)
    th.manual_seed(seed)


def run_accuracy(
    cfg: AccuracyConfig,
    out_dir: str | os.PathLike | None = None,
    *,
    resume: bool = True,
    progress: bool = True,
    learner: InitiationLearnerLike | None = None,
    policy_act: Callable[[dict[str, np.ndarray], int], np.ndarray] | None = None,
    tensorboard: str | os.PathLike | None = None,
) -> AccuracyResult:
    """Run Algorithm 1 and write its results to ``out_dir`` (when given).

    Args:
        cfg: the settings.
        out_dir: where ``metrics.csv``, ``metrics.json``, ``config.json``, ``decisions.npz``,
            the plots and a checkpoint go. With ``resume`` an interrupted run continues from its
            last finished episode.
        learner: inject an initiation learner (default: built from ``cfg.method``).
        policy_act: inject a policy ``(obs_batch, episode) -> actions`` instead of training one
            (tests use a known controller; nothing is then trained).
        tensorboard: a directory for TensorBoard scalars per episode (see
            :func:`sb3_initsets.experiments.tblog.decision_scalars`); not part of the settings.
    """
    make_domain = lambda: find_domain(gym.make(cfg.env_id, **cfg.env_kwargs))  # noqa: E731
    probe = gym_options.OptionExecution(make_domain())
    domain = probe.domain
    if not domain.start_states:
        raise ValueError(
            f"{cfg.env_id} has no start states S0: the accuracy experiment resets to each of them"
        )
    n0, n_opt = len(domain.start_states), len(domain.options)
    pairs = _pairs(n0, n_opt)
    n_envs = cfg.n_envs or len(pairs)
    out = Path(out_dir) if out_dir is not None else None

    _seed_everything(cfg.seed)
    th.set_num_threads(cfg.torch_threads)
    rollouts = BatchRollouts(make_domain, min(n_envs, len(pairs)))
    learner = learner if learner is not None else make_learner(cfg, probe)
    policy: GoalPolicy | None = None
    if policy_act is None:
        policy = GoalPolicy(
            probe.observation_space,
            probe.action_space,
            domain.goal_reached,
            agent=cfg.agent,
            seed=cfg.seed,
            her_k=cfg.her_k,
            **cfg.policy_kwargs,
        )
    X = np.zeros((cfg.episodes, n0, n_opt), dtype=bool)
    Y = np.zeros((cfg.episodes, n0, n_opt), dtype=bool)
    start_ep = 0
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        start_ep = _maybe_resume(out, cfg, X, Y, learner, policy) if resume else 0
        (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))

    start_obs = rollouts.start_observations(pairs)
    start_keys = rollouts.start_keys(pairs)
    options_arr = np.array([o for _, o in pairs])
    greedy = None
    if policy is not None:

        def greedy(obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
            return policy.greedy({"observation": obs, "desired_goal": goals})

    tb = open_tensorboard(tensorboard)
    bar = _progress(range(start_ep, cfg.episodes), progress, desc=f"{cfg.method} seed {cfg.seed}")
    for ep in bar:
        x = np.asarray(
            learner.decide(
                start_obs["observation"], start_obs["desired_goal"], options_arr, start_keys
            ),
            dtype=bool,
        )
        if policy is not None:
            eps = _epsilon(cfg, ep)
            trajs = rollouts.run(pairs, lambda b, eps=eps: policy.act(b, eps))
        else:
            trajs = rollouts.run(pairs, lambda b, ep=ep: policy_act(b, ep))
        y = np.array([t.success for t in trajs])
        X[ep], Y[ep] = x.reshape(n0, n_opt), y.reshape(n0, n_opt)
        chosen: list[Trajectory] = [t for t, xi in zip(trajs, x) if xi]
        for t in chosen:
            learner.record_rollout(
                t.option,
                t.observations["observation"],
                t.observations["desired_goal"][0],
                t.actions,
                t.success,
                t.keys,
                terminated=t.terminated,
            )
        stats: dict[str, float] = {}
        if policy is not None:
            policy.add(chosen)
            loss = policy.update(cfg.policy_updates, 1.0 - (ep + 1) / cfg.episodes)
            if loss is not None:
                stats["policy_loss"] = loss
        stats.update(learner.update(policy=greedy, n_updates=cfg.ivf_updates) or {})
        if out is not None:
            if cfg.checkpoint_every and (
                (ep + 1) % cfg.checkpoint_every == 0 or ep + 1 == cfg.episodes
            ):
                _checkpoint(out, ep, X, Y, learner, policy)
            _write_metrics(out, AccuracyResult(cfg, domain.option_names, X[: ep + 1], Y[: ep + 1]))
        if tb is not None:
            tb.scalars(ep, decision_scalars(X[ep], Y[ep], domain.option_names, stats))
        if hasattr(bar, "set_postfix"):
            bar.set_postfix(acc=f"{(x == y).mean():.3f}", size=f"{y.mean():.3f}")

    if tb is not None:
        tb.close()
    result = AccuracyResult(cfg, domain.option_names, X, Y, out)
    if out is not None:
        _write_metrics(out, result)
        try:
            from sb3_initsets.experiments.plots import plot_run

            plot_run(result, domain)
        except ImportError:  # matplotlib is the `plot` extra
            pass
    return result


def _progress(it, enabled: bool, desc: str):
    if not enabled:
        return it
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return it
    return tqdm(it, desc=desc, unit="episode", initial=it.start, total=it.stop)


def _write_metrics(out: Path, result: AccuracyResult) -> None:
    rows = result.rows()
    with open(out / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = {
        "config": asdict(result.config),
        "options": result.option_names,
        "episodes_done": len(result.X),
        "accuracy": result.accuracy.tolist(),
        "true_size": result.true_size.tolist(),
        "predicted_size": result.predicted_size.tolist(),
        "overall_accuracy": (result.X == result.Y).mean(axis=(1, 2)).tolist(),
        "overall_true_size": result.Y.mean(axis=(1, 2)).tolist(),
    }
    (out / "metrics.json").write_text(json.dumps(summary, indent=1))


def _checkpoint(out: Path, ep: int, X, Y, learner, policy: GoalPolicy | None) -> None:
    ck = out / "checkpoint"
    ck.mkdir(exist_ok=True)
    tmp = ck / "state.tmp"
    state = {
        "episode": ep,
        "rng": (random.getstate(), np.random.get_state(), th.get_rng_state()),  # noqa: NPY002
        "policy_rng": policy.rng if policy is not None else None,
        "policy_n_calls": policy.model._n_calls if policy is not None else None,
    }
    th.save({"learner": learner}, ck / "learner.pt.tmp")
    if policy is not None:
        policy.save(str(ck / "policy"))
    with open(tmp, "wb") as f:
        pickle.dump(state, f)
    np.savez_compressed(ck / "decisions.npz", X=X[: ep + 1], Y=Y[: ep + 1])
    os.replace(ck / "learner.pt.tmp", ck / "learner.pt")
    os.replace(tmp, ck / "state.pkl")  # written last: marks the episode as finished


def _maybe_resume(out: Path, cfg: AccuracyConfig, X, Y, learner, policy: GoalPolicy | None) -> int:
    ck = out / "checkpoint"
    if not (ck / "state.pkl").exists():
        return 0
    old = AccuracyConfig.from_dict(json.loads((out / "config.json").read_text()))
    a, b = asdict(old), asdict(cfg)
    a.pop("episodes"), b.pop("episodes")
    if a != b:
        diff = {k: (a[k], b[k]) for k in a if a[k] != b[k]}
        raise ValueError(
            f"{out} holds a run with other settings {diff}; use another --out or delete it"
        )
    with open(ck / "state.pkl", "rb") as f:
        state = pickle.load(f)
    done = state["episode"] + 1
    dec = np.load(ck / "decisions.npz")
    n = min(done, len(X))
    X[:n], Y[:n] = dec["X"][:n], dec["Y"][:n]
    saved = th.load(ck / "learner.pt", weights_only=False)["learner"]
    learner.__dict__.update(saved.__dict__)
    if policy is not None:
        policy.load_state(str(ck / "policy"))
        policy.rng = state["policy_rng"]
        policy.model._n_calls = state["policy_n_calls"]
    random.setstate(state["rng"][0])
    np.random.set_state(state["rng"][1])  # noqa: NPY002
    th.set_rng_state(state["rng"][2])
    return done
