"""Stable-Baselines3 training on start states chosen by a :class:`StartStateSelector`.

``TD3(policy, SelectedStarts(domain, selector)).learn(n, callback=StartSelectionCallback())``
trains on the starts the selector chooses, in the reference's per-episode order: the finished
episode updates the learners, then every start is scored, then the next start is chosen.
SB3's ``DummyVecEnv`` resets an env inside ``step`` as soon as its episode ends, before any
callback sees the transition, so a callback that updated the learners would always choose with
one episode's lag. :class:`SelectedStarts` therefore hands the finished episode to the selector
inside ``step`` itself; the auto-reset that follows already sees the updated learner.

Classes:
    SelectedStarts: the env wrapper (reset = selector's choice; finished episodes -> learner).
    StartSelectionCallback: binds the learner's option policy to the model's actor, and calls
        per-episode hooks (logging, evaluation) after SB3 has stored the transition.

Functions:
    actor_policy: ``(obs, goal) -> actions`` of an SB3 off-policy model's deterministic actor.
    evaluate_start_states: roll the actor out once from every start state (Fig. 8's evaluation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

from sb3_initsets.learners.start_initiation import Episode
from sb3_initsets.learners.start_selector import StartStateSelector

__all__ = [
    "SelectedStarts",
    "StartSelectionCallback",
    "EpisodeRecord",
    "actor_policy",
    "evaluate_start_states",
]


@dataclass(frozen=True)
class EpisodeRecord:
    """What one training episode did (one row of the per-episode CSV)."""

    episode: int
    start_state: int
    success: bool
    episode_return: float
    length: int
    learner: dict[str, float]


class SelectedStarts(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Reset to the start state ``selector`` chooses; feed every finished episode to it.

    ``reset()`` asks the selector for a start (counting it); ``reset(options={"start_state":
    i})`` resets to i without choosing or counting. When a step ends the episode, the episode
    (observations, actions, next observations, outcome from ``info["is_success"]``) goes to
    ``selector.update`` before ``step`` returns, and its :class:`EpisodeRecord` is put in
    ``info["start_selection"]``.

    Args:
        env: an options domain (or a wrapper stack over one) with start states and Box spaces.
        selector: the :class:`StartStateSelector` over its start states.
    """

    def __init__(self, env: gym.Env, selector: StartStateSelector) -> None:
        if not isinstance(selector, StartStateSelector):
            raise TypeError(f"selector must be a StartStateSelector, got {type(selector).__name__}")
        gym.utils.RecordConstructorArgs.__init__(self, selector=selector)
        super().__init__(env)
        self.selector = selector
        self.n_episodes = 0
        #: reset to this start next, without choosing or counting (set when resuming a run)
        self.pending_start: int | None = None
        self._start = -1
        self._obs: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._return = 0.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        options = dict(options or {})
        if options.get("start_state") is None and self.pending_start is not None:
            options["start_state"], self.pending_start = self.pending_start, None
        elif options.get("start_state") is None:
            options["start_state"] = self.selector.select()
        else:
            self.selector.check_index(options["start_state"])
        obs, info = self.env.reset(seed=seed, options=options)
        self._start = int(options["start_state"])
        self._obs, self._actions, self._return = [np.asarray(obs)], [], 0.0
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._obs.append(np.asarray(obs))
        self._actions.append(np.asarray(action, dtype=np.float32))
        self._return += float(reward)
        if terminated or truncated:
            o = np.stack(self._obs)
            ep = Episode(
                start_index=self._start,
                observations=o[:-1],
                actions=np.stack(self._actions),
                next_observations=o[1:],
                success=bool(info.get("is_success", False)),
                terminated=bool(terminated),
                episode_return=self._return,
            )
            diag = self.selector.update(ep)
            info = dict(info)
            info["start_selection"] = EpisodeRecord(
                self.n_episodes, ep.start_index, ep.success, ep.episode_return, ep.length, diag
            )
            self.n_episodes += 1
        return obs, reward, terminated, truncated, info


