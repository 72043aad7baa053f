"""Initiation classifiers: Equation-1 weights, class balance, the weighted loss, fitting, saving."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch
from gymnasium import spaces

from sb3_initsets.learners.classifiers import (
    InitiationClassifier,
    class_balance,
    equation1_weights,
    weighted_bce,
)

BOX = spaces.Box(-1, 1, (1,), np.float32)


def test_equation1_weights():
    v = np.array([0.9, 0.2, 1.3, -0.1])
    y = np.array([1, 0, 0, 1])
    np.testing.assert_allclose(equation1_weights(v, y, "both"), [0.9, 0.8, 0.0, 0.0])
    np.testing.assert_allclose(equation1_weights(v, y, "negatives"), [1.0, 0.8, 0.0, 1.0])
    np.testing.assert_allclose(equation1_weights(v, y, "none"), [1, 1, 1, 1])
    np.testing.assert_allclose(equation1_weights(v, y), [1.0, 0.8, 0.0, 1.0])  # the default
    with pytest.raises(
        ValueError,
        match=re.escape("reweight must be one of ['none', 'negatives', 'both'], got 'pos'"),
    ):
        equation1_weights(v, y, "pos")


def test_minority_class_is_boosted_by_the_class_ratio():
    assert class_balance(np.array([1, 0, 0, 0])).tolist() == [3.0, 1.0, 1.0, 1.0]
    assert class_balance(np.array([1, 1, 1, 0, 0])).tolist() == [1.0, 1.0, 1.0, 1.5, 1.5]
    assert class_balance(np.array([1, 1])).tolist() == [1.0, 1.0]
    # two minority positives: 6 / 2 (a product n_neg * n_pos would give 12)
    assert class_balance(np.array([1, 0, 1, 0, 0, 0, 0, 0])).tolist() == [3.0, 1.0] * 2 + [1.0] * 4


def test_weighted_loss_equals_hand_computed_value():
    logits = torch.tensor([0.0, 2.0, -1.0])
    labels = torch.tensor([1.0, 0.0, 0.0])
    w = torch.tensor([0.5, 2.0, 1.0])
    sig = lambda x: 1 / (1 + math.exp(-x))  # noqa: E731
    hand = (
        0.5 * -math.log(sig(0.0)) + 2.0 * -math.log(1 - sig(2.0)) + 1.0 * -math.log(1 - sig(-1.0))
    ) / 3
    assert weighted_bce(logits, labels, w).item() == pytest.approx(hand, rel=1e-6)


@pytest.mark.parametrize("reweight", ["negatives", "both"])
def test_example_weights_combine_equation1_and_balance(reweight):
    clf = InitiationClassifier(BOX, BOX, reweight=reweight)
    clf.add(np.array([[0.1]], np.float32), np.array([[0.5]]), True)
    clf.add(np.array([[0.2], [0.3], [0.4]], np.float32), np.zeros((3, 1)), False)
    values = {0.1: 0.8, 0.2: 0.1, 0.3: 0.6, 0.4: 1.2}
    asked = []  # the goals V(s, g) is asked at

    def vf(o, g):
        asked.append(np.array(g))
        return np.array([values[round(float(x), 1)] for x in o[:, 0]])

    _, labels, w = clf.example_weights(vf)
    # a boolean mask (1.0 == True would pass the list check), each example at its own goal
    assert labels.dtype == bool and labels.tolist() == [True, False, False, False]
    np.testing.assert_array_equal(asked[0], [[0.5], [0.0], [0.0], [0.0]])
    assert w.dtype == np.float32  # the network's dtype
    pos = 0.8 if reweight == "both" else 1.0
    np.testing.assert_allclose(w, [pos * 3.0, 0.9, 0.4, 0.0], rtol=1e-6)
    with pytest.raises(
        ValueError, match=re.escape(f"a weighted classifier (reweight={reweight!r}) needs value_fn")
    ):
        clf.fit()


def test_example_weights_of_dict_states_and_of_a_binary_classifier():
    # mutation survivors: the value function must get the Dict states themselves, and a binary
    # classifier needs no value function (its weights are the class balance alone)
    space = spaces.Dict({"observation": BOX, "achieved_goal": BOX})
    clf = InitiationClassifier(space, BOX, reweight="negatives")
    obs = {"observation": np.array([[0.1], [0.2]], np.float32), "achieved_goal": -np.ones((2, 1))}
    clf.add(obs, np.zeros((2, 1)), np.array([True, False]))
    vf = lambda o, g: 1.5 + o["observation"][:, 0] + o["achieved_goal"][:, 0]  # noqa: E731
    # V = 0.6 and 0.7: the positive keeps weight 1, the negative gets 1 - 0.7
    np.testing.assert_allclose(clf.example_weights(vf)[2], [1.0, 1.0 - 0.7], rtol=1e-6)
    binary = InitiationClassifier(BOX, BOX)
    binary.add(np.array([[0.1], [0.2], [0.3], [0.4]], np.float32), np.zeros((4, 1)), [1, 0, 0, 0])
    _, labels, w = binary.example_weights(None)
    assert labels.tolist() == [True, False, False, False] and w.tolist() == [3.0, 1.0, 1.0, 1.0]
    unbalanced = InitiationClassifier(BOX, BOX, balance=False)
    unbalanced.add(np.array([[0.1], [0.2], [0.3]], np.float32), np.zeros((3, 1)), [1, 0, 0])
    assert unbalanced.example_weights(None)[2].tolist() == [1.0, 1.0, 1.0]  # one per example


def test_binary_classifier_learns_a_threshold_and_predicts_before_fitting():
    clf = InitiationClassifier(BOX, BOX, seed=0, learning_rate=1e-2)
    x = np.linspace(-1, 1, 101, dtype=np.float32)[:, None]
    assert clf.fit() == {} and clf.predict_proba(x[:2]).tolist() == [1.0, 1.0]
    clf.add(x[:10], np.zeros(1), False)
    assert clf.predict_proba(x[:1]).tolist() == [0.0]  # only negatives so far
    clf.add(x, np.zeros(1), x[:, 0] > 0.2)
    for _ in range(10):
        stats = clf.fit()
    assert stats["accuracy"] > 0.95 and stats["n_positive"] == 40
    assert clf.predict(np.array([[-0.6], [0.7]], np.float32)).tolist() == [False, True]


def test_weighted_classifier_ignores_negatives_the_ivf_trusts():
    # negatives the IVF is sure about (V = 1) weigh 0: the classifier follows the positives
    clf = InitiationClassifier(BOX, BOX, reweight="negatives", seed=0, learning_rate=1e-2)
    x = np.linspace(-1, 1, 100, dtype=np.float32)[:, None]
    clf.add(x[50:], np.zeros(1), True)
    clf.add(x[50:], np.zeros(1), False)  # contradictory flukes, V says they succeed
    clf.add(x[:50], np.zeros(1), False)
    vf = lambda o, g: (o[:, 0] > 0).astype(np.float64)  # noqa: E731
    for _ in range(10):
        clf.fit(vf)
    assert clf.predict(np.array([[-0.5], [0.5]], np.float32)).tolist() == [False, True]


def test_rollouts_label_every_state_and_buffers_are_bounded():
    clf = InitiationClassifier(BOX, BOX, max_examples=5)
    clf.add_rollout(np.arange(8, dtype=np.float32)[:, None] / 10, np.zeros(1), True)
    clf.add_rollout(np.zeros((3, 1), np.float32), np.zeros(1), False)
    assert (clf.n_positive, clf.n_negative) == (5, 3)
    kept = sorted(clf.positives.get()[0]["_"][:, 0].astype(np.float64).round(1).tolist())
    assert kept == [0.3, 0.4, 0.5, 0.6, 0.7]  # the most recent five


def test_save_load_round_trip(tmp_path):
    clf = InitiationClassifier(BOX, BOX, seed=0)
    x = np.linspace(-1, 1, 50, dtype=np.float32)[:, None]
    clf.add(x, np.zeros(1), x[:, 0] > 0)
    clf.fit()
    clf.save(tmp_path / "c.pt")
    other = InitiationClassifier.load(tmp_path / "c.pt")
    np.testing.assert_array_equal(clf.predict_proba(x), other.predict_proba(x))
    assert (other.n_positive, other.n_negative, other.n_fits) == (25, 25, 1)


def test_bad_inputs():
    clf = InitiationClassifier(BOX, BOX)
    with pytest.raises(
        ValueError, match=re.escape("goals has shape (3, 2), expected (3, 1) or (1,)")
    ):
        clf.add(np.zeros((3, 1), np.float32), np.zeros((3, 2)), True)
    with pytest.raises(ValueError, match=re.escape("obs has shape (3, 2), expected (N, 1)")):
        clf.predict(np.zeros((3, 2)))
    with pytest.raises(
        TypeError, match=re.escape("InitiationClassifier goal_space must be a 1-D gymnasium Box")
    ):
        InitiationClassifier(BOX, spaces.Discrete(2))


def test_positives_access_sampling_inside_the_region_and_refit_from_scratch():
    clf = InitiationClassifier(spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), seed=0)
    x = np.linspace(-1, 1, 200, dtype=np.float32)[:, None]
    clf.add(x, np.zeros((200, 1)), x[:, 0] > 0)
    pos, goals = clf.positive_examples()
    assert pos.shape == (100, 1) and (pos > 0).all() and goals.shape == (100, 1)
    neg, _ = clf.negative_examples()
    assert (neg <= 0).all() and len(neg) == 100
    for _ in range(20):
        clf.fit()
    inside, _ = clf.positives_inside(0.75)
    p = clf.predict_proba(pos)
    assert len(inside) == int((p > 0.75).sum()) and 0 < len(inside) <= 100
    assert (clf.predict_proba(inside) > 0.75).all()
    draws, _ = clf.sample_positives(500, np.random.default_rng(0))
    assert draws.shape == (500, 1) and np.isin(draws, inside).all()
    before = clf.predict_proba(x).copy()
    clf.fit(from_scratch=True)  # one short fit from fresh weights forgets the 20 above
    assert not np.allclose(clf.predict_proba(x), before, atol=0.05)
    clf.reset_parameters()
    assert not clf.trained and np.allclose(clf.predict_proba(x), 0.5)  # 100/200 positives
    with pytest.raises(ValueError, match=re.escape("threshold must be in [0, 1], got 2")):
        clf.positives_inside(2)
    empty = InitiationClassifier(spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), seed=0)
    with pytest.raises(ValueError, match=re.escape("no positive example has P(s in I_o) > 0.75")):
        empty.sample_positives(1, np.random.default_rng(0))
