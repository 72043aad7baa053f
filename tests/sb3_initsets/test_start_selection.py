"""Start-state selector, trajectory-window initiation learner and the SB3 integration.

A tiny line domain stands in for the robot (fast steps): x in [-1, 1], start states on a grid,
success at x >= 1, failure at x <= -1, horizon 6.
"""

from __future__ import annotations

import re
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from scipy import stats

from gym_options.domain import OptionsDomain
from gym_options.options import Option
from gym_options.snapshots.base import Snapshot
from sb3_initsets.learners.start_initiation import (
    Episode,
    StartInitiationLearner,
    TrajectoryClassifier,
)
from sb3_initsets.learners.start_selector import StartStateSelector, UniformScorer
from sb3_initsets.start_selection import (
    SelectedStarts,
    StartSelectionCallback,
    actor_policy,
    evaluate_start_states,
)


class LineDomain(gym.Env, OptionsDomain):
    """Move x by 0.4 * action; success at x >= 1, failure at x <= -1, truncated after 6 steps."""

    def __init__(self, n_starts: int = 9) -> None:
        self.observation_space = spaces.Box(-2.0, 2.0, (2,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.goal_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self.options = [Option("right", goal=np.array([1.0], np.float32), horizon=6)]
        self.snapshot_domain = "Line"
        xs = np.linspace(-0.8, 0.8, n_starts)
        self.start_states = [Snapshot("Line", float(x)) for x in xs]
        self.x, self.t = 0.0, 0

    def achieved_goal(self) -> np.ndarray:
        return np.array([self.x], np.float32)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        return np.asarray(achieved)[..., 0] >= np.asarray(desired)[..., 0]

    def _capture(self) -> float:
        return self.x

    def _restore(self, state: float) -> None:
        self.x = float(state)

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.t / 6.0], np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        idx = self._reset_to_start_state(options)
        self.t = 0
        return self._obs(), {"start_state": idx}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        self.x = float(np.clip(self.x + 0.4 * float(np.asarray(action)[0]), -1.0, 1.0))
        self.t += 1
        success, fail = self.x >= 1.0, self.x <= -1.0
        info = {"is_success": bool(success)}
        return self._obs(), float(success), bool(success or fail), self.t >= 6, info


def _episode(start: int, n: int, success: bool, x0: float = 0.0) -> Episode:
    obs = np.stack([np.array([x0 + 0.1 * t, t], np.float32) for t in range(n + 1)])
    return Episode(start, obs[:-1], np.zeros((n, 1), np.float32), obs[1:], success, True, 0.0)


# -- the selector -------------------------------------------------------------------------------
class FixedScores:
    def __init__(self, s: np.ndarray) -> None:
        self.s = np.asarray(s, np.float64)

    def scores(self, obs: np.ndarray) -> np.ndarray:
        return self.s.copy()


def _frequencies(sel: StartStateSelector, n: int) -> np.ndarray:
    return np.bincount([sel.choose() for _ in range(n)], minlength=sel.n_starts)


def test_proportional_choice_matches_scores_plus_bonus_chi_square() -> None:
    scores = np.array([0.1, 0.2, 0.3, 0.0, 0.4])
    sel = StartStateSelector(np.zeros((5, 1)), FixedScores(scores), bonus=0.2, seed=0)
    sel.counts[:] = [0, 3, 8, 0, 15]  # bonus 0.2 / sqrt(N + 1) differs per start
    p = (scores + 0.2 / np.sqrt(sel.counts + 1.0)) / (
        scores + 0.2 / np.sqrt(sel.counts + 1.0)
    ).sum()
    np.testing.assert_allclose(sel.probabilities(), p)
    f = _frequencies(sel, 5000)
    assert stats.chisquare(f, 5000 * p).pvalue > 1e-3
    # without a bonus a zero score is never chosen
    sel0 = StartStateSelector(np.zeros((5, 1)), FixedScores(scores), seed=1)
    f0 = _frequencies(sel0, 5000)
    assert (
        f0[3] == 0 and stats.chisquare(f0[[0, 1, 2, 4]], 5000 * scores[[0, 1, 2, 4]]).pvalue > 1e-3
    )


def test_argmax_and_uniform_choice() -> None:
    scores = np.array([0.2, 0.9, 0.1, 0.9])
    am = StartStateSelector(np.zeros((4, 1)), FixedScores(scores), choice="argmax", seed=0)
    f = _frequencies(am, 2000)
    assert f[0] == f[2] == 0 and stats.chisquare(f[[1, 3]]).pvalue > 1e-3  # ties at random
    am.counts[1] = 10
    am.bonus_scale = 0.5  # the bonus breaks the tie toward the less tried start
    assert {am.choose() for _ in range(50)} == {3}
    un = StartStateSelector(np.zeros((4, 1)), FixedScores(scores), choice="uniform", seed=0)
    assert stats.chisquare(_frequencies(un, 4000)).pvalue > 1e-3


def test_counts_are_per_start_index_and_only_for_the_chosen_one() -> None:
    sel = StartStateSelector(np.zeros((6, 1)), UniformScorer(), bonus=1.0, seed=3)
    before = sel.bonus().copy()
    i = sel.select()
    expected = np.zeros(6, np.int64)
    expected[i] = 1
    np.testing.assert_array_equal(sel.counts, expected)
    changed = np.flatnonzero(sel.bonus() != before)
    assert changed.tolist() == [i] and sel.bonus()[i] == pytest.approx(1 / np.sqrt(2))
    sel.record(5)
    sel.record(5)
    assert sel.counts[5] == 2 + (i == 5)
    np.testing.assert_array_equal(sel.predicted(np.zeros(6)), sel.bonus() > 0.5)


def test_selector_bad_input_is_refused_with_the_value() -> None:
    obs = np.zeros((3, 1))
    with pytest.raises(ValueError, match=re.escape("bonus must be a finite number >= 0, got -0.1")):
        StartStateSelector(obs, UniformScorer(), bonus=-0.1)
    with pytest.raises(ValueError, match=re.escape("Unknown choice 'argmin'")):
        StartStateSelector(obs, UniformScorer(), choice="argmin")
    sel = StartStateSelector(obs, UniformScorer())
    with pytest.raises(ValueError, match=re.escape("start index 3 is outside S0 (0..2)")):
        sel.record(3)
    with pytest.raises(ValueError, match=re.escape("start index -1 is outside S0 (0..2)")):
        sel.check_index(-1)
    bad = StartStateSelector(obs, FixedScores(np.array([0.1, np.nan, 0.2])))
    with pytest.raises(ValueError, match="finite scores >= 0"):
        bad.choose()
    with pytest.raises(ValueError, match=re.escape("Unknown method 'weighed'")):
        StartInitiationLearner(
            spaces.Box(-1, 1, (2,)), spaces.Box(-1, 1, (1,)), np.ones(1), method="weighed"
        )


# -- the learner --------------------------------------------------------------------------------
def _learner(method: str, **kw: Any) -> StartInitiationLearner:
    return StartInitiationLearner(
        spaces.Box(-10, 10, (2,), np.float32),
        spaces.Box(-1, 1, (1,), np.float32),
        np.ones(1, np.float32),
        method=method,
        seed=0,
        **kw,
    )


def test_scores_are_one_until_gestation_successes() -> None:
    lrn = _learner("binary", gestation=2)
    obs = np.array([[0.0, 0.0], [5.0, 5.0]], np.float32)
    for _ in range(4):  # failures do not end gestation: successes count
        lrn.update(_episode(0, 3, False))
        np.testing.assert_array_equal(lrn.scores(obs), [1.0, 1.0])
    lrn.update(_episode(1, 3, True, x0=5.0))
    assert lrn.in_gestation and lrn.classifier.n_fits == 0
    np.testing.assert_array_equal(lrn.scores(obs), [1.0, 1.0])
    lrn.update(_episode(1, 3, True, x0=5.0))
    assert not lrn.in_gestation and lrn.classifier.n_fits == 1
    assert not np.allclose(lrn.scores(obs), 1.0)
    assert np.all(_learner("random").scores(obs) == 1.0)


def test_every_next_observation_is_labelled_with_the_outcome() -> None:
    lrn = _learner("binary")
    ep_ok, ep_bad = _episode(0, 4, True, x0=1.0), _episode(1, 3, False, x0=-1.0)
    lrn.update(ep_ok)
    lrn.update(ep_bad)
    pos, neg = lrn.classifier.positives, lrn.classifier.negatives
    np.testing.assert_array_equal(pos[0], ep_ok.next_observations)
    np.testing.assert_array_equal(neg[0], ep_bad.next_observations)
    x, y = lrn.classifier.examples()
    assert y.tolist() == [True] * 4 + [False] * 3
    assert not (x == ep_ok.observations[0]).all(axis=1).any()  # s_0 is not an example


def test_label_start_adds_s0_to_the_trajectory_examples() -> None:
    lrn = _learner("binary", classifier_kwargs={"label_start": True})
    ep = _episode(0, 3, True, x0=2.0)
    lrn.update(ep)
    np.testing.assert_array_equal(
        lrn.classifier.positives[0], np.concatenate([ep.observations[:1], ep.next_observations])
    )


def test_standardize_makes_the_refit_invariant_to_input_units() -> None:
    """With standardised inputs, rescaling and shifting every observation dimension leaves
    the refit's probabilities unchanged (same seed); without it they change."""
    rng = np.random.default_rng(0)
    box = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    goal = spaces.Box(-1, 1, (1,), np.float32)
    trajs = [
        (rng.normal(size=(6, 2)).astype(np.float32) + (1.0 if k % 2 else -1.0), k % 2 == 1)
        for k in range(12)
    ]
    test = rng.normal(size=(20, 2)).astype(np.float32)
    scale, shift = np.array([50.0, 0.02], np.float32), np.array([30.0, -4.0], np.float32)

    def probs(standardize: bool, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        clf = TrajectoryClassifier(box, goal, standardize=standardize, seed=3)
        for x, ok in trajs:
            clf.add(x * a + b, ok)
        clf.fit()
        return clf.predict_proba(test * a + b)

    one, zero = np.ones(2, np.float32), np.zeros(2, np.float32)
    np.testing.assert_allclose(probs(True, one, zero), probs(True, scale, shift), atol=1e-4)
    assert np.abs(probs(False, one, zero) - probs(False, scale, shift)).max() > 0.05


def test_standardized_weighted_fit_gives_the_ivf_raw_observations() -> None:
    seen: list[np.ndarray] = []
    box = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    clf = TrajectoryClassifier(
        box, spaces.Box(-1, 1, (1,), np.float32), reweight="both", standardize=True, seed=0
    )
    raw = [np.full((4, 2), 100.0 + k, np.float32) for k in range(4)]
    for k, x in enumerate(raw):
        clf.add(x, k % 2 == 0)

    def value_fn(obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
        seen.append(np.asarray(obs))
        return np.full(len(obs), 0.5, np.float32)

    clf.fit(value_fn, np.zeros(1, np.float32))
    got = np.concatenate(seen)
    assert got.min() >= 100.0 - 1e-3 and got.max() <= 103.0 + 1e-3


def test_buffers_keep_the_last_100_trajectories_per_class() -> None:
    clf = TrajectoryClassifier(spaces.Box(-1e3, 1e3, (2,)), spaces.Box(0, 1, (1,)), seed=0)
    for k in range(105):
        clf.add(np.full((2, 2), k, np.float32), success=False)
    clf.add(np.ones((3, 2), np.float32), success=True)
    assert clf.n_trajectories == (1, 100)
    assert clf.negatives[0][0, 0] == 5 and clf.negatives[-1][0, 0] == 104
    first = (clf.fit(), clf.model)
    assert clf.fit() and clf.model is not first[1] and clf.n_fits == 2  # a fresh net per fit
    with pytest.raises(ValueError, match=re.escape("max_trajectories must be an int >= 1, got 0")):
        TrajectoryClassifier(spaces.Box(-1, 1, (2,)), spaces.Box(0, 1, (1,)), max_trajectories=0)


def test_ivf_gets_is_success_cumulants_and_updates_after_learning_starts() -> None:
    lrn = _learner("gvf", gestation=0, ivf_learning_starts=8, ivf_kwargs={"batch_size": 4})
    lrn.policy = lambda obs, g: np.zeros((len(obs), 1), np.float32)
    lrn.update(_episode(0, 5, True))
    assert lrn.ivf.size == 5 and lrn.ivf.n_updates == 0
    np.testing.assert_array_equal(lrn.ivf._cumulant[:5], [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(lrn.ivf._done[:5], [0, 0, 0, 0, 1])
    lrn.update(_episode(0, 5, False))
    assert lrn.ivf.size == 10 and lrn.ivf.n_updates == 1
    s = lrn.scores(np.zeros((3, 2), np.float32))
    assert s.shape == (3,) and np.all((s >= 0) & (s <= 1))


# -- SB3 integration ----------------------------------------------------------------------------
class RecordingScorer:
    """Scores uniformly and records how many episodes it had learned from at each scoring."""

    def __init__(self) -> None:
        self.seen, self.at_scoring, self.policy = 0, [], None

    def scores(self, obs: np.ndarray) -> np.ndarray:
        self.at_scoring.append(self.seen)
        return np.ones(len(obs))

    def update(self, episode: Episode) -> dict[str, float]:
        self.seen += 1
        return {}


def _td3(env: gym.Env, seed: int = 0) -> Any:
    from stable_baselines3 import TD3

    return TD3(
        "MlpPolicy",
        env,
        learning_starts=20,
        batch_size=16,
        buffer_size=1000,
        policy_kwargs={"net_arch": [16]},
        seed=seed,
        device="cpu",
    )


def test_td3_learn_chooses_after_updating_with_the_finished_episode() -> None:
    scorer = RecordingScorer()
    domain = LineDomain()
    sel = StartStateSelector.from_domain(domain, scorer, seed=0)
    scorer.at_scoring.clear()
    env = SelectedStarts(domain, sel)
    recs: list = []
    model = _td3(env)
    model.learn(120, callback=StartSelectionCallback(on_episode=[lambda r, m: recs.append(r)]))
    # the k-th choice (k = 0, 1, ...) was made after exactly k finished episodes: no lag
    assert len(scorer.at_scoring) >= len(recs) + 1 > 10
    assert scorer.at_scoring == list(range(len(scorer.at_scoring)))
    assert [r.episode for r in recs] == list(range(len(recs)))
    assert int(sel.counts.sum()) == len(scorer.at_scoring)
    # the episode's start is the one chosen: per-start counts add up to the starts used
    used = np.bincount([r.start_state for r in recs], minlength=sel.n_starts)
    assert np.all(sel.counts - used >= 0) and (sel.counts - used).sum() == 1


def test_callback_binds_the_actor_and_refuses_other_envs() -> None:
    domain = LineDomain()
    lrn = StartInitiationLearner(
        domain.observation_space, domain.action_space, np.ones(1), method="gvf", seed=0
    )
    env = SelectedStarts(domain, StartStateSelector.from_domain(domain, lrn, seed=0))
    model = _td3(env)
    model.learn(10, callback=StartSelectionCallback())
    obs = np.zeros((4, 2), np.float32)
    np.testing.assert_allclose(
        lrn.policy(obs, None).numpy(), model.predict(obs, deterministic=True)[0], atol=1e-6
    )
    plain = _td3(LineDomain())
    with pytest.raises(TypeError, match="has no SelectedStarts wrapper"):
        plain.learn(5, callback=StartSelectionCallback())


def _train(seed: int, steps: int = 150) -> tuple[Any, SelectedStarts, list]:
    domain = LineDomain()
    lrn = StartInitiationLearner(
        domain.observation_space,
        domain.action_space,
        np.ones(1),
        method="weighted",
        gestation=1,
        ivf_learning_starts=20,
        seed=seed,
    )
    env = SelectedStarts(domain, StartStateSelector.from_domain(domain, lrn, bonus=0.5, seed=seed))
    recs: list = []
    model = _td3(env, seed)
    model.learn(steps, callback=StartSelectionCallback(on_episode=[lambda r, m: recs.append(r)]))
    return model, env, recs


def test_same_seed_same_episodes() -> None:
    a, b = _train(4)[2], _train(4)[2]
    assert [(r.start_state, r.success, r.length, r.episode_return) for r in a] == [
        (r.start_state, r.success, r.length, r.episode_return) for r in b
    ]
    assert any(r.success for r in a) and any(not r.success for r in a)


def test_evaluation_leaves_replay_counts_and_learners_unchanged() -> None:
    model, env, _ = _train(0)
    sel, lrn = env.selector, env.selector.scorer
    assert lrn.classifier.n_fits > 0 and lrn.ivf.n_updates > 0
    rb = model.replay_buffer
    before = (
        rb.pos,
        rb.observations.copy(),
        sel.counts.copy(),
        lrn.n_episodes,
        lrn.classifier.n_fits,
        lrn.classifier.n_trajectories,
        lrn.ivf.size,
        [p.detach().clone() for p in lrn.ivf.online.parameters()],
        sel.scores(),
        np.random.get_state()[1].copy(),  # noqa: NPY002  (SB3 draws from the global RNG)
    )
    actor = actor_policy(model)
    truth = evaluate_start_states(
        LineDomain(),
        lambda o: actor(o[None], None)[0].numpy(),
        sel.n_starts,
        noise_std=0.05,
        seed=1,
    )
    pred = sel.predicted()
    assert truth.shape == pred.shape == (9,)
    after = (
        rb.pos,
        rb.observations,
        sel.counts,
        lrn.n_episodes,
        lrn.classifier.n_fits,
        lrn.classifier.n_trajectories,
        lrn.ivf.size,
        list(lrn.ivf.online.parameters()),
        sel.scores(),
        np.random.get_state()[1],  # noqa: NPY002
    )
    assert before[0] == after[0] and before[3:7] == after[3:7]
    for x, y in zip(before[1:3] + before[8:], after[1:3] + after[8:]):
        np.testing.assert_array_equal(x, y)
    for p, q in zip(before[7], after[7]):
        assert bool((p == q).all())


def test_wrapper_resets_to_an_explicit_start_without_counting() -> None:
    domain = LineDomain()
    sel = StartStateSelector.from_domain(domain, UniformScorer(), seed=0)
    env = SelectedStarts(domain, sel)
    obs, _ = env.reset(options={"start_state": 0})
    assert obs[0] == pytest.approx(-0.8) and sel.counts.sum() == 0
    with pytest.raises(ValueError, match=re.escape("start index 9 is outside S0 (0..8)")):
        env.reset(options={"start_state": 9})
    env.reset()
    assert sel.counts.sum() == 1
