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
import io
import json
import os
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
from sb3_initsets.common.rundir import RunDir, RunMismatchError
from sb3_initsets.experiments.policy import GoalPolicy
from sb3_initsets.experiments.rollouts import BatchRollouts, Trajectory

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


# the smallest allowed value of each integer setting
_MINIMA = {
    "episodes": 1,
    "seed": 0,
    "n_envs": 0,
    "torch_threads": 1,
    "epsilon_decay_episodes": 0,
    "policy_updates": 0,
    "ivf_updates": 0,
    "her_k": 0,
    "checkpoint_every": 0,
}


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
        for name, lo in _MINIMA.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        for name in ("epsilon_start", "epsilon_end"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        if self.gestation is not None and self.gestation < 0:
            raise ValueError(f"gestation must be >= 0 or None, got {self.gestation!r}")
        if self.agent not in ("dqn", "rainbow"):
            raise ValueError(f"agent must be 'dqn' or 'rainbow', got {self.agent!r}")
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

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, st: dict[str, Any]) -> None:
        self.rng.bit_generator.state = st["rng"]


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
    checkpoint_bytes: int | None = None
    """Size of the last checkpoint this call wrote (None: none written)."""
    checkpoint_seconds: float | None = None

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
) -> AccuracyResult:
    """Run Algorithm 1 and write its results to ``out_dir`` (when given).

    Args:
        cfg: the settings.
        out_dir: a :class:`~sb3_initsets.common.rundir.RunDir`: ``metrics.csv``,
            ``metrics.json``, ``config.json``, the plots and ``checkpoint/`` go there. With
            ``resume`` an interrupted run continues from its last checkpoint; a checkpoint of
            other settings is refused (:class:`~sb3_initsets.common.rundir.RunMismatchError`).
        learner: inject an initiation learner (default: built from ``cfg.method``).
        policy_act: inject a policy ``(obs_batch, episode) -> actions`` instead of training one
            (tests use a known controller; nothing is then trained).
    """
    # validation first, cheapest first: nothing expensive is built for a run that cannot go
    if policy_act is None:
        check_env_id(cfg.env_id)
    out = Path(out_dir) if out_dir is not None else None
    run = _open_run(cfg, out, resume) if out is not None else None
    make_domain = lambda: find_domain(gym.make(cfg.env_id, **cfg.env_kwargs))  # noqa: E731
    before = _rss_bytes()
    probe = gym_options.OptionExecution(make_domain())
    env_bytes = max(_rss_bytes() - before, 1 << 20)
    domain = probe.domain
    check_domain(cfg, probe, needs_policy=policy_act is None)
    n0, n_opt = len(domain.start_states), len(domain.options)
    pairs = _pairs(n0, n_opt)
    n_envs = fit_n_envs(cfg, min(cfg.n_envs or len(pairs), len(pairs)), env_bytes)
    checkpointing = run is not None and cfg.checkpoint_every > 0
    _seed_everything(cfg.seed)
    th.set_num_threads(cfg.torch_threads)
    rollouts = BatchRollouts(make_domain, n_envs)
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
    if run is not None:
        if checkpointing and not hasattr(learner, "state_dict"):
            raise TypeError(
                f"the learner {type(learner).__name__} has no state_dict()/load_state_dict(), "
                "so it cannot be checkpointed: give it those, or set checkpoint_every=0"
            )
        if run.resume_step() is not None:
            start_ep = _resume(run, X, Y, learner, policy)
        run.write_config()

    start_obs = rollouts.start_observations(pairs)
    start_keys = rollouts.start_keys(pairs)
    options_arr = np.array([o for _, o in pairs])
    greedy = None
    if policy is not None:

        def greedy(obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
            return policy.greedy({"observation": obs, "desired_goal": goals})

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
        if run is not None:
            if checkpointing and ((ep + 1) % cfg.checkpoint_every == 0 or ep + 1 == cfg.episodes):
                _checkpoint(run, ep, X, Y, learner, policy)
                stats["checkpoint_mb"] = (run.last_size or 0) / 1e6
            _write_metrics(run, AccuracyResult(cfg, domain.option_names, X[: ep + 1], Y[: ep + 1]))
        if hasattr(bar, "set_postfix"):
            bar.set_postfix(acc=f"{(x == y).mean():.3f}", size=f"{y.mean():.3f}")

    result = AccuracyResult(cfg, domain.option_names, X, Y, out)
    if run is not None:
        result.checkpoint_bytes, result.checkpoint_seconds = run.last_size, run.last_write_s
    if run is not None:
        _write_metrics(run, result)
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


def _write_metrics(run: RunDir, result: AccuracyResult) -> None:
    """metrics.csv and metrics.json, each replaced atomically."""
    rows = result.rows()
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    run.write_text("metrics.csv", buf.getvalue())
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
    run.write_json("metrics.json", summary)


# -- validation, checkpoints and resumption ------------------------------------------------
CONTINUOUS_HINT = (
    "continuous-action domains (InitSet-Door-v0, InitSet-Lever-v0, InitSet-Slide-v0, "
    "InitSet-AntMediumMaze-v0) are run by the manipulation experiment (docs/manipulation.md)"
)

# settings that may change when a run is continued: they do not change its results
RESUMABLE_CHANGES = ("episodes", "checkpoint_every", "n_envs")


# entry-point modules of domains with continuous actions: refused from the registry alone
# (building one robosuite env takes seconds); other domains are checked on one instance
_CONTINUOUS_MODULES = ("gym_options.domains.manipulation", "gym_options.domains.ant_maze")


def check_env_id(env_id: str) -> None:
    """Refuse an env id this experiment cannot run, from its registry entry (no env is built).

    Raises:
        ValueError: unknown id. TypeError: a known continuous-action domain.
    """
    if env_id not in gym.registry:
        raise ValueError(f"Unknown env id {env_id!r}.{suggest(env_id, list(gym.registry))}")
    ep = gym.registry[env_id].entry_point
    module = ep.split(":")[0] if isinstance(ep, str) else getattr(ep, "__module__", "")
    if module.startswith(_CONTINUOUS_MODULES):
        raise TypeError(
            f"the accuracy experiment trains a DQN option policy, which needs Discrete actions; "
            f"{env_id} has continuous actions. {CONTINUOUS_HINT}"
        )


def _rss_bytes() -> int:
    """This process's resident memory (0 where /proc is missing: the check is then skipped)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _available_bytes() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def fit_n_envs(cfg: AccuracyConfig, n_envs: int, env_bytes: int) -> int:
    """``n_envs``, shrunk (with a warning) so the envs fit in 70% of the available memory.

    ``env_bytes`` is the memory one env instance took when it was built (an overestimate:
    it includes the modules its first build imported).

    Raises:
        MemoryError: not even one more env fits.
    """
    avail = _available_bytes()
    if avail is None or env_bytes * n_envs <= 0.7 * avail:
        return n_envs
    fit = int(0.7 * avail // env_bytes)
    if fit < 1:
        raise MemoryError(
            f"one {cfg.env_id} env took {env_bytes / 1e6:.0f} MB and only "
            f"{avail / 1e6:.0f} MB are available: free memory and rerun"
        )
    import warnings

    warnings.warn(
        f"--n-envs {n_envs}: {n_envs} {cfg.env_id} envs of about {env_bytes / 1e6:.0f} MB each "
        f"would not fit in the {avail / 1e6:.0f} MB available; stepping {fit} at a time "
        "instead (the results are the same, only slower)",
        stacklevel=2,
    )
    return fit


def check_domain(cfg: AccuracyConfig, probe: gym.Env, *, needs_policy: bool = True) -> None:
    """Refuse, from one env instance, a domain this experiment cannot run (before building more).

    Raises:
        ValueError: no start states. TypeError: not a Discrete action space.
    """
    domain = find_domain(probe)
    if not domain.start_states:
        raise ValueError(
            f"{cfg.env_id} has no start states S0: the accuracy experiment resets to each of them"
        )
    if needs_policy and not isinstance(probe.action_space, gym.spaces.Discrete):
        raise TypeError(
            f"the accuracy experiment trains a DQN option policy, which needs a Discrete action "
            f"space; {cfg.env_id} has {probe.action_space}. {CONTINUOUS_HINT}"
        )


def _open_run(cfg: AccuracyConfig, out: Path, resume: bool) -> RunDir:
    """Open the run directory; refuse a checkpoint of other settings, or more episodes held."""
    run = RunDir(
        out,
        asdict(cfg),
        kind="accuracy",
        resume=resume,
        extendable=RESUMABLE_CHANGES,
        resume_hint="--no-resume (resume=False)",
        out_hint="another --out",
    )
    if not resume:
        return run
    held = run.resume_step()
    held = 0 if held is None else held + 1
    m = out / "metrics.json"
    if m.exists():
        try:
            held = max(held, int(json.loads(m.read_text())["episodes_done"]))
        except (ValueError, KeyError, TypeError):
            pass  # an unreadable metrics file is rewritten from the checkpoint
    if cfg.episodes < held:
        raise RunMismatchError(
            f"{out} holds {held} finished episodes, more than the {cfg.episodes} asked for; "
            f"its files are left as they are. Continue it with --episodes {held} or more, read "
            f"it with `initsets compare {out}`, or start over with --no-resume"
        )
    return run


def _checkpoint(run: RunDir, ep: int, X, Y, learner, policy: GoalPolicy | None) -> int:
    """One checkpoint: decisions, global RNGs, the learner and the option policy."""
    state = {
        "episode": ep,
        "rng": {
            "random": random.getstate(),
            "numpy": np.random.get_state(),  # noqa: NPY002
            "torch": th.get_rng_state(),
        },
        "X": X[: ep + 1],
        "Y": Y[: ep + 1],
    }
    parts: dict[str, Any] = {"state": state, "learner": learner.state_dict()}
    if policy is not None:
        parts["policy"] = policy.state_dict()
    return run.write_checkpoint(ep + 1, parts)


def _resume(run: RunDir, X, Y, learner, policy: GoalPolicy | None) -> int:
    """Restore the checkpoint into the freshly built components; returns episodes done."""
    parts = run.read_checkpoint()
    state = parts["state"]
    done = int(state["episode"]) + 1
    X[:done], Y[:done] = state["X"][:done], state["Y"][:done]
    learner.load_state_dict(parts["learner"])
    if policy is not None:
        policy.load_state_dict(parts["policy"])
    random.setstate(state["rng"]["random"])
    np.random.set_state(state["rng"]["numpy"])  # noqa: NPY002
    th.set_rng_state(state["rng"]["torch"])
    return done