def actor_policy(model: BaseAlgorithm) -> Callable[[np.ndarray, np.ndarray], th.Tensor]:
    """The deterministic actor of an SB3 TD3/DDPG model as ``(obs, goal) -> actions``.

    The actor's output is in [-1, 1]; the domains' action spaces are [-1, 1] too, so no
    rescaling is needed (SB3 rescales with the action space's bounds otherwise).
    """
    actor = model.policy.actor

    def policy(obs: np.ndarray, goal: np.ndarray) -> th.Tensor:
        with th.no_grad():
            return actor(th.as_tensor(np.asarray(obs), device=model.device).float())

    return policy


def _find_selected_starts(model: BaseAlgorithm) -> SelectedStarts:
    venv: Any = model.get_env()
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    dummy = venv if isinstance(venv, DummyVecEnv) else None
    if dummy is None or dummy.num_envs != 1:
        raise TypeError(
            "StartSelectionCallback needs the model's env to be one SelectedStarts env in a "
            f"DummyVecEnv (the selector learns in-process, in episode order), got {venv}"
        )
    e: Any = dummy.envs[0]
    while isinstance(e, gym.Wrapper):
        if isinstance(e, SelectedStarts):
            return e
        e = e.env
    raise TypeError(
        "the model's env has no SelectedStarts wrapper: build it as SelectedStarts(domain, selector)"
    )


class StartSelectionCallback(BaseCallback):
    """Bind the selector's learner to the model's actor; call hooks per finished episode.

    Args:
        on_episode: ``(record, model) -> None`` hooks, called in order in ``_on_step`` of the
            episode's last step (e.g. CSV logging, evaluation every K episodes).
        after_store: ``(record, model) -> None`` hooks, called once SB3 has stored that step's
            transition and taken the next observation, before the gradient step that follows
            (``_on_rollout_end``; a consistent point for checkpoints).
    """

    def __init__(
        self,
        on_episode: list[Callable[[EpisodeRecord, BaseAlgorithm], None]] | None = None,
        after_store: list[Callable[[EpisodeRecord, BaseAlgorithm], None]] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.on_episode = list(on_episode or [])
        self.after_store = list(after_store or [])
        self.wrapper: SelectedStarts | None = None
        self._finished: list[EpisodeRecord] = []

    def _init_callback(self) -> None:
        self.wrapper = _find_selected_starts(self.model)
        scorer = self.wrapper.selector.scorer
        if hasattr(scorer, "policy"):
            scorer.policy = actor_policy(self.model)

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            rec = info.get("start_selection")
            if rec is None:
                continue
            for k, v in rec.learner.items():
                self.logger.record(f"start_selection/{k}", v)
            self.logger.record("start_selection/success", float(rec.success))
            for hook in self.on_episode:
                hook(rec, self.model)
            self._finished.append(rec)
        return True

    def _on_rollout_end(self) -> None:
        finished, self._finished = self._finished, []
        for rec in finished:
            for hook in self.after_store:
                hook(rec, self.model)


def evaluate_start_states(
    env: gym.Env,
    policy: Callable[[np.ndarray], np.ndarray],
    n_starts: int,
    *,
    noise_std: float = 0.0,
    seed: int | None = None,
) -> np.ndarray:
    """Success (bool ``[n_starts]``) of one rollout of ``policy`` from every start state.

    Runs on ``env`` (use an env of its own, not the training env: nothing here touches a
    replay, a learner or a count). Gaussian noise of ``noise_std`` is added to each action and
    clipped to the action space (the reference evaluates with exploration on); ``seed`` seeds it.
    """
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    out = np.zeros(n_starts, bool)
    for i in range(n_starts):
        obs, _ = env.reset(options={"start_state": i})
        while True:
            a = np.asarray(policy(obs), np.float64)
            if noise_std > 0:
                a = a + rng.normal(0.0, noise_std, a.shape)
            obs, _, terminated, truncated, info = env.step(np.clip(a, low, high).astype(np.float32))
            if terminated or truncated:
                out[i] = bool(info.get("is_success", False))
                break
    return out
